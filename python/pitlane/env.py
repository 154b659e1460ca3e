"""`pitlane.CarRacing`: Gymnasium's CarRacing-v3 with Pitlane's Rust world underneath.

Same constructor, spaces, `reset(seed=, options=)` / `step()` semantics and rewards as
`gymnasium.envs.box2d.CarRacing`; with the default `obs_mode="exact"` the same observation
bytes. `info` holds Gymnasium's `lap_finished` (on termination) plus `sensors` (the 7 values of
the indicator bar, `SENSOR_NAMES` order) and `tiles_visited`.
"""

from __future__ import annotations

import operator
import secrets
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import InvalidAction as _GymInvalidAction
from gymnasium.error import ResetNeeded
from gymnasium.utils import EzPickle

from . import _pitlane

SENSOR_NAMES: tuple[str, ...] = tuple(_pitlane.SENSOR_NAMES)
OBS_MODES = ("exact", "fast", "off")


class InvalidAction(_GymInvalidAction, ValueError):
    """An action the env cannot take: wrong shape or type, not a number, outside Discrete(5).

    Both a `gymnasium.error.InvalidAction` (what Gymnasium's discrete CarRacing raises) and a
    `ValueError`.
    """


def observation_space() -> spaces.Box:
    return spaces.Box(low=0, high=255, shape=tuple(_pitlane.OBS_SHAPE), dtype=np.uint8)


def action_space(continuous: bool) -> spaces.Space:
    if continuous:
        # steer (-1 full left), gas, brake, exactly as Gymnasium declares it.
        return spaces.Box(np.array([-1, 0, 0]).astype(np.float32), np.array([+1, +1, +1]).astype(np.float32))
    return spaces.Discrete(5)  # nothing, right, left, gas, brake


def continuous_action(action: Any) -> np.ndarray:
    """`action` as `[steer, gas, brake]` float64, or `InvalidAction` saying what is wrong."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidAction(f"the action {action!r} is not three numbers [steer, gas, brake]: {e}") from None
    if a.shape != (3,):
        raise InvalidAction(f"the action has shape {a.shape}: CarRacing's continuous action is [steer, gas, brake], shape (3,)")
    return a


def discrete_action(action: Any) -> int:
    try:
        return operator.index(action)
    except TypeError:
        raise InvalidAction(f"the action {action!r} is not an integer: with continuous=False the action space is Discrete(5)") from None


def check_seed(seed: int | None) -> None:
    """Pitlane's limit on seeds, after Gymnasium's own checks (a Python int, not negative)."""
    if seed is not None and not 0 <= seed < 2**64:
        raise ValueError(f"seed {seed} is outside what Pitlane takes: an integer from 0 to 2**64 - 1")


class CarRacing(gym.Env, EzPickle):
    """CarRacing-v3. `obs_mode`: "exact" (Gymnasium's bytes), "fast" (drawn at 96x96: close to
    them, several times faster) or "off" (black: physics and rewards only).

    Like Gymnasium's class it has no time limit of its own: `gym.make("pitlane/CarRacing-v3")`
    adds the 1000-step `TimeLimit`. Pickling or copying gives a new env made with the same
    arguments, not yet reset, as Gymnasium's `EzPickle` does.
    """

    metadata = {"render_modes": ["rgb_array", "state_pixels"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        verbose: bool = False,
        lap_complete_percent: float = 0.95,
        domain_randomize: bool = False,
        continuous: bool = True,
        obs_mode: str = "exact",
    ):
        EzPickle.__init__(self, render_mode, verbose, lap_complete_percent, domain_randomize, continuous, obs_mode)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']} or None "
                "(gym.make(..., render_mode='human') shows the rgb_array frames in a pygame window)"
            )
        self.render_mode = render_mode
        self.verbose = verbose
        self.lap_complete_percent = lap_complete_percent
        self.domain_randomize = domain_randomize
        self.continuous = continuous
        self.obs_mode = obs_mode
        self._world = _pitlane.World(
            lap_complete_percent=float(lap_complete_percent), domain_randomize=bool(domain_randomize), continuous=bool(continuous), obs_mode=obs_mode
        )
        self.observation_space = observation_space()
        self.action_space = action_space(self.continuous)
        self._obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and not self._world.is_reset:
            # The first reset without a seed: draw one, so that np_random_seed tells it.
            seed = secrets.randbits(64)
        super().reset(seed=seed)  # Gymnasium's checks of the seed, and np_random
        check_seed(seed)
        randomize = options.get("randomize") if isinstance(options, dict) else None
        obs, _, _, _, sensors, tiles, _ = self._world.reset(seed, None if randomize is None else bool(randomize))
        self._obs = obs
        return obs, {"sensors": sensors, "tiles_visited": tiles}

    def step(self, action):
        if not self._world.is_reset:
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        try:
            if self.continuous:
                a = continuous_action(action)
                obs, reward, terminated, truncated, sensors, tiles, lap = self._world.step_continuous(a[0], a[1], a[2])
            else:
                obs, reward, terminated, truncated, sensors, tiles, lap = self._world.step_discrete(discrete_action(action))
        except ValueError as e:
            if isinstance(e, InvalidAction):
                raise
            raise InvalidAction(str(e)) from None
        self._obs = obs
        info = {"sensors": sensors, "tiles_visited": tiles}
        if lap is not None:
            info["lap_finished"] = lap
        return obs, reward, terminated, truncated, info

    @property
    def track(self) -> list[tuple[float, float, float, float]]:
        """The track of the last reset, as Gymnasium's `env.unwrapped.track`: (alpha, beta, x, y) per point."""
        return self._world.track()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'You can specify the render_mode at initialization, e.g. gym.make("pitlane/CarRacing-v3", render_mode="rgb_array")'
            )
            return None
        if not self._world.is_reset:
            return None  # as Gymnasium's: nothing to draw before the first reset
        if self.render_mode == "state_pixels":
            return self._obs.copy()
        return self._world.render_rgb()

    def close(self):
        pass
