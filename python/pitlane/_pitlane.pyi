"""The native half of pitlane (python/src/lib.rs). Use pitlane.CarRacing and pitlane.make_vec."""

import numpy as np
import numpy.typing as npt

SENSOR_NAMES: list[str]
MAX_EPISODE_STEPS: int
OBS_SHAPE: tuple[int, int, int]
VIDEO_SHAPE: tuple[int, int, int]

# (obs, reward, terminated, truncated, sensors, tiles_visited, lap_finished)
_Step = tuple[npt.NDArray[np.uint8], float, bool, bool, npt.NDArray[np.float64], int, bool | None]
# (obs, rewards, terminated, truncated, sensors, tiles_visited, lap_finished (-1 none, 0, 1), was_reset)
_VecStep = tuple[
    npt.NDArray[np.uint8],
    npt.NDArray[np.float64],
    npt.NDArray[np.bool_],
    npt.NDArray[np.bool_],
    npt.NDArray[np.float64],
    npt.NDArray[np.int64],
    npt.NDArray[np.int8],
    npt.NDArray[np.bool_],
]

class World:
    def __init__(
        self, *, lap_complete_percent: float = 0.95, domain_randomize: bool = False, continuous: bool = True, obs_mode: str = "exact", max_episode_steps: int | None = None
    ) -> None: ...
    def reset(self, seed: int | None = None, randomize: bool | None = None) -> _Step: ...
    def step_continuous(self, steer: float, gas: float, brake: float) -> _Step: ...
    def step_discrete(self, action: int) -> _Step: ...
    def render_rgb(self) -> npt.NDArray[np.uint8]: ...
    def track(self) -> list[tuple[float, float, float, float]]: ...
    @property
    def is_reset(self) -> bool: ...

class VecWorld:
    def __init__(
        self,
        num_envs: int,
        *,
        num_threads: int | None = None,
        lap_complete_percent: float = 0.95,
        domain_randomize: bool = False,
        continuous: bool = True,
        obs_mode: str = "exact",
        max_episode_steps: int | None = 1000,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def num_threads(self) -> int: ...
    @property
    def continuous(self) -> bool: ...
    def reset(self, seeds: list[int | None], randomize: bool | None = None) -> _VecStep: ...
    def step_continuous(self, actions: npt.NDArray[np.float64]) -> _VecStep: ...
    def step_discrete(self, actions: npt.NDArray[np.int64]) -> _VecStep: ...
    def render_rgb(self, index: int) -> npt.NDArray[np.uint8]: ...

def _native_loop_seconds(obs_mode: str, actions: npt.NDArray[np.float32], seed: int = 0) -> float: ...
