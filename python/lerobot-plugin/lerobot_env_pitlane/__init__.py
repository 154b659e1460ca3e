"""`--env.type=pitlane`: Pitlane's CarRacing-v3 for LeRobot's `lerobot-train` and `lerobot-eval`.

The env speaks LeRobot's observation dialect: `{"pixels": (96, 96, 3) uint8, "agent_pos": (7,)
float32}`, which LeRobot turns into `observation.image` and `observation.state` — the features
`pitlane record` writes — so a policy trained on a Pitlane dataset drives here unchanged.
Success is a finished lap; `avg_sum_reward` is the CarRacing score.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import register, registry
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

import pitlane

PACKAGE = "lerobot_env_pitlane"
TASK = "CarRacing-v3"
GYM_ID = f"{PACKAGE}/{TASK}"
# What `pitlane record` stores as the task of every frame (app/data/lerobot/schema.rs).
TASK_DESCRIPTION = "Drive a lap of the CarRacing-v3 track"
FPS = 50
OBS_SHAPE = (96, 96, 3)
STATE_DIM = len(pitlane.SENSOR_NAMES)
ACTION_DIM = 3


class LeRobotCarRacing(gym.Wrapper):
    """pitlane.CarRacing with LeRobot's observation keys, `info["is_success"]` and task attributes."""

    def __init__(self, env: gym.Env, clip_actions: bool = True):
        super().__init__(env)
        self.clip_actions = clip_actions
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Box(0, 255, OBS_SHAPE, dtype=np.uint8),
                "agent_pos": spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32),
            }
        )
        self.action_space = env.action_space
        self.task = TASK
        self.task_description = TASK_DESCRIPTION

    @staticmethod
    def _observation(obs: np.ndarray, info: dict) -> dict:
        # The sensors after the step that drew this picture, as `pitlane record` pairs them.
        return {"pixels": obs, "agent_pos": np.asarray(info["sensors"], dtype=np.float32)}

    def reset(self, *, seed=None, options=None):
        # lerobot-eval marks each rollout with options={"lerobot_new_rollout": True}.
        options = {k: v for k, v in (options or {}).items() if k != "lerobot_new_rollout"} or None
        obs, info = self.env.reset(seed=seed, options=options)
        info["is_success"] = False
        return self._observation(obs, info), info

    def step(self, action):
        action = np.asarray(action, dtype=np.float32).reshape(ACTION_DIM)
        if self.clip_actions:
            # A policy's raw output can leave the action box (an untrained one often does).
            action = np.clip(action, self.action_space.low, self.action_space.high)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["is_success"] = bool(terminated and info.get("lap_finished", False))
        return self._observation(obs, info), float(reward), terminated, truncated, info


def make_env(clip_actions: bool = True, **kwargs) -> gym.Env:
    """The env behind `--env.type=pitlane`: `pitlane.CarRacing(**kwargs)`, wrapped for LeRobot."""
    return LeRobotCarRacing(pitlane.CarRacing(**kwargs), clip_actions=clip_actions)


if GYM_ID not in registry:
    register(id=GYM_ID, entry_point=f"{PACKAGE}:make_env")


@EnvConfig.register_subclass("pitlane")
@dataclass
class PitlaneEnv(EnvConfig):
    """`--env.type=pitlane [--env.obs_mode=exact|fast] [--env.episode_length=1000] ...`"""

    task: str | None = TASK
    fps: int = FPS
    episode_length: int = 1000
    obs_mode: str = "exact"
    lap_complete_percent: float = 0.95
    domain_randomize: bool = False
    render_mode: str = "rgb_array"
    clip_actions: bool = True
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
            "pixels": PolicyFeature(type=FeatureType.VISUAL, shape=OBS_SHAPE),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "pixels": OBS_IMAGE})

    @property
    def package_name(self) -> str:
        return PACKAGE

    @property
    def gym_kwargs(self) -> dict:
        return {
            "max_episode_steps": self.episode_length,
            "render_mode": self.render_mode,
            "obs_mode": self.obs_mode,
            "lap_complete_percent": self.lap_complete_percent,
            "domain_randomize": self.domain_randomize,
            "clip_actions": self.clip_actions,
        }
