"""The Gymnasium environment over THE loop: the API checker, seeding, the reward, the guard and the
observer in the path, rendering, vector envs, bad actions, and zero outputs on close."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from twin.envs import ENV_ID, MAX_EPISODE_STEPS, OBSERVATION_NAMES, CatheterEnv, reward
from twin.errors import InvalidInput
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag
from twin.params import load_params
from twin.thermal.observer import ThermalObserver

PARAMS = load_params()
HEAT_BOTH_PLANES = np.array([1.0, 0.0, 1.0, 0.0], dtype=np.float32)


def _rollout(env: CatheterEnv, seed: int, n: int, **reset: object) -> tuple[np.ndarray, list]:
    obs, _ = env.reset(seed=seed, **reset)  # type: ignore[arg-type]
    actions = np.random.default_rng(123).uniform(0.0, 1.0, (n, 4)).astype(np.float32)
    seen, rewards = [obs], []
    for a in actions:
        obs, r, *_ = env.step(a)
        seen.append(obs)
        rewards.append(r)
    return np.array(seen), rewards


def test_the_env_passes_gymnasiums_checker():
    env = gym.make(ENV_ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning fails the test
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.render
def test_the_env_passes_gymnasiums_checker_with_its_render_modes():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_spaces_and_registration():
    env = CatheterEnv()
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (4,), np.float32)
    space = env.observation_space
    assert space.shape == (len(OBSERVATION_NAMES),) == (9,) and space.dtype == np.float32
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert gym.spec(ENV_ID).max_episode_steps == MAX_EPISODE_STEPS == 500
    short = gym.make(ENV_ID, max_episode_steps=3)
    short.reset(seed=0)
    ends = [short.step(np.zeros(4, np.float32))[3] for _ in range(3)]
    assert ends == [False, False, True]  # truncated at the time limit
    short.close()


def test_the_module_id_form_registers_without_importing_the_package_first():
    code = (
        "import gymnasium as gym, sys; "
        "env = gym.make('twin.envs:catheter_twin/Catheter-v0'); "
        "assert 'twin.envs' in sys.modules; print(env.spec.max_episode_steps)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "500"


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    a, b = CatheterEnv(), CatheterEnv()
    obs_a, rew_a = _rollout(a, 7, 40)
    obs_b, rew_b = _rollout(b, 7, 40)
    assert np.array_equal(obs_a, obs_b) and rew_a == rew_b
    obs_c, _ = _rollout(b, 8, 40)
    assert not np.array_equal(obs_a[:, 2:4], obs_c[:, 2:4])  # another target
    # the seed reaches the catheter too: same target, another manufacturing scatter
    target = {"options": {"target": (0.5, 0.3)}}
    obs_d, _ = _rollout(a, 7, 40, **target)
    obs_e, _ = _rollout(b, 8, 40, **target)
    assert np.array_equal(obs_d[:, 2:4], obs_e[:, 2:4])
    assert np.max(np.abs(obs_d[:, 0:2] - obs_e[:, 0:2])) > 1e-4
    assert a.scatter_seed != b.scatter_seed
    a.close()
    b.close()


def test_reset_options_fix_the_target_and_the_scatter():
    env = CatheterEnv()
    obs, info = env.reset(seed=0, options={"target": (0.5, 0.3), "scatter_seed": 11})
    assert info["target"] == (0.5, 0.3) and env.scatter_seed == env.backend.seed == 11
    assert obs[2:4] == pytest.approx([0.5 * math.sin(0.3), 0.5 * math.cos(0.3)])
    for bad in ({"target": (2.0, 0.0)}, {"target": (math.nan, 0.0)}, {"scatter_seed": -1}):
        with pytest.raises(InvalidInput):
            env.reset(seed=0, options=bad)
    with pytest.raises(InvalidInput, match="expected target, scatter_seed"):
        env.reset(options={"goal": 1})
    env.close()


def test_the_reward_formula_by_hand():
    value, error, penalty = reward(
        np.array([0.3, 0.4]),
        np.zeros(2),
        np.array([75.0, 60.0, 80.0, 20.0]),
        soft_limit_c=70.0,
        weight_per_k=0.05,
        tolerance_rad=0.01,
        bonus=0.1,
    )
    assert error == pytest.approx(0.5) and penalty == pytest.approx(0.05 * (5.0 + 10.0))
    assert value == pytest.approx(-0.5 - 0.75)
    inside = reward(
        np.array([0.1, 0.2]),
        np.array([0.1, 0.205]),
        np.full(4, 30.0),
        soft_limit_c=70.0,
        weight_per_k=0.05,
        tolerance_rad=0.01,
        bonus=0.1,
    )
    assert inside == pytest.approx((-0.005 + 0.1, 0.005, 0.0))


def test_each_step_pays_the_documented_reward_of_its_observation():
    env = CatheterEnv(temperature_soft_limit_c=30.0)  # charged early, so both terms show
    env.reset(seed=3, options={"target": (0.4, 0.0)})
    for _ in range(60):
        obs, r, _, _, info = env.step(HEAT_BOTH_PLANES)
    error = math.hypot(obs[0] - obs[2], obs[1] - obs[3])
    excess = sum(max(0.0, float(t) - 30.0) for t in obs[4:8])
    assert excess > 0 and info["temperature_penalty"] == pytest.approx(0.05 * excess)
    assert info["error_rad"] == pytest.approx(error)
    assert r == pytest.approx(-error - 0.05 * excess)  # error > 2 deg: no bonus
    assert not info["is_success"]
    env.close()


def test_full_duty_engages_the_temperature_penalty_and_zero_duty_never_does():
    env = CatheterEnv()  # soft limit 70 C
    assert env.soft_limit_c == PARAMS.thermal.temperature_limit_c - 20.0
    env.reset(seed=0)
    penalties = [env.step(HEAT_BOTH_PLANES)[4]["temperature_penalty"] for _ in range(400)]
    first = next(k for k, p in enumerate(penalties) if p > 0)
    assert 0 < first < 400, "full duty must pass 70 C within 8 s"
    assert penalties[-1] > penalties[first]
    env.reset(seed=0)
    assert all(env.step(np.zeros(4))[4]["temperature_penalty"] == 0.0 for _ in range(50))
    env.close()


def test_the_temperatures_are_the_observers_estimate_of_the_written_duties():
    env = CatheterEnv()
    env.reset(seed=0)
    observer = ThermalObserver(PARAMS)
    for _ in range(30):
        obs, _, _, _, info = env.step(HEAT_BOTH_PLANES)
        observer.advance(info["duty"], env.control_period_s)
    assert obs[4:8] == pytest.approx(observer.temperature_k - 273.15, abs=1e-4)
    obs, _ = env.reset(seed=0)  # a new episode starts cold
    assert obs[4:8] == pytest.approx(np.full(4, PARAMS.thermal.ambient_temperature_k - 273.15))
    env.close()


def test_actions_pass_the_safety_guard():
    env = CatheterEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.8, 0.3, 0.0, 0.0], np.float32))
    assert info["safety_flags"] & SafetyFlag.PAIR_CONFLICT  # both tendons of a pair: one cut
    assert info["duty"].tolist() == pytest.approx([0.8, 0.0, 0.0, 0.0])
    env.close()


def test_an_over_temperature_cut_terminates_when_asked():
    params = PARAMS.replace(thermal={"temperature_limit_c": 40.0})
    env = CatheterEnv(params=params, terminate_on_overheat=True)
    env.reset(seed=0)
    steps, terminated = 0, False
    while not terminated and steps < 400:
        _, _, terminated, truncated, info = env.step(HEAT_BOTH_PLANES)
        steps += 1
    assert terminated and not truncated and 1 < steps < 400
    assert "over-temperature" in info["fault"]
    assert info["safety_flags"] & SafetyFlag.FAULT and info["duty"].tolist() == [0.0] * 4
    assert env.backend.state == "created"  # the loop stopped: outputs zeroed, backend closed
    with pytest.raises(InvalidInput, match="call reset"):
        env.step(np.zeros(4))
    # off (the default), the guard cuts the tendon and the episode goes on
    env = CatheterEnv(params=params)
    env.reset(seed=0)
    results = [env.step(HEAT_BOTH_PLANES) for _ in range(steps + 5)]
    assert not any(r[2] for r in results)
    assert any(r[4]["safety_flags"] & OVER_TEMPERATURE_BITS[0] for r in results)
    env.close()


@pytest.mark.parametrize(
    "action",
    [
        [math.nan, 0.0, 0.0, 0.0],
        [1.5, 0.0, 0.0, 0.0],
        [-0.1, 0.0, 0.0, 0.0],
        [0.5, 0.0, 0.0],
        [[0.5, 0.0], [0.0, 0.0]],
    ],
    ids=["nan", "above-1", "below-0", "three", "2x2"],
)
def test_bad_actions_are_refused_with_a_clear_error(action):
    env = CatheterEnv()
    with pytest.raises(InvalidInput, match="call reset"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    with pytest.raises(InvalidInput, match=r"action must be 4 duties in \[0, 1\].*ClipAction"):
        env.step(np.array(action, dtype=np.float32))
    env.step(np.zeros(4))  # the episode is intact
    env.close()


def test_close_zeroes_the_outputs_and_may_be_repeated():
    env = CatheterEnv()
    env.reset(seed=0)
    for _ in range(5):
        env.step(HEAT_BOTH_PLANES)
    backend = env.backend
    assert backend.state == "active" and backend.last_duty.tolist() == [1.0, 0.0, 1.0, 0.0]
    env.close()
    assert backend.state == "created" and backend.last_duty.tolist() == [0.0] * 4
    env.close()


def test_vector_envs_sync_and_async():
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync")
    obs_sync, _ = envs.reset(seed=0)
    assert obs_sync.shape == (2, 9) and not np.array_equal(obs_sync[0], obs_sync[1])
    obs, rewards, *_ = envs.step(np.tile(HEAT_BOTH_PLANES, (2, 1)))
    assert obs.shape == (2, 9) and rewards.shape == (2,)
    envs.close()
    async_envs = gym.vector.AsyncVectorEnv([lambda: gym.make(ENV_ID)] * 2)
    obs_async, _ = async_envs.reset(seed=0)
    assert np.array_equal(obs_async, obs_sync)  # the same episodes in other processes
    obs2, _, terminated, truncated, _ = async_envs.step(np.tile(HEAT_BOTH_PLANES, (2, 1)))
    assert np.array_equal(obs2, obs) and not terminated.any() and not truncated.any()
    async_envs.close()


def test_no_render_mode_renders_nothing():
    env = CatheterEnv()
    env.reset(seed=0)
    env.step(np.zeros(4))
    assert env.render() is None and env._renderer is None
    env.close()


@pytest.mark.render
def test_rgb_array_is_both_camera_views_side_by_side():
    from twin.vision.render import StereoRenderer

    env = CatheterEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"target": (0.5, 0.0)})
    for _ in range(25):
        env.step(HEAT_BOTH_PLANES)
    image = env.render()
    assert image is not None and image.dtype == np.uint8 and image.shape == (480, 1280, 3)
    twin = env.backend.twin
    with StereoRenderer(twin.model) as renderer:
        views = renderer.render(twin.data)  # BGR, as the rig's cameras deliver them
    assert np.array_equal(image[:, :640], views["cam_xz"][:, :, ::-1])
    assert np.array_equal(image[:, 640:], views["cam_yz"][:, :, ::-1])
    assert not np.array_equal(image[:, :640], image[:, 640:])
    env.close()


@pytest.mark.render
def test_with_the_camera_sensor_render_shows_the_frames_the_tracker_measured():
    env = CatheterEnv(render_mode="rgb_array", sensor="camera")
    obs, _ = env.reset(seed=0)
    assert obs[8] == 1.0  # the tracker found the tip in the first frame pair
    image = env.render()
    delivered = env._frames.frames
    assert delivered is not None and env._renderer is None  # no second render
    assert np.array_equal(image[:, :640], delivered["cam_xz"][:, :, ::-1])
    env.step(np.zeros(4))  # no frame at 0.02 s (5 Hz): the present state is rendered
    assert env.render().shape == (480, 1280, 3) and env._renderer is not None
    env.close()
