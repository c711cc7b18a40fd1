#!/usr/bin/env bash
# The whole test suite, set-up included: ./run_tests.sh
#   1. ./setup.sh (apt, venv, catkin workspace; fast when nothing changed)
#   2. pytest on the library (no ROS master), two workers
#   3. every rostest .test under test/ via catkin's run_tests, then catkin_test_results
# Exits non-zero when any pytest or rostest test fails.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$ROOT"
"$ROOT/setup.sh" || { echo "set-up failed" >&2; exit 1; }
set +u; source "$ROOT/env.sh"; set -u
RESULTS="$ROOT/.ws/test_results_pytest"
rm -rf "$RESULTS" "$ROOT/.ws/build/test_results"
mkdir -p "$RESULTS"
start=$(date +%s)

echo "=== pytest (library) ==="
# two workers (pytest-xdist), one per core; a file's tests stay on one worker (module fixtures)
python -m pytest -q -n 2 --dist loadfile --junitxml="$RESULTS/pytest.xml" "$@"
py_rc=$?
[ $py_rc -eq 5 ] && { echo "pytest collected no tests"; py_rc=1; }

echo "=== rostest (nodes) ==="
( cd "$ROOT/.ws" && catkin_make run_tests -DPYTHON_EXECUTABLE="$VIRTUAL_ENV/bin/python" > "$ROOT/.ws/run_tests.log" 2>&1 )
mk_rc=$?
grep -E "^\[ROSTEST\]|^SUMMARY|FAILURE|ERROR:" "$ROOT/.ws/run_tests.log" | head -50
catkin_test_results --verbose "$ROOT/.ws/build/test_results" > "$ROOT/.ws/rostest_summary.txt" 2>&1
rt_rc=$?
tail -3 "$ROOT/.ws/rostest_summary.txt"
n_rt=$(ls "$ROOT"/test/*.test 2>/dev/null | wc -l)
n_res=$(ls "$ROOT"/.ws/build/test_results/tradedctl/rostest-*.xml 2>/dev/null | wc -l)
if [ "$n_res" -lt "$n_rt" ]; then
  echo "rostest: only $n_res result files for $n_rt .test files (see .ws/run_tests.log)"; rt_rc=1
fi
[ $mk_rc -ne 0 ] && { echo "catkin_make run_tests failed (exit $mk_rc, see .ws/run_tests.log)"; tail -20 "$ROOT/.ws/run_tests.log"; rt_rc=1; }

# every <test> of every .test file must leave results of at least one test case: a test node
# that dies before it registers leaves rostest saying SUCCESS with TESTS: 0
n_tags=$(cat "$ROOT"/test/*.test | grep -c "<test ")
python - "$RESULTS/pytest.xml" "$ROOT/.ws/build/test_results" "$n_tags" <<'PY'
import sys, glob, xml.etree.ElementTree as ET
def count(files, say=True):
    t = f = 0
    for fn in files:
        try:
            r = ET.parse(fn).getroot()
        except Exception:
            continue
        for s in ([r] if r.tag == "testsuite" else r.iter("testsuite")):
            t += int(s.get("tests", 0)); f += int(s.get("failures", 0)) + int(s.get("errors", 0))
        for case in r.iter("testcase"):     # say why, so that a CI log alone explains a failure
            for bad in (list(case.iter("failure")) + list(case.iter("error")) if say else []):
                text = (bad.get("message") or "") + "\n" + (bad.text or "")
                print(f"FAILED {case.get('classname')}.{case.get('name')}:\n  " + text.strip()[-1500:].replace("\n", "\n  "))
    return t, f
pt, pf = count([sys.argv[1]])
# per-test results are in rosunit-*.xml; rostest-*.xml fail only when a launch breaks
rt, rf = count(glob.glob(sys.argv[2] + "/**/rosunit-*.xml", recursive=True))
lt, lf = count(glob.glob(sys.argv[2] + "/**/rostest-*.xml", recursive=True))
rt, rf = rt + lf, rf + lf
print(f"pytest: {pt - pf} passed, {pf} failed; rostest: {rt - rf} passed, {rf} failed")
print(f"{pt + rt - pf - rf} passed, {pf + rf} failed")
units = [fn for fn in glob.glob(sys.argv[2] + "/**/rosunit-*.xml", recursive=True) if count([fn], say=False)[0] > 0]
if len(units) < int(sys.argv[3]):
    print(f"rostest: only {len(units)} test nodes left results for {sys.argv[3]} <test> entries: "
          f"a test node died before it ran (see .ws/run_tests.log)")
    sys.exit(3)
PY
[ $? -ne 0 ] && rt_rc=1
echo "suite took $(( $(date +%s) - start )) s"
[ $py_rc -eq 0 ] && [ $rt_rc -eq 0 ] && exit 0
echo "TEST SUITE FAILED (pytest exit $py_rc, rostest exit $rt_rc)"
exit 1
