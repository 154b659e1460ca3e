"""`pitlane.CarRacingVectorEnv`: `num_envs` CarRacing-v3 worlds stepped in Rust on a thread pool.

A `gymnasium.vector.VectorEnv` that returns what `SyncVectorEnv` over `gym.make("CarRacing-v3")`
envs returns for the same seeds and actions — observations, rewards, terminations, truncations at
1000 steps, next-step autoreset, infos merged the way Gymnasium merges them — while the worlds
step in parallel with the GIL released. Each step writes the observations straight into one new
`(num_envs, 96, 96, 3)` array.
"""

from __future__ import annotations

import secrets
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _pitlane
from .env import InvalidAction, action_space, check_seed, observation_space


class CarRacingVectorEnv(VectorEnv):
    """`num_envs` CarRacing-v3 envs on `num_threads` threads (None: one per core, at most one per env).

    `reset(seed=s)` seeds env i with `s + i` (a list gives one seed per env), as SyncVectorEnv does.
    Only next-step autoreset is offered (Gymnasium's default): the step after an episode ends
    resets that env, returning reward 0 and ignoring its action.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        *,
        num_threads: int | None = None,
        render_mode: str | None = None,
        lap_complete_percent: float = 0.95,
        domain_randomize: bool = False,
        continuous: bool = True,
        obs_mode: str = "exact",
        max_episode_steps: int | None = 1000,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ):
        if AutoresetMode(autoreset_mode) != AutoresetMode.NEXT_STEP:
            raise ValueError(f"autoreset_mode {autoreset_mode!r}: pitlane's vector env autoresets on the next step (AutoresetMode.NEXT_STEP) only")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']} or None")
        if max_episode_steps is not None and max_episode_steps < 0:
            max_episode_steps = None  # gym.make's convention: -1 is no limit
        self._world = _pitlane.VecWorld(
            int(num_envs),
            num_threads=num_threads,
            lap_complete_percent=float(lap_complete_percent),
            domain_randomize=bool(domain_randomize),
            continuous=bool(continuous),
            obs_mode=obs_mode,
            max_episode_steps=max_episode_steps,
        )
        self.num_envs = self._world.num_envs
        self.num_threads = self._world.num_threads
        self.continuous = bool(continuous)
        self.render_mode = render_mode
        self.single_observation_space = observation_space()
        self.single_action_space = action_space(self.continuous)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._reset_once = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            super().reset(seed=seed)
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs: give one per env, one int (env i gets seed + i), or None")
        if not self._reset_once:
            # Envs never seeded draw a seed of their own, as Gymnasium's first unseeded reset does.
            seeds = [secrets.randbits(64) if s is None else s for s in seeds]
        for s in seeds:
            check_seed(s)
        randomize = None
        if isinstance(options, dict):
            if "reset_mask" in options:
                raise ValueError("options['reset_mask'] is not supported: pitlane's vector env resets all envs here and autoresets each on the step after it ends")
            if "randomize" in options:
                randomize = bool(options["randomize"])
        out = self._world.reset(seeds, randomize)
        self._reset_once = True
        return out[0], self._infos(out)

    def step(self, actions):
        if not self._reset_once:
            raise RuntimeError("Cannot call step() before calling reset()")
        try:
            if self.continuous:
                out = self._world.step_continuous(np.asarray(actions, dtype=np.float64))
            else:
                out = self._world.step_discrete(np.asarray(actions, dtype=np.int64))
        except (TypeError, ValueError) as e:
            raise InvalidAction(str(e)) from None
        obs, rewards, terminated, truncated = out[:4]
        return obs, rewards, terminated, truncated, self._infos(out)

    def _infos(self, out) -> dict[str, Any]:
        """The per-env infos merged as SyncVectorEnv's `_add_info` merges them."""
        _, _, _, _, sensors, tiles, lap, _ = out
        every = np.ones(self.num_envs, dtype=np.bool_)
        infos: dict[str, Any] = {"sensors": sensors, "_sensors": every, "tiles_visited": tiles, "_tiles_visited": every.copy()}
        ended = lap >= 0
        if ended.any():
            infos["lap_finished"] = lap == 1
            infos["_lap_finished"] = ended
        return infos

    def render(self):
        if self.render_mode is None:
            return None
        if not self._reset_once:
            return None
        return tuple(self._world.render_rgb(i) for i in range(self.num_envs))

    def __reduce__(self):
        raise TypeError(
            "a pitlane vector env cannot be pickled or copied: its worlds live in Rust. "
            "Make a new one with the same arguments (pitlane.make_vec) and reset it with the same seed"
        )


def make_vec(num_envs: int, num_threads: int | None = None, **kwargs: Any) -> CarRacingVectorEnv:
    """`num_envs` CarRacing-v3 envs stepped on `num_threads` threads (None: one per core).

    Keyword arguments are CarRacing's (`lap_complete_percent`, `domain_randomize`, `continuous`,
    `obs_mode`, `render_mode`) and `max_episode_steps` (1000, as gym.make; None for no limit).
    `gymnasium.make_vec("pitlane/CarRacing-v3", num_envs)` gives the same env.
    """
    return CarRacingVectorEnv(num_envs, num_threads=num_threads, **kwargs)
