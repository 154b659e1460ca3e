"""Pitlane's CarRacing-v3 for Python: Gymnasium's env, byte for byte, from a Rust world.

- `gymnasium.make("pitlane/CarRacing-v3", ...)` after `import pitlane`, or
  `gymnasium.make("pitlane:pitlane/CarRacing-v3", ...)` without it (Gymnasium 1.x imports the
  module named before the colon; it has no plugin entry points any more);
- `pitlane.CarRacing(...)`: the env class itself (no time limit, as Gymnasium's class);
- `pitlane.make_vec(num_envs, num_threads=None, ...)`: a `gymnasium.vector.VectorEnv` stepping
  the worlds in Rust on a thread pool (also `gymnasium.make_vec("pitlane/CarRacing-v3", n)`).

Arguments beyond Gymnasium's: `obs_mode` = "exact" (the default: Gymnasium's pixels),
"fast" (drawn straight at 96x96) or "off" (black; physics and rewards only).
"""

from __future__ import annotations

import gymnasium as gym

from ._pitlane import MAX_EPISODE_STEPS
from .env import OBS_MODES, SENSOR_NAMES, CarRacing, InvalidAction
from .vector import CarRacingVectorEnv, make_vec

__all__ = ["CarRacing", "CarRacingVectorEnv", "InvalidAction", "make_vec", "ENV_ID", "SENSOR_NAMES", "OBS_MODES", "MAX_EPISODE_STEPS"]

ENV_ID = "pitlane/CarRacing-v3"


def register_envs() -> None:
    """Registers `pitlane/CarRacing-v3` with Gymnasium (done on import; safe to call again)."""
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="pitlane.env:CarRacing",
        vector_entry_point="pitlane.vector:CarRacingVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        reward_threshold=900,
    )


register_envs()
