#!/usr/bin/env bash
# The main job, set-up included: ./run_main.sh
# Sets everything up (./setup.sh), then runs one full traded-control episode
# through teleop.launch, headless, on simulated time: Early mode, a Normal
# simulated user picking three objects. Prints the episode's row of the paper's
# Table III (under the paper's own table) and where the timeline plot went.
# Options (environment): MODE=early|late USER_KIND=normal|noisy|biased SEED=0 TRACKER=particle|gaussian
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$ROOT"
"$ROOT/setup.sh" || { echo "set-up failed" >&2; exit 1; }
set +u; source "$ROOT/env.sh"; set -u
MODE="${MODE:-early}"; USER_KIND="${USER_KIND:-normal}"; SEED="${SEED:-0}"; TRACKER="${TRACKER:-particle}"
OUT="$ROOT/results/main"
mkdir -p "$OUT"
rm -f "$OUT/episode.json"
echo "=== roslaunch tradedctl teleop.launch mode:=$MODE user:=$USER_KIND seed:=$SEED tracker:=$TRACKER (full log: $OUT/teleop.log) ==="
timeout 900 roslaunch tradedctl teleop.launch mode:="$MODE" user:="$USER_KIND" seed:="$SEED" tracker:="$TRACKER" \
  result_file:="$OUT/episode.json" exit_when_done:=true > "$OUT/teleop.log" 2>&1 &
pid=$!
tail -n +1 -f "$OUT/teleop.log" --pid=$pid 2>/dev/null | grep --line-buffered -E "traded_control: (decided|\[)|found [0-9]+ object|ready \(objects" &
wait $pid
rc=$?
sleep 0.5
if [ ! -f "$OUT/episode.json" ]; then
  echo "the episode did not finish (roslaunch exit $rc); see $OUT/teleop.log" >&2
  exit 1
fi
python -m tradedctl.experiments.teleop --from-json "$OUT/episode.json" --out "$OUT"
