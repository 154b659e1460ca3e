#!/usr/bin/env bash
# Env throughput of Pitlane, Gymnasium 1.4.0 and envpool 1.2.5, measured in one run on the
# same machine, one after the other (each single-threaded). Needs the venvs .ci/run makes
# (or GYM_PY / ENVPOOL_PY pointing at pythons with gymnasium[box2d] / envpool).
# Usage: benches/env_side_by_side.sh [STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-3000}
tools=../shared/tools/gymnasium
gym_py=${GYM_PY:-.venv-gym/bin/python}
envpool_py=${ENVPOOL_PY:-.venv-envpool/bin/python}
cargo build --release --quiet
echo "== pitlane fast"; ./target/release/pitlane bench env --render fast --steps $((steps * 10)) --json
echo "== pitlane exact"; ./target/release/pitlane bench env --render exact --steps "$steps" --json
echo "== gymnasium"; "$gym_py" "$tools/bench_gym.py" --steps "$steps" --runs 3 --resets 20 | tail -1
echo "== envpool"; "$envpool_py" "$tools/bench_envpool.py" --steps "$steps" --runs 3 | tail -1
# Exact mode against envpool, interleaved (the machine drifts between runs): three rounds, each
# the median of three Pitlane runs beside envpool's median of three.
echo "== exact vs envpool, interleaved"
for round in 1 2 3; do
    ours=$(for _ in 1 2 3; do ./target/release/pitlane bench env --render exact --steps "$steps" --json; done \
        | python3 -c 'import json,sys; v=sorted(json.loads(l)["steps_per_s"] for l in sys.stdin); print(round(v[1]))')
    theirs=$("$envpool_py" "$tools/bench_envpool.py" --steps "$steps" --runs 3 | tail -1 \
        | python3 -c 'import json,sys; print(round(json.loads(sys.stdin.read())["summary"]["median_env_steps_per_s"]))')
    echo "round $round: pitlane exact $ours steps/s, envpool $theirs steps/s, ratio $(python3 -c "print(round($ours / $theirs, 2))")"
done
