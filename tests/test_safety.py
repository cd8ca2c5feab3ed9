"""The clearance shield: it stops forward motion into what is seen, and nothing else."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.ppo import NumpyMlpPolicy, load_policy, observation_scale, save_policy
from controllers.safety import (
    OBSTACLE_CLEARANCE,
    PERSON_CLEARANCE,
    clear_ahead,
    shield_action,
    shield_actions,
)
from fjoin_env import observation as O
from train import ppo_train

PEOPLE = np.arange(O.PEOPLE.start, O.PEOPLE.stop).reshape(O.N_PEOPLE, O.PERSON_FIELDS)
OBSTACLES = np.arange(O.OBSTACLES.start, O.OBSTACLES.stop).reshape(O.N_OBSTACLES, O.OBSTACLE_FIELDS)


def observation(people=(), obstacles=(), speed: float = 0.0) -> np.ndarray:
    """A vector observation with people and obstacle points at robot-frame (x, y)."""
    obs = np.zeros(O.SIZE)
    for slot, (x, y) in zip(PEOPLE, people):
        obs[slot[[0, 1]]] = x, y
        obs[slot[5]] = 1.0  # present
    for slot, (x, y) in zip(OBSTACLES, obstacles):
        obs[slot[[0, 1]]] = x, y
        obs[slot[2]] = 1.0
    obs[O.VELOCITY.start] = speed
    return obs


def test_someone_just_ahead_blocks_driving_on():
    ahead = observation(people=[(0.6, 0.0)])
    assert not clear_ahead(ahead, speed=0.6)  # 0.24 m on leaves 0.36 m < 0.52 m
    assert clear_ahead(ahead, speed=0.0)  # standing still, 0.6 m > PERSON_CLEARANCE away
    assert not clear_ahead(observation(people=[(PERSON_CLEARANCE - 0.02, 0.0)]), speed=0.0)
    assert clear_ahead(observation(people=[(-0.4, 0.0)]), speed=0.6)  # behind
    assert clear_ahead(observation(people=[(0.5, 1.0)]), speed=0.6)  # well to the side
    assert clear_ahead(observation(), speed=0.6)  # nobody


def test_obstacles_have_their_own_clearance_and_speed_counts():
    assert not clear_ahead(observation(obstacles=[(0.45, 0.0)]), speed=0.6)
    assert clear_ahead(observation(obstacles=[(OBSTACLE_CLEARANCE + 0.05, 0.0)]), speed=0.0)
    # Already moving at 0.6 m/s, a slow command does not stop it in time.
    assert not clear_ahead(observation(people=[(0.7, 0.0)], speed=0.6), speed=0.1)
    assert clear_ahead(observation(people=[(0.7, 0.0)]), speed=0.1)


def test_the_shield_zeroes_only_a_forward_command_into_someone():
    obs = observation(people=[(0.6, 0.0)])
    action = np.array([0.8, -0.4], np.float32)
    shielded = shield_action(obs, action)
    np.testing.assert_array_equal(shielded, np.float32([0.0, -0.4]))  # the turn: untouched
    np.testing.assert_array_equal(action, np.float32([0.8, -0.4]))  # a copy, input untouched
    backing = np.float32([-0.5, 0.2])
    np.testing.assert_array_equal(shield_action(obs, backing), backing)
    np.testing.assert_array_equal(shield_action(observation(), action), action)  # way clear
    assert shielded.dtype == np.float32


def test_batch_shield_checks_its_shapes():
    obs = np.stack([observation(people=[(0.6, 0.0)]), observation()])
    out = shield_actions(obs, np.array([[1.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_array_equal(out, [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="2 observations but 3 actions"):
        shield_actions(obs, np.ones((3, 2)))


def forward_policy(shield: bool) -> NumpyMlpPolicy:
    """A one-layer policy whose action is always (1, 0.3): full ahead, a little left."""
    width = O.SIZE
    weights = [(np.zeros((4, width)), np.zeros(4)), (np.zeros((2, 4)), np.array([1.0, 0.3]))]
    return NumpyMlpPolicy(weights, np.zeros(2), observation_scale(), shield=shield)


def test_a_shielded_policy_stops_short_of_a_person_and_still_turns():
    obs = observation(people=[(0.6, 0.0)])
    bare, _ = forward_policy(shield=False).predict(obs, deterministic=True)
    shielded, _ = forward_policy(shield=True).predict(obs, deterministic=True)
    np.testing.assert_allclose(bare, [1.0, 0.3], rtol=1e-6)
    np.testing.assert_allclose(shielded, [0.0, 0.3], rtol=1e-6)
    batch, _ = forward_policy(shield=True).predict(np.stack([obs, observation()]), None, None, True)
    np.testing.assert_allclose(batch, [[0.0, 0.3], [1.0, 0.3]], rtol=1e-6)


def saved_forward_policy(path, **header):
    """:func:`forward_policy` written to ``path`` with ``header`` options; the header path."""
    policy = forward_policy(shield=False)
    weights, log_std, scale = policy.weights, policy.log_std, policy.obs_scale
    return save_policy(path, weights, log_std, scale, "tanh", {}, **header)[0]


def test_policy_files_say_whether_they_run_behind_the_shield(tmp_path):
    header = saved_forward_policy(tmp_path / "p.json", shield=True)
    assert load_policy(header).shield is True
    assert load_policy(header, shield=False).shield is False  # the bare network, on request
    data = header.read_text()
    header.write_text(data.replace('"shield": true', '"shield": "yes"'))
    with pytest.raises(ValueError, match="shield must be true or false"):
        load_policy(header)
    header.write_text(data.replace('"shield": true,', ""))
    assert load_policy(header).shield is False  # files from before the shield: none


def test_the_shield_looks_as_far_ahead_as_the_robot_drives(tmp_path):
    # 0.8 m ahead: a full forward command at 0.6 m/s runs 0.24 m in the lookahead (clear by
    # 0.04 m), at 1.2 m/s 0.48 m (0.32 m from the person: blocked).
    obs = observation(people=[(0.8, 0.0)])
    full = np.array([[1.0, 0.0]])
    np.testing.assert_array_equal(shield_actions(obs[None], full), full)
    np.testing.assert_array_equal(shield_actions(obs[None], full, max_speed=1.2), [[0.0, 0.0]])
    header = saved_forward_policy(tmp_path / "p.json", shield=True, max_speed=1.2)
    assert '"max_speed": 1.2' in header.read_text()
    fast = load_policy(header)
    assert fast.max_speed == 1.2
    np.testing.assert_allclose(fast.predict(obs, deterministic=True)[0], [0.0, 0.3], rtol=1e-6)
    slow = load_policy(header, max_speed=0.6)  # the env it drives is configured otherwise
    np.testing.assert_allclose(slow.predict(obs, deterministic=True)[0], [1.0, 0.3], rtol=1e-6)
    data = header.read_text()
    for bad in ('"fast"', "-1.0", "true"):
        header.write_text(data.replace('"max_speed": 1.2', f'"max_speed": {bad}'))
        with pytest.raises(ValueError, match="max_speed"):
            load_policy(header)
    header.write_text(data.replace(',\n    "max_speed": 1.2', ""))
    assert load_policy(header).max_speed == 0.6  # files from before: the env's default
    with pytest.raises(ValueError, match="max_speed"):
        load_policy(header, max_speed=float("nan"))


def test_the_shipped_policy_was_trained_at_the_default_speed():
    from fjoin_env.config import default_config

    assert load_policy().max_speed == default_config()["robot"]["max_speed"]


def test_training_env_runs_actions_behind_the_shield():
    config = ppo_train.load_config()
    config.update(observation="oracle", frame_stack=1, shield="train")
    env = ppo_train.make_training_env(config)
    shielded = env.env
    assert isinstance(shielded, ppo_train.ShieldedActions)
    env.reset(seed=0)
    sent = []
    step = shielded.env.step
    shielded.env.step = lambda action: (sent.append(np.array(action)), step(action))[1]
    shielded.last_observation = observation(people=[(0.6, 0.0)])
    env.step(np.array([1.0, 0.5], np.float32))
    np.testing.assert_array_equal(sent[-1], [0.0, 0.5])
    with pytest.raises(ValueError, match="shield"):
        ppo_train.check_config(dict(config, shield=True))
    assert not isinstance(
        ppo_train.make_training_env(dict(config, shield="run")).env, ppo_train.ShieldedActions
    )
