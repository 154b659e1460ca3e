"""`pitlane.make_vec` held to `gymnasium.vector.SyncVectorEnv` over the single env.

Same seeds and actions, step by step: observations, rewards, terminations, truncations, the
next-step autoresets and the merged infos, with episodes that end both ways inside the run.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import pitlane


def assert_same_infos(mine: dict, ref: dict, where):
    assert set(mine) == set(ref), where
    for key, value in ref.items():
        assert mine[key].dtype == value.dtype and mine[key].shape == value.shape, (where, key)
        np.testing.assert_array_equal(mine[key], value, err_msg=f"{where} {key}")


def batch_actions(rng, n, steps):
    """Random actions, but env 0 drives straight at half gas so that it leaves the playfield."""
    actions = rng.uniform([-1, 0, 0], [1, 1, 1], size=(steps, n, 3)).astype(np.float32)
    actions[:, 0] = [0.0, 0.5, 0.0]
    return actions


@pytest.mark.parametrize("obs_mode, num_threads", [("exact", 2), ("fast", 1)])
def test_steps_match_sync_vector_env_through_autoresets(obs_mode, num_threads):
    n, limit, steps = 3, 300, 620
    ref = SyncVectorEnv([lambda: gym.make("pitlane/CarRacing-v3", obs_mode=obs_mode, max_episode_steps=limit) for _ in range(n)])
    mine = pitlane.make_vec(n, num_threads=num_threads, obs_mode=obs_mode, max_episode_steps=limit)
    assert mine.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert mine.observation_space == ref.observation_space and mine.action_space == ref.action_space
    obs, infos = mine.reset(seed=7)
    ref_obs, ref_infos = ref.reset(seed=7)
    np.testing.assert_array_equal(obs, ref_obs)
    assert_same_infos(infos, ref_infos, "reset")
    ended = {"terminated": 0, "truncated": 0}
    for t, actions in enumerate(batch_actions(np.random.default_rng(1), n, steps)):
        got, want = mine.step(actions), ref.step(actions)
        for name, a, b in zip(["obs", "rewards", "terminated", "truncated"], got[:4], want[:4]):
            assert a.dtype == b.dtype, (t, name)
            np.testing.assert_array_equal(a, b, err_msg=f"step {t} {name}")
        assert_same_infos(got[4], want[4], f"step {t}")
        ended["terminated"] += int(got[2].sum())
        ended["truncated"] += int(got[3].sum())
    # Both ways of ending happened, and were followed by autoresets that matched.
    assert ended["terminated"] >= 1 and ended["truncated"] >= 2, ended


def test_seed_lists_and_unseeded_resets_match_sync_vector_env():
    n = 3
    ref = SyncVectorEnv([lambda: gym.make("pitlane/CarRacing-v3", obs_mode="fast") for _ in range(n)])
    mine = pitlane.make_vec(n, obs_mode="fast")
    for seed in ([5, 9, 2], None, 40, None):
        obs, _ = mine.reset(seed=seed)
        ref_obs, _ = ref.reset(seed=seed)
        np.testing.assert_array_equal(obs, ref_obs, err_msg=str(seed))


def test_discrete_actions_match_sync_vector_env():
    n = 4
    ref = SyncVectorEnv([lambda: gym.make("pitlane/CarRacing-v3", continuous=False, obs_mode="fast") for _ in range(n)])
    mine = gym.make_vec("pitlane/CarRacing-v3", n, continuous=False, obs_mode="fast")
    assert isinstance(mine, pitlane.CarRacingVectorEnv)
    mine.reset(seed=0)
    ref.reset(seed=0)
    for actions in np.random.default_rng(2).integers(0, 5, size=(150, n)):
        got, want = mine.step(actions), ref.step(actions)
        for a, b in zip(got[:4], want[:4]):
            np.testing.assert_array_equal(a, b)


def test_thread_count_does_not_change_results_and_observations_are_new_arrays():
    runs = []
    for threads in (1, 2, 4):
        env = pitlane.make_vec(5, num_threads=threads, obs_mode="fast")
        assert env.num_threads == threads
        obs, _ = env.reset(seed=3)
        seen = [obs]
        for actions in batch_actions(np.random.default_rng(4), 5, 50):
            seen.append(env.step(actions)[0])
        assert not any(np.shares_memory(a, b) for a, b in zip(seen, seen[1:]))
        runs.append(np.stack(seen))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_bad_actions_raise_and_leave_every_env_where_it_was():
    env, twin = pitlane.make_vec(3, obs_mode="fast"), pitlane.make_vec(3, obs_mode="fast")
    env.reset(seed=1)
    twin.reset(seed=1)
    bad = np.zeros((3, 3), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(pitlane.InvalidAction, match="env 2's action component 1 \\(gas\\)"):
        env.step(bad)
    with pytest.raises(pitlane.InvalidAction, match="shape"):
        env.step(np.zeros((2, 3)))
    good = np.tile(np.float32([0, 1, 0]), (3, 1))
    np.testing.assert_array_equal(env.step(good)[0], twin.step(good)[0])
    with pytest.raises(ValueError, match="seeds for 3 envs"):
        env.reset(seed=[1, 2])
    with pytest.raises(RuntimeError, match="before calling reset"):
        pitlane.make_vec(2).step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="num_envs is 0"):
        pitlane.make_vec(0)
    with pytest.raises(ValueError, match="next step"):
        pitlane.make_vec(2, autoreset_mode=AutoresetMode.SAME_STEP)


def test_render_and_pickling():
    env = pitlane.make_vec(2, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (400, 600, 3)
    single = pitlane.CarRacing(render_mode="rgb_array")
    single.reset(seed=1)
    assert frames[1].tobytes() == single.render().tobytes()
    for clone in (pickle.dumps, copy.deepcopy):
        with pytest.raises(TypeError, match="cannot be pickled or copied"):
            clone(env)
