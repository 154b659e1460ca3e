#!/usr/bin/env python3
"""One measurement for benches/python_side_by_side.py, printed as a JSON line.

    single IMPL STEPS         IMPL: pitlane-exact | pitlane-fast | pitlane-exact-make | gymnasium | envpool
    vector IMPL MODE N T STEPS_PER_ENV     IMPL: pitlane | envpool; MODE: exact | fast
    overhead MODE STEPS ROUNDS             pitlane.CarRacing's loop beside the same loop in Rust,
                                           alternating in one process; MODE: exact | fast | off

Every loop steps uniform random actions drawn before the clock starts, and resets when an
episode ends (envpool and the vector envs reset themselves). Runs in whichever virtualenv has the
implementation (pitlane and gymnasium in one, envpool in another).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def random_actions(n: int, shape=()) -> np.ndarray:
    rng = np.random.default_rng(12345)
    return rng.uniform([-1, 0, 0], [1, 1, 1], size=(n, *shape, 3)).astype(np.float32)


def timed_loop(env, actions) -> float:
    """Seconds for a step of each action from a reset with seed 0, resetting when an episode ends
    (the loop the Rust side repeats in `_native_loop_seconds`)."""
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start


def single(impl: str, steps: int) -> dict:
    actions = random_actions(steps)
    if impl == "envpool":
        import envpool

        env = envpool.make("CarRacing-v3", env_type="gymnasium", num_envs=1, num_threads=1, seed=0)
        env.reset()
        start = time.perf_counter()
        for a in actions:
            env.step(a[None])
        return {"steps_per_s": steps / (time.perf_counter() - start)}
    import gymnasium as gym

    if impl == "gymnasium":
        env = gym.make("CarRacing-v3")
    else:
        import pitlane

        mode = impl.split("-")[1]
        env = gym.make("pitlane/CarRacing-v3", obs_mode=mode) if impl.endswith("-make") else pitlane.CarRacing(obs_mode=mode)
    return {"steps_per_s": steps / timed_loop(env, actions)}


def vector(impl: str, mode: str, n: int, threads: int, steps_per_env: int) -> dict:
    actions = random_actions(steps_per_env, (n,))
    before = rss_mb()
    if impl == "envpool":
        import envpool

        assert mode == "exact", "envpool draws Gymnasium's pictures only"
        env = envpool.make("CarRacing-v3", env_type="gymnasium", num_envs=n, batch_size=n, num_threads=threads, seed=0)
        env.reset()
    else:
        import pitlane

        env = pitlane.make_vec(n, num_threads=threads, obs_mode=mode)
        env.reset(seed=0)
    env.step(actions[0])
    after = rss_mb()
    start = time.perf_counter()
    for a in actions[1:]:
        env.step(a)
    seconds = time.perf_counter() - start
    return {"steps_per_s": n * (steps_per_env - 1) / seconds, "rss_per_env_mb": (after - before) / n}


def overhead(mode: str, steps: int, rounds: int) -> dict:
    """Per-step time of `pitlane.CarRacing.step` from Python and of the same steps in Rust,
    alternating block by block in this process (so drift hits both alike): the median
    difference is what crossing into Python costs."""
    import pitlane
    import pitlane._pitlane as native

    actions = random_actions(steps)
    env = pitlane.CarRacing(obs_mode=mode)
    py_us, rust_us = [], []
    for _ in range(rounds):
        py_us.append(timed_loop(env, actions) / steps * 1e6)
        rust_us.append(native._native_loop_seconds(mode, actions) / steps * 1e6)
    diffs = sorted(p - r for p, r in zip(py_us, rust_us))
    return {"python_us": sorted(py_us)[rounds // 2], "rust_us": sorted(rust_us)[rounds // 2], "overhead_us": diffs[rounds // 2], "overhead_min_us": diffs[0], "overhead_max_us": diffs[-1]}


if __name__ == "__main__":
    kind, *args = sys.argv[1:]
    if kind == "single":
        out = single(args[0], int(args[1]))
    elif kind == "overhead":
        out = overhead(args[0], int(args[1]), int(args[2]))
    else:
        out = vector(args[0], args[1], int(args[2]), int(args[3]), int(args[4]))
    print(json.dumps(out))
