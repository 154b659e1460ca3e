"""Pitlane's `dataset delete` beside lerobot-edit-dataset's delete_episodes on the same dataset.

Usage: lerobot_delete_compare.py PITLANE_RESULT LEROBOT_RESULT

Both are loaded with lerobot 0.6.1's LeRobotDataset; they must hold the same episodes, frames and
per-frame indices (episode_index renumbered from 0, index contiguous), the same frames' values,
and meta/info.json totals and meta/stats.json (mean, std, min, max, count per feature) that agree.
Prints DELETE_SAME on success.
"""

import json
import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def load(root: Path):
    ds = LeRobotDataset(repo_id="local/" + root.name, root=root)
    return ds, json.loads((root / "meta/info.json").read_text()), json.loads((root / "meta/stats.json").read_text())


ours, ours_info, ours_stats = load(Path(sys.argv[1]))
theirs, theirs_info, theirs_stats = load(Path(sys.argv[2]))
for key in ["total_episodes", "total_frames", "total_tasks"]:
    assert ours_info[key] == theirs_info[key], (key, ours_info[key], theirs_info[key])
assert ours_info["splits"] == theirs_info["splits"], (ours_info["splits"], theirs_info["splits"])
assert len(ours) == len(theirs), (len(ours), len(theirs))
columns = ["episode_index", "index", "frame_index", "timestamp", "observation.state", "action", "action.class", "source"]
a, b = ours.hf_dataset.with_format("numpy"), theirs.hf_dataset.with_format("numpy")
for column in columns:
    x, y = np.asarray(a[column]), np.asarray(b[column])
    assert np.array_equal(x, y), f"{column} differs"
for i in [0, len(ours) // 2, len(ours) - 1]:
    assert np.array_equal(ours[i]["observation.image"].numpy(), theirs[i]["observation.image"].numpy()), f"image {i} differs"
# lerobot's delete_episodes keeps each kept episode's statistics as they were, so its stats.json
# still describes episode_index and index before the renumbering (mean 1.0 for episodes 0 and 2
# left as 0 and 1); Pitlane's describe the renumbered columns, which the check below holds to
# the frames themselves.
renumbered = {"episode_index", "index"}
for feature in renumbered:
    values = np.asarray(a[feature], dtype=float)
    assert np.isclose(ours_stats[feature]["mean"][0], values.mean()), feature
    assert ours_stats[feature]["min"][0] == values.min() and ours_stats[feature]["max"][0] == values.max(), feature
for feature, stats in theirs_stats.items():
    if feature in renumbered:
        continue
    for stat in ["mean", "std", "min", "max", "count"]:
        if stat not in stats:
            continue
        got, want = np.asarray(ours_stats[feature][stat], dtype=float), np.asarray(stats[stat], dtype=float)
        assert np.allclose(got, want, rtol=1e-6, atol=1e-6), (feature, stat, got, want)
print(f"DELETE_SAME: {ours_info['total_episodes']} episodes, {ours_info['total_frames']} frames; indices, frames and statistics as lerobot-edit-dataset's")
