#!/usr/bin/env bash
# MyNet training samples/s and inference latency: Pitlane (MyNet's written-out step, then
# candle's autograd) and PyTorch, one after the other in the same run, on random data, 2 threads
# each.
#   TORCH_PYTHON=path/to/python-with-torch benches/train_side_by_side.sh
# (`python3 -m venv .venv-torch && .venv-torch/bin/pip install torch numpy` gives one.)
set -euo pipefail
cd "$(dirname "$0")/.."
python="${TORCH_PYTHON:-.venv-torch/bin/python}"
[ -x "$python" ] || { echo "no Python with torch at $python: set TORCH_PYTHON" >&2; exit 1; }
cargo build --release -q
pitlane="${CARGO_TARGET_DIR:-target}/release/pitlane"
for input in gray rgb; do
    "$pitlane" bench train --arch mynet --input "$input"
done
# The path MyNet's written-out step replaces (candle's autograd over the same custom ops).
for input in gray rgb; do
    "$pitlane" bench train --arch mynet --input "$input" --autograd --latency-calls 1
done
"$python" ../shared/tools/torch/bench_torch.py --nets MyNet --channels 1,3 --threads 2 --no-write
