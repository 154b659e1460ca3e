"""`pitlane.CarRacing` as a Gymnasium env: the env checker, the API's corners, clear errors."""

from __future__ import annotations

import copy
import pickle
import signal
import subprocess
import sys
import textwrap
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pitlane


@pytest.mark.parametrize("kwargs", [{}, {"continuous": False}, {"obs_mode": "fast"}, {"domain_randomize": True}])
@pytest.mark.filterwarnings("ignore:.*not having a spec")  # the bare class has no spec to make other render modes from
def test_gymnasium_env_checker_passes(kwargs):
    check_env(gym.make("pitlane/CarRacing-v3", render_mode="rgb_array", **kwargs).unwrapped)
    check_env(pitlane.CarRacing(**kwargs))


def test_the_env_registers_through_gym_make_s_module_prefix_without_an_import():
    code = "import gymnasium as gym; e = gym.make('pitlane:pitlane/CarRacing-v3'); o, _ = e.reset(seed=1); print(type(e.unwrapped).__module__, o.shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["pitlane.env", "(96,", "96,", "3)"]


def test_info_holds_gymnasium_s_keys_and_the_sensors():
    env = gym.make("pitlane/CarRacing-v3")
    _, info = env.reset(seed=0)
    assert set(info) == {"sensors", "tiles_visited"}
    assert info["sensors"].shape == (7,) and len(pitlane.SENSOR_NAMES) == 7
    gas = np.array([0, 1, 0], np.float32)
    _, _, _, _, info = env.step(gas)
    assert set(info) == {"sensors", "tiles_visited"} and info["sensors"][0] > 0  # speed
    for _ in range(400):  # straight on: off the playfield
        _, reward, terminated, truncated, info = env.step(np.array([0, 0.5, 0], np.float32))
        if terminated:
            break
    assert terminated and not truncated and reward == -100 and info["lap_finished"] is False


def test_the_time_limit_truncates_at_1000_steps_and_the_bare_class_never_does():
    env = gym.make("pitlane/CarRacing-v3", obs_mode="off")
    env.reset(seed=2)
    idle = np.zeros(3, np.float32)
    flags = [env.step(idle)[3] for _ in range(1000)]
    assert flags[-1] and not any(flags[:-1])
    bare = pitlane.CarRacing(obs_mode="off")
    bare.reset(seed=2)
    assert not any(bare.step(idle)[3] for _ in range(1100))


def test_same_seed_same_episode_and_reset_without_seed_continues_the_stream():
    a, b = pitlane.CarRacing(), pitlane.CarRacing()
    rng = np.random.default_rng(0)
    actions = [rng.uniform([-1, 0, 0], [1, 1, 1]).astype(np.float32) for _ in range(200)]
    for env in (a, b):
        env.reset(seed=11)
    for act in actions:
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert ra == rb and oa.tobytes() == ob.tobytes()
    # reset() without a seed continues the RNG: a new track, the same one in both envs.
    assert a.reset()[0].tobytes() == b.reset()[0].tobytes()
    c = pitlane.CarRacing()
    c.reset(seed=11)
    assert a.track != c.track


def test_a_first_reset_without_seed_draws_one_and_says_which():
    env = pitlane.CarRacing()
    obs, _ = env.reset()
    again = pitlane.CarRacing()
    assert again.reset(seed=env.np_random_seed)[0].tobytes() == obs.tobytes()


@pytest.mark.parametrize(
    "action, says",
    [
        (np.array([np.nan, 1, 0]), "finite"),
        (np.array([0, np.inf, 0]), "finite"),
        (np.array([0, 1]), "shape"),
        (np.zeros((1, 3)), "shape"),
        ("left", "not three numbers"),
        (None, "shape"),
    ],
)
def test_bad_continuous_actions_raise_and_change_nothing(action, says):
    env, twin = pitlane.CarRacing(), pitlane.CarRacing()
    env.reset(seed=5)
    twin.reset(seed=5)
    with pytest.raises(pitlane.InvalidAction, match=says) as e:
        env.step(action)
    assert isinstance(e.value, ValueError) and isinstance(e.value, gym.error.InvalidAction)
    gas = np.array([0, 1, 0], np.float32)
    assert env.step(gas)[0].tobytes() == twin.step(gas)[0].tobytes()


@pytest.mark.parametrize("action, says", [(5, "outside Discrete"), (-1, "outside Discrete"), (1.5, "not an integer"), (np.array([0, 1, 0]), "not an integer")])
def test_bad_discrete_actions_raise(action, says):
    env = pitlane.CarRacing(continuous=False)
    env.reset(seed=0)
    with pytest.raises(pitlane.InvalidAction, match=says):
        env.step(action)
    env.step(np.int64(3))  # numpy integers are actions


def test_wrong_use_raises_clear_errors():
    with pytest.raises(gym.error.ResetNeeded):
        pitlane.CarRacing().step(np.zeros(3, np.float32))
    with pytest.raises(gym.error.ResetNeeded):
        gym.make("pitlane/CarRacing-v3").step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="obs_mode"):
        pitlane.CarRacing(obs_mode="pretty")
    with pytest.raises(ValueError, match="render_mode"):
        pitlane.CarRacing(render_mode="video")
    with pytest.raises(ValueError, match="lap_complete_percent"):
        pitlane.CarRacing(lap_complete_percent=float("nan"))
    env = pitlane.CarRacing()
    with pytest.raises(gym.error.Error, match="greater or equal to zero"):
        env.reset(seed=-1)
    with pytest.raises(gym.error.Error, match="python integer"):
        env.reset(seed=np.int64(3))
    with pytest.raises(ValueError, match="2\\*\\*64"):
        env.reset(seed=2**64)


def test_render_modes():
    env = pitlane.CarRacing(render_mode="state_pixels")
    assert env.render() is None  # nothing to draw before the first reset, as Gymnasium's
    obs, _ = env.reset(seed=0)
    assert env.render().tobytes() == obs.tobytes()
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert pitlane.CarRacing().render() is None


def test_pickle_and_copy_give_a_fresh_env_with_the_same_arguments_as_gymnasium_s_ezpickle():
    env = pitlane.CarRacing(continuous=False, obs_mode="fast", lap_complete_percent=0.5)
    env.reset(seed=3)
    for other in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env), copy.copy(env)):
        assert (other.continuous, other.obs_mode, other.lap_complete_percent) == (False, "fast", 0.5)
        assert other.reset(seed=3)[0].tobytes() == pitlane.CarRacing(continuous=False, obs_mode="fast").reset(seed=3)[0].tobytes()


def test_ctrl_c_interrupts_a_long_loop():
    code = textwrap.dedent(
        """
        import signal, sys, numpy as np, pitlane
        # Python's own Ctrl-C handler, as in a terminal (a process started in the background
        # inherits SIGINT ignored, and Python then installs none).
        signal.signal(signal.SIGINT, signal.default_int_handler)
        env = pitlane.CarRacing()
        env.reset(seed=0)
        print("stepping", flush=True)
        try:
            while True:
                env.step(np.array([0.0, 1.0, 0.0]))
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(3)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "stepping"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 3 and out.strip() == "interrupted"
