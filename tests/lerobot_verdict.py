"""What the real consumers make of each dataset given: `ok`, or why not.

usage: lerobot_verdict.py DATASET... (prints one JSON object per dataset: {"root", "ok", "why"})

A dataset is `ok` when lerobot 0.6.1 loads it and reads back every frame consistently, and
Rerun 0.36 could import it. It is not ok when:
  - lerobot refuses it: `LeRobotDataset(...)` raises, with or without `delta_timestamps`
    (lerobot checks that the deltas are multiples of 1/fps), or `ds[i]` raises for some frame;
  - lerobot misreads it, silently: a frame's `index` is not its position, `frame_index` does
    not count 0, 1, … within each episode, `timestamp` is not frame_index / fps (lerobot's time
    windows are then wrong), the rows are not `total_frames` (len(ds) comes from info.json), a
    feature's tensor has another shape than info.json declares, `task` is not a string, or the
    episode index's `dataset_from_index`/`dataset_to_index` do not bracket the episode's frames;
  - its floats are not finite: lerobot loads a NaN as it is, and `lerobot-train`'s normalisers
    then train on NaN;
  - Rerun cannot import it (`../shared/spec/lerobot-v3.md` §8: `chunks_size` and `data_path`
    in info.json, every episode's data file named by `data_path`).
"""
import json, os, sys, tempfile, traceback

os.environ["HF_HUB_OFFLINE"] = "1"
import logging

logging.disable(logging.WARNING)
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def rerun_requirements(root):
    info = json.load(open(os.path.join(root, "meta/info.json")))
    cs = info.get("chunks_size")
    if not (isinstance(cs, int) and not isinstance(cs, bool) and cs > 0):
        return f"Rerun: chunks_size is {cs!r}"
    if not isinstance(info.get("data_path"), str):
        return "Rerun: no data_path"
    return None


def verdict(root):
    os.environ["HF_DATASETS_CACHE"] = tempfile.mkdtemp(prefix="hf-verdict-")
    try:
        why = rerun_requirements(root)
        if why:
            return why
        info = json.load(open(os.path.join(root, "meta/info.json")))
        ds = LeRobotDataset("local/verdict", root=root)
        n = len(ds)
        if len(ds.hf_dataset) != n:
            return f"misread: {len(ds.hf_dataset)} rows loaded, len(ds) {n} (from total_frames)"
        fps = ds.fps
        episodes = ds.meta.episodes
        bounds = {int(e["episode_index"]): (int(e["dataset_from_index"]), int(e["dataset_to_index"])) for e in episodes}
        frame_in_episode, last_episode = 0, None
        for i in range(n):
            item = ds[i]
            ep = int(item["episode_index"])
            if ep != last_episode:
                frame_in_episode, last_episode = 0, ep
            if int(item["index"]) != i:
                return f"misread: frame {i} has index {int(item['index'])}"
            if int(item["frame_index"]) != frame_in_episode:
                return f"misread: frame {i} has frame_index {int(item['frame_index'])}, expected {frame_in_episode}"
            if abs(float(item["timestamp"]) - frame_in_episode / fps) > 1e-4:
                return f"misread: frame {i} has timestamp {float(item['timestamp'])} at fps {fps}"
            lo, hi = bounds.get(ep, (None, None))
            if lo is None or not (lo <= i < hi):
                return f"misread: frame {i} of episode {ep} is outside its dataset_from/to_index {lo}..{hi}"
            if not isinstance(item["task"], str):
                return f"misread: task is {item['task']!r}"
            for name, spec in info["features"].items():
                v = item.get(name)
                if not isinstance(v, torch.Tensor):
                    return f"misread: {name} is {type(v).__name__}"
                shape = tuple(spec["shape"])
                want = (shape[2], shape[0], shape[1]) if spec["dtype"] == "image" else (() if shape == (1,) else shape)
                if tuple(v.shape) != want:
                    return f"misread: {name} has shape {tuple(v.shape)}, declared {want}"
                if v.is_floating_point() and not torch.isfinite(v).all():
                    return f"not finite: {name} of frame {i}"
            frame_in_episode += 1
        # lerobot's own check of the time grid: deltas must be multiples of 1/fps.
        deltas = {"action": [0.0, 0.02, 0.04], "observation.image": [-0.02, 0.0]}
        dd = LeRobotDataset("local/verdict", root=root, delta_timestamps=deltas)
        dd[0], dd[len(dd) - 1]
        return None
    except Exception as e:  # noqa: BLE001 - every refusal is a verdict
        return f"refused: {type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}"


for root in sys.argv[1:]:
    why = verdict(root)
    print(json.dumps({"root": root, "ok": why is None, "why": why}), flush=True)
