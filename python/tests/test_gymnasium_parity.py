"""Pitlane's env against Gymnasium 1.4.0's own CarRacing-v3, side by side in this process.

Every seed of the reference file: the track point for point and bit for bit, the observation of
reset byte for byte (plain and domain-randomised colours), and the reference's open-loop action
scripts: episode length, termination and every step's reward.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pitlane  # noqa: F401  (registers pitlane/CarRacing-v3)
from conftest import load_reference, rollout, script_actions

REFERENCE = load_reference()
SEEDS = [s["seed"] for s in REFERENCE["seeds"]]
SCRIPTS = {s["seed"]: s["scripts"] for s in REFERENCE["seeds"]}


@pytest.fixture(scope="module")
def envs():
    return gym.make("CarRacing-v3"), gym.make("pitlane/CarRacing-v3")


@pytest.mark.parametrize("seed", SEEDS)
def test_track_and_reset_observation_are_gymnasium_s(envs, seed):
    gym_env, pit_env = envs
    gym_obs, _ = gym_env.reset(seed=seed)
    pit_obs, _ = pit_env.reset(seed=seed)
    assert [tuple(p) for p in gym_env.unwrapped.track] == pit_env.unwrapped.track
    assert pit_obs.dtype == gym_obs.dtype and pit_obs.shape == gym_obs.shape
    assert pit_obs.tobytes() == gym_obs.tobytes()


@pytest.mark.parametrize("seed", SEEDS[:5])
def test_domain_randomized_reset_observation_is_gymnasium_s(seed):
    gym_env = gym.make("CarRacing-v3", domain_randomize=True)
    pit_env = gym.make("pitlane/CarRacing-v3", domain_randomize=True)
    for options in (None, {"randomize": False}, {"randomize": True}):
        # A new seed each time, then one reset continuing the stream: the colours follow it.
        for s in (seed, None):
            gym_obs, _ = gym_env.reset(seed=s, options=options)
            pit_obs, _ = pit_env.reset(seed=s, options=options)
            assert pit_obs.tobytes() == gym_obs.tobytes(), (seed, s, options)


@pytest.fixture(scope="module")
def script_runs():
    """Every script of every seed, played in both envs: {(seed, name): (mine, reference)}."""
    gym_env = gym.make("CarRacing-v3")
    # Only rewards and endings are compared here (the pictures are, above): Gymnasium's 1000x800
    # drawing of every step, four fifths of its time, is skipped. Nothing it draws feeds back.
    gym_env.unwrapped._render = lambda mode: np.zeros((96, 96, 3), np.uint8)
    pit_env = gym.make("pitlane/CarRacing-v3", obs_mode="off")
    runs = {}
    for seed in SEEDS:
        for name, script in SCRIPTS[seed].items():
            actions = script_actions(script)
            runs[seed, name] = rollout(pit_env, seed, actions), rollout(gym_env, seed, actions)
    return runs


def test_action_scripts_end_as_gymnasium_s(script_runs):
    for key, (mine, ref) in script_runs.items():
        assert len(mine["rewards"]) == len(ref["rewards"]), key
        assert (mine["terminated"], mine["truncated"], mine["lap_finished"]) == (ref["terminated"], ref["truncated"], ref["lap_finished"]), key


def test_action_scripts_give_gymnasium_s_rewards(script_runs):
    # Physics is rapier2d's, not Box2D's: a car a few millimetres off can touch a tile one step
    # early or late, or brush one more or one fewer (docs/simulator.md: 7 steps of ~10,600).
    differing_steps = 0
    for key, (mine, ref) in script_runs.items():
        n = min(len(mine["rewards"]), len(ref["rewards"]))
        differ = np.abs(mine["rewards"][:n] - ref["rewards"][:n]) > 1e-6
        differing_steps += int(differ.sum())
        tile = 1000 / len(REFERENCE["seeds"][SEEDS.index(key[0])]["track"])
        assert abs(mine["rewards"].sum() - ref["rewards"].sum()) <= tile + 1e-6, key
    steps = sum(len(ref["rewards"]) for _, ref in script_runs.values())
    assert differing_steps <= 7, f"{differing_steps} of {steps} steps' rewards differ from Gymnasium's"


def test_discrete_actions_give_gymnasium_s_rewards():
    gym_env = gym.make("CarRacing-v3", continuous=False)
    pit_env = gym.make("pitlane/CarRacing-v3", continuous=False)
    assert pit_env.action_space == gym_env.action_space
    actions = [3] * 40 + [2] * 10 + [1] * 10 + [0] * 10 + [4] * 10 + [3] * 40
    mine, ref = rollout(pit_env, 4, actions), rollout(gym_env, 4, actions)
    np.testing.assert_allclose(mine["rewards"], ref["rewards"], atol=1e-6)


def test_spaces_and_render_frame_are_gymnasium_s():
    gym_env = gym.make("CarRacing-v3", render_mode="rgb_array")
    pit_env = gym.make("pitlane/CarRacing-v3", render_mode="rgb_array")
    assert pit_env.observation_space == gym_env.observation_space
    assert pit_env.action_space == gym_env.action_space
    assert pit_env.spec.max_episode_steps == gym_env.spec.max_episode_steps == 1000
    assert pit_env.spec.reward_threshold == gym_env.spec.reward_threshold
    gym_env.reset(seed=3)
    pit_env.reset(seed=3)
    # Gentle gas: the wheels never skid, so Gymnasium draws no skid marks (which Pitlane's frame
    # leaves out: docs/python.md); everything else in the frame is the same bytes.
    gas = np.array([0.0, 0.2, 0.0], np.float32)
    for step in range(61):
        if step % 10 == 0:
            assert not gym_env.unwrapped.car.particles
            frame, ref = pit_env.render(), gym_env.render()
            assert frame.shape == ref.shape == (400, 600, 3) and frame.dtype == np.uint8
            assert frame.tobytes() == ref.tobytes(), step
        gym_env.step(gas)
        pit_env.step(gas)
