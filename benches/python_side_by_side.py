#!/usr/bin/env python3
"""Pitlane from Python beside Gymnasium 1.4.0 and envpool 1.2.5, in one run on one machine.

    benches/python_side_by_side.py [--rounds 3] [--quick]

Each figure is one subprocess (benches/python_bench_one.py); rounds are interleaved (every
implementation once, then again) because machines of this kind drift by tens of percent between
runs; single-threaded measurements are pinned to CPU 0 with taskset, two-thread ones to CPUs 0-1.
Prints the CPU, then tables of medians with the spread (min–max over rounds) and the ratios.

Needs: the pitlane wheel and gymnasium[box2d] in PITLANE_PY (default: the venv tests/python.sh
uses) and envpool 1.2.5 in ENVPOOL_PY (default ~/.cache/pitlane/venv-envpool; make bench-venvs).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent
CACHE = Path(os.environ.get("PITLANE_CACHE", Path.home() / ".cache" / "pitlane"))
PITLANE_PY = os.environ.get("PITLANE_PY", str(CACHE / "venv-lerobot-0.6.1" / "bin" / "python"))
ENVPOOL_PY = os.environ.get("ENVPOOL_PY", str(CACHE / "venv-envpool" / "bin" / "python"))


def cpu() -> str:
    model, flags = platform.processor() or "?", set()
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[1].split())
    simd = [f for f in ("sse4_2", "avx2", "bmi2", "avx512f", "avx512bw") if f in flags]
    return f"{model}, {os.cpu_count()} CPUs, {' '.join(simd)}"


def measure(python: str, cores: str, *args) -> dict:
    out = subprocess.run(["taskset", "-c", cores, python, str(HERE / "python_bench_one.py"), *map(str, args)], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{python} {' '.join(map(str, args))} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def spread(values: list[float]) -> str:
    return f"{statistics.median(values):,.0f} ({min(values):,.0f}–{max(values):,.0f})"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    a = p.parse_args()
    scale = 0.2 if a.quick else 1.0
    print(f"CPU: {cpu()}")

    single = {
        "pitlane-exact": (PITLANE_PY, 2000),
        "pitlane-exact-make": (PITLANE_PY, 2000),
        "envpool": (ENVPOOL_PY, 2000),
        "gymnasium": (PITLANE_PY, 300),
        "pitlane-fast": (PITLANE_PY, 20000),
    }
    runs: dict[str, list[float]] = {k: [] for k in single}
    for r in range(a.rounds):
        for impl, (python, steps) in single.items():
            runs[impl].append(measure(python, "0", "single", impl, max(50, int(steps * scale)))["steps_per_s"])
        print(f"single env, round {r + 1}: " + ", ".join(f"{k} {v[-1]:,.0f}" for k, v in runs.items()), flush=True)
    print("\n## Single env, one core, random actions (steps/s: median (min–max) over rounds)\n")
    print("| implementation | steps/s | vs envpool |")
    print("| --- | ---: | ---: |")
    envpool = statistics.median(runs["envpool"])
    names = {
        "pitlane-exact": "Pitlane `exact`, `pitlane.CarRacing`",
        "pitlane-exact-make": "Pitlane `exact`, `gym.make` (wrappers)",
        "pitlane-fast": "Pitlane `fast`, `pitlane.CarRacing`",
        "envpool": "envpool 1.2.5, `num_envs=1, num_threads=1`",
        "gymnasium": "Gymnasium 1.4.0, `gym.make`",
    }
    for impl, label in names.items():
        print(f"| {label} | {spread(runs[impl])} | {statistics.median(runs[impl]) / envpool:.2f}× |")
    print("\nWhat crossing into Python costs per step (`pitlane.CarRacing.step` beside the same steps in Rust, alternating in one process, one core):\n")
    print("| obs_mode | from Python | in Rust | difference: median (min–max) |")
    print("| --- | ---: | ---: | ---: |")
    for mode, steps in (("exact", 300), ("fast", 2000), ("off", 5000)):
        o = measure(PITLANE_PY, "0", "overhead", mode, max(50, int(steps * scale)), 9)
        print(f"| `{mode}` | {o['python_us']:.1f} µs | {o['rust_us']:.1f} µs | {o['overhead_us']:.1f} µs ({o['overhead_min_us']:.1f}–{o['overhead_max_us']:.1f}) |")

    # What two cores give at all: two single-env processes at once, one per core, beside one alone.
    alone, pair = [], []
    for _ in range(a.rounds):
        alone.append(measure(PITLANE_PY, "0", "single", "pitlane-exact", max(50, int(2000 * scale)))["steps_per_s"])
        procs = [
            subprocess.Popen(["taskset", "-c", c, PITLANE_PY, str(HERE / "python_bench_one.py"), "single", "pitlane-exact", str(max(50, int(2000 * scale)))], stdout=subprocess.PIPE, text=True)
            for c in ("0", "1")
        ]
        pair.append(sum(json.loads(p.communicate()[0].strip().splitlines()[-1])["steps_per_s"] for p in procs))
    print(
        f"\nThis machine's two cores: two single-env `exact` processes at once give {statistics.median(pair):,.0f} steps/s together, "
        f"one alone {statistics.median(alone):,.0f}: {statistics.median(pair) / statistics.median(alone):.2f}× (the ceiling of any 2-thread figure below)"
    )

    sizes = [1, 4, 16, 64]
    grid = [(impl, n, t) for n in sizes for t in (1, 2) for impl in ("pitlane", "envpool")]
    vec: dict[tuple, list[dict]] = {g: [] for g in grid}
    fast: dict[tuple, list[dict]] = {(n, t): [] for n in sizes for t in (1, 2)}
    for r in range(a.rounds):
        for impl, n, t in grid:
            python = PITLANE_PY if impl == "pitlane" else ENVPOOL_PY
            per_env = max(8, int(max(20, 1600 // n) * scale))
            vec[impl, n, t].append(measure(python, "0" if t == 1 else "0,1", "vector", impl, "exact", n, t, per_env))
        for n in sizes:
            for t in (1, 2):
                fast[n, t].append(measure(PITLANE_PY, "0" if t == 1 else "0,1", "vector", "pitlane", "fast", n, t, max(8, int(max(50, 8000 // n) * scale))))
        print(f"vector, round {r + 1} done", flush=True)
    print("\n## Vector env, `exact` (env-steps/s: median (min–max) over rounds)\n")
    print("| num_envs | threads | Pitlane | envpool | ratio | Pitlane 2 threads / 1 | Pitlane `fast` | RSS per env (Pitlane / envpool) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for n in sizes:
        for t in (1, 2):
            ours = [m["steps_per_s"] for m in vec["pitlane", n, t]]
            theirs = [m["steps_per_s"] for m in vec["envpool", n, t]]
            scaling = statistics.median(ours) / statistics.median(m["steps_per_s"] for m in vec["pitlane", n, 1]) if t == 2 else float("nan")
            mem = f"{statistics.median(m['rss_per_env_mb'] for m in vec['pitlane', n, t]):.1f} / {statistics.median(m['rss_per_env_mb'] for m in vec['envpool', n, t]):.1f} MB"
            print(
                f"| {n} | {t} | {spread(ours)} | {spread(theirs)} | {statistics.median(ours) / statistics.median(theirs):.2f}× | "
                f"{'' if t == 1 else f'{scaling:.2f}×'} | {spread([m['steps_per_s'] for m in fast[n, t]])} | {mem} |"
            )


if __name__ == "__main__":
    main()
