"""envpool 1.2.5's CarRacing-v3, one env, random actions: env steps per second, as one JSON line.

Usage: envpool_one.py --steps N [--num-threads T]   (T = 0: envpool's default thread count)
"""

import argparse
import json
import time

import envpool
import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("--steps", type=int, default=3000)
ap.add_argument("--num-threads", type=int, default=1)
args = ap.parse_args()
env = envpool.make("CarRacing-v3", env_type="gymnasium", num_envs=1, num_threads=args.num_threads, seed=0)
rng = np.random.default_rng(12345)
actions = rng.uniform([-1.0, 0.0, 0.0], [1.0, 1.0, 1.0], size=(args.steps, 1, 3)).astype(np.float32)
env.reset()
start = time.perf_counter()
for a in actions:
    env.step(a)
elapsed = time.perf_counter() - start
print(json.dumps({"impl": "envpool " + envpool.__version__, "num_threads": args.num_threads, "steps": args.steps, "steps_per_s": args.steps / elapsed}))
