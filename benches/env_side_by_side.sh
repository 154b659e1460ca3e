#!/usr/bin/env bash
# Pitlane's env beside envpool 1.2.5's CarRacing-v3 (and Gymnasium 1.4.0's), in one run on one
# machine, made to hold across machines of this kind:
#   - the CPU, its vector flags, the date and the load are printed first;
#   - three interleaved rounds (the machine drifts between runs): Pitlane exact, fast and off, and
#     envpool with num_threads=1, each pinned to core 0 (taskset), then envpool with its default
#     threads, unpinned; every figure the median of three runs; the ratio per round;
#   - instructions per step from callgrind (repeatable on a noisy machine): the difference of two
#     runs of different lengths, so setup is left out (CALLGRIND=0 skips it).
#   - BEFORE=path/to/an/older/pitlane adds its exact and fast figures to every round and its
#     instruction counts, so a change is measured against its baseline in the same run.
# Usage: benches/env_side_by_side.sh [STEPS]   (exact steps per run; fast 5x and off 20x that)
# Needs the envpool venv (`make bench-venvs`; or ENVPOOL_PY).
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-2000}
target="${CARGO_TARGET_DIR:-target}"
pitlane="$target/release/pitlane"
envpool_py=${ENVPOOL_PY:-$HOME/.cache/pitlane/venv-envpool/bin/python}
cargo build --release --quiet
echo "date: $(date -u +%Y-%m-%dT%H:%MZ)"
echo "cpu: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; flags: $(grep -o -w -E 'avx2|bmi2|avx512f|avx512bw|fma' /proc/cpuinfo | sort -u | tr '\n' ' ')"
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
median3() { python3 -c 'import json,sys; v=sorted(json.loads(l)["steps_per_s"] for l in sys.stdin if l.strip()); print(round(v[len(v)//2]))'; }
ours() { for _ in 1 2 3; do taskset -c 0 "${3:-$pitlane}" bench env --render "$1" --steps "$2" --resets 0 --json; done | median3; }
before=${BEFORE:-}
envpool() { for _ in 1 2 3; do $3 "$envpool_py" benches/envpool_one.py --steps "$1" --num-threads "$2"; done | median3; }
for round in 1 2 3; do
    exact=$(ours exact "$steps"); fast=$(ours fast $((steps * 5))); off=$(ours off $((steps * 20)))
    one=$(envpool "$steps" 1 "taskset -c 0"); default=$(envpool "$steps" 0 "")
    echo "round $round: pitlane exact $exact, fast $fast, off $off steps/s; envpool $one (1 thread, pinned), $default (default threads); exact/envpool $(python3 -c "print(f'{$exact / $one:.2f}x (1 thread), {$exact / $default:.2f}x (default)')")"
    if [ -n "$before" ]; then
        b_exact=$(ours exact "$steps" "$before"); b_fast=$(ours fast $((steps * 5)) "$before")
        echo "round $round, before ($before): exact $b_exact, fast $b_fast steps/s; exact/envpool $(python3 -c "print(f'{$b_exact / $one:.2f}x')"); now/before: exact $(python3 -c "print(f'{$exact / $b_exact:.2f}x, fast {$fast / $b_fast:.2f}x')")"
    fi
done
if [ "${CALLGRIND:-1}" != 0 ] && command -v valgrind >/dev/null; then
    # (valgrind runs no AVX-512: the counts are of the AVX2 path where the CPU has both.)
    for bin in "$pitlane" $before; do
        for spec in exact:100:300 fast:500:1500 off:2000:6000; do
            IFS=: read -r mode short long <<< "$spec"
            count() { valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" bench env --render "$mode" --steps "$1" --resets 0 2>&1 >/dev/null | sed -n 's/.*Collected : //p'; }
            a=$(count "$short"); b=$(count "$long")
            echo "callgrind $mode ($bin): $(python3 -c "print(f'{($b - $a) / ($long - $short) / 1e6:.3f}')") M instructions per step"
        done
    done
fi
