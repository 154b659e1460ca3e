"""LeRobot 0.6.1 in Pitlane's world: `lerobot-train` on a `pitlane record` dataset with periodic
evaluation in Pitlane (`--env.type=pitlane`, the lerobot_env_pitlane plugin), then
`lerobot-eval` of the checkpoint it saved, reporting LeRobot's own metrics. A tiny budget: a few
training steps of ACT, one evaluation episode each.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

BIN = Path(sys.executable).parent
OFFLINE = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "TOKENIZERS_PARALLELISM": "false"}


def pitlane_binary() -> Path:
    if "PITLANE_BIN" in os.environ:
        return Path(os.environ["PITLANE_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    return target / "debug" / "pitlane"


def run(args: list[str], log: Path) -> str:
    proc = subprocess.run(args, env=OFFLINE, capture_output=True, text=True, timeout=900)
    log.write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(args[:2])} exited with {proc.returncode}:\n{(proc.stdout + proc.stderr)[-4000:]}")
    return (proc.stdout + proc.stderr).replace("\r", "\n")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    pitlane = pitlane_binary()
    if not pitlane.is_file():
        pytest.fail(f"{pitlane} is missing: build it (cargo build) or set PITLANE_BIN")
    out = tmp_path_factory.mktemp("lerobot") / "expert"
    subprocess.run([str(pitlane), "record", "--driver", "expert", "--episodes", "2", "--max-steps", "150", "--seed", "0", "--out", str(out)], check=True, capture_output=True)
    return out


def act_policy() -> list[str]:
    # ResNet18's ImageNet weights cannot be fetched here: the backbone starts from scratch.
    return ["--policy.type=act", "--policy.pretrained_backbone_weights=null", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.n_action_steps=10"]


def test_lerobot_trains_on_a_pitlane_dataset_and_evaluates_in_pitlane(dataset, tmp_path):
    train_dir = tmp_path / "train"
    out = run(
        [str(BIN / "lerobot-train"), f"--dataset.root={dataset}", "--dataset.repo_id=local/pitlane-expert", *act_policy(),
         "--env.type=pitlane", "--env.obs_mode=fast", "--steps=4", "--batch_size=4", "--num_workers=0", "--log_freq=1",
         "--env_eval_freq=4", "--save_freq=4", "--eval.n_episodes=1", "--eval.batch_size=1", "--wandb.enable=false",
         f"--output_dir={train_dir}"],
        tmp_path / "train.log",
    )
    # The periodic evaluation ran in Pitlane's world and reported LeRobot's metrics.
    assert "Suite overall aggregated" in out and "pc_success" in out, out[-3000:]
    config = json.loads((train_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    assert config["env"]["type"] == "pitlane"

    eval_dir = tmp_path / "eval"
    run(
        [str(BIN / "lerobot-eval"), f"--policy.path={train_dir / 'checkpoints' / 'last' / 'pretrained_model'}", "--policy.device=cpu",
         "--env.type=pitlane", "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={eval_dir}"],
        tmp_path / "eval.log",
    )
    info = json.loads((eval_dir / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 1
    assert 0.0 <= overall["pc_success"] <= 100.0
    # One episode of CarRacing: -0.1 a step, up to ~1000 for a lap; -100 on leaving the field.
    assert -200.0 <= overall["avg_sum_reward"] <= 1000.0
    videos = list(eval_dir.glob("videos/**/*.mp4"))
    assert videos and videos[0].stat().st_size > 0, "lerobot-eval wrote no video of the render() frames"
