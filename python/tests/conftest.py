"""Shared pieces of the pitlane tests: the Gymnasium reference file and its action scripts.

The suite runs in a virtualenv with the `pitlane` wheel, gymnasium 1.4.0 and Box2D (Gymnasium's
own CarRacing-v3, the reference the env is held to in this same process): `tests/compat.sh`.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

with warnings.catch_warnings():
    # Box2D's SWIG bindings (under Gymnasium's reference env) warn on import under Python 3.12.
    warnings.simplefilter("ignore", DeprecationWarning)
    import Box2D  # noqa: F401

REPO = Path(__file__).resolve().parents[2]
REFERENCE = Path(os.environ.get("PITLANE_REFERENCE", REPO.parent / "shared" / "reference" / "reference-dev.json"))


def load_reference() -> dict:
    if not REFERENCE.is_file():
        pytest.fail(f"the Gymnasium reference {REFERENCE} is missing: set PITLANE_REFERENCE to reference-dev.json")
    return json.loads(REFERENCE.read_text())


def script_actions(script: dict) -> list[np.ndarray]:
    """A reference script's actions, one per step: `[[count, [steer, gas, brake]], ...]`."""
    return [np.array(a, dtype=np.float32) for count, a in script["actions"] for _ in range(count)]


def rollout(env, seed: int, actions) -> dict:
    """Resets `env` with `seed` and plays `actions` until the episode ends."""
    obs, _ = env.reset(seed=seed)
    rewards, info, terminated, truncated = [], {}, False, False
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        rewards.append(r)
        if terminated or truncated:
            break
    return {"rewards": np.array(rewards), "terminated": terminated, "truncated": truncated, "lap_finished": info.get("lap_finished"), "obs": obs}
