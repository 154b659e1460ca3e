"""Holds a dataset's meta/stats.json to lerobot 0.6.1's own aggregation of its per-episode stats.

usage: lerobot_stats.py DATASET   (exit 0 and STATS_OK when every numeric feature agrees)

Pitlane keeps each episode's statistics in the episode index as `stats/<feature>/<stat>`, the
columns lerobot writes, and aggregates stats.json from them. Here lerobot's `aggregate_stats`
aggregates the same columns; every statistic must agree to rounding.
"""
import json, sys
import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.compute_stats import aggregate_stats

root = sys.argv[1]
index = pq.read_table(f"{root}/meta/episodes/chunk-000/file-000.parquet").to_pylist()
stored = json.load(open(f"{root}/meta/stats.json"))
per_episode = []
for row in index:
    stats = {}
    for column, value in row.items():
        if column.startswith("stats/") and value is not None:
            _, feature, stat = column.split("/", 2)
            stats.setdefault(feature, {})[stat] = np.asarray(value, dtype=np.float64)
    per_episode.append(stats)
if not per_episode or not per_episode[0]:
    sys.exit("no per-episode stats columns in the episode index")
expected = aggregate_stats(per_episode)
checked = 0
for feature, stats in expected.items():
    for stat, value in stats.items():
        got = np.asarray(stored[feature][stat], dtype=np.float64)
        if got.shape != np.asarray(value).shape or not np.allclose(got, value, rtol=1e-9, atol=1e-12):
            sys.exit(f"{feature}.{stat}: stats.json has {got.tolist()}, lerobot's aggregate_stats gives {np.asarray(value).tolist()}")
        checked += 1
print(f"{checked} statistics of {len(expected)} features over {len(per_episode)} episodes agree with lerobot's aggregate_stats")
print("STATS_OK")
