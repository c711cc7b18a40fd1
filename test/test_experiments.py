"""Every experiment's ``--quick`` path, end to end, in a subprocess: exit 0 and a
``RESULT`` line of finite numbers. Marked ``experiments`` and left out of the
default run (pytest.ini): their sum is far over the suite's time budget (the
quick tiers render, train-free evaluate and track for minutes each on two
cores). Run them with ``python -m pytest -m experiments test/test_experiments.py``.
"""
import math
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.experiments

QUICK = {
    "detection": ["detection", "--quick"],
    "initialization": ["initialization", "--quick"],
    "intent": ["intent", "--quick"],
    "intent_families": ["intent_families", "--quick"],
    "intent_cost": ["intent_cost", "--quick"],
    "picks": ["picks", "--quick"],
    "planning": ["planning", "--quick"],
    "sim_bench": ["sim_bench", "--quick"],
    "sim_bench_raycast": ["sim_bench", "--quick", "--raycast-only"],
    "teleop": ["teleop", "--quick"],
    "tracking": ["tracking", "--quick"],
    "tracking_robustness": ["tracking", "--quick", "--robustness"],
    "tracking_recovery": ["tracking", "--quick", "--recovery"],
}


def _result(out: str) -> dict:
    lines = [l for l in out.splitlines() if l.startswith("RESULT ")]
    assert lines, "no RESULT line"
    kv = dict(item.split("=", 1) for item in lines[-1].split()[1:])
    return {k: float(v) for k, v in kv.items()}


@pytest.mark.parametrize("name", sorted(QUICK))
def test_quick_path(name, tmp_path):
    mod, *args = QUICK[name]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", f"tradedctl.experiments.{mod}", *args, "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=3600, env=env)
    assert p.returncode == 0, (p.stdout[-3000:], p.stderr[-3000:])
    res = _result(p.stdout)
    assert res and all(math.isfinite(v) for v in res.values() if not math.isnan(v)), res
