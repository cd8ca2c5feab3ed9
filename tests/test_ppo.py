"""PPO: the numpy policy format and its frame stacking, agreement with SB3, the imitation's
pieces, the shipped policy, and training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controllers.ppo import (
    DEFAULT_POLICY,
    NumpyMlpPolicy,
    PolicyFileError,
    frame_features,
    frame_lags,
    frame_size,
    load_policy,
    observation_scale,
    save_policy,
    stack_frames,
)
from fjoin_env import observation as O
from train import ppo_train


def tiny_config(**changes: object) -> dict:
    """Oracle observations, one env in this process, a few episodes: seconds, not minutes."""
    config = ppo_train.load_config()
    config.update(
        observation="oracle",
        total_timesteps=128,
        n_envs=1,
        vec_env="dummy",
        net_arch=[16],
        validate_every=64,
        checkpoint_every=64,
    )
    config["ppo"].update(n_steps=64, batch_size=32, n_epochs=1)
    config["demos"].update(episodes=2)
    config["fit"].update(epochs=1)
    config["dagger"].update(rounds=1, episodes=1, epochs=1)
    config["validation"].update(episodes=1)
    config.update(changes)
    return config


def random_weights(
    rng: np.random.Generator,
    arch: list[int],
    frame_stack: int | list[int] = 1,
    features: str = "raw",
) -> list:
    sizes = [frame_size(features) * len(frame_lags(frame_stack)), *arch, 2]
    return [
        (rng.normal(0, 0.3, (o, i)).astype(np.float32), rng.normal(0, 0.1, o).astype(np.float32))
        for i, o in zip(sizes[:-1], sizes[1:])
    ]


def save_random(
    path: Path,
    frame_stack: int | list[int] = 1,
    features: str = "raw",
    perception: dict | None = None,
) -> Path:
    rng = np.random.default_rng(0)
    header, _ = save_policy(
        path,
        random_weights(rng, [8], frame_stack, features),
        np.full(2, -1.0),
        observation_scale(),
        "tanh",
        {"note": "test"},
        frame_stack=frame_stack,
        features=features,
        perception=perception,
    )
    return header


@pytest.fixture
def policy_file(tmp_path):
    header = save_random(tmp_path / "p.json")
    return header, header.with_suffix(".npz")


def sample_observations(n: int, seed: int = 0) -> np.ndarray:
    """Oracle observations along a random walk (what the perception wrapper also fills)."""
    env = ppo_train.make_base_env(tiny_config())
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    while len(out) < n:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(obs)
        if terminated or truncated:
            obs, _ = env.reset(seed=seed + len(out))
    return np.array(out)


# -- the file format -------------------------------------------------------------------------
def test_round_trip_and_predict_shapes(policy_file):
    header, arrays = policy_file
    policy = load_policy(arrays)  # either file of the pair will do
    assert load_policy(header).header["net_arch"] == [8]
    obs = sample_observations(5)
    batch, state = policy.predict(obs, deterministic=True)
    assert batch.shape == (5, 2) and batch.dtype == np.float32 and state is None
    single, _ = policy.predict(obs[2], deterministic=True)
    assert single.shape == (2,)
    np.testing.assert_allclose(single, batch[2], atol=1e-6)
    assert np.all(np.abs(batch) <= 1.0)


def test_stochastic_actions_come_from_the_given_rng(policy_file):
    obs = sample_observations(3)
    a1, _ = load_policy(policy_file[0], rng=np.random.default_rng(7)).predict(obs)
    a2, _ = load_policy(policy_file[0], rng=np.random.default_rng(7)).predict(obs)
    mean, _ = load_policy(policy_file[0]).predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    assert not np.allclose(a1, mean)


def test_bad_observations_are_refused(policy_file):
    policy = load_policy(policy_file[0])
    with pytest.raises(ValueError, match="shape"):
        policy.predict(np.zeros(64))
    with pytest.raises(ValueError, match="NaN"):
        policy.predict(np.full(O.SIZE, np.nan))


def test_missing_file(tmp_path):
    with pytest.raises(PolicyFileError, match="not found"):
        load_policy(tmp_path / "nothing.json")
    with pytest.raises(PolicyFileError, match="NAME.json or NAME.npz"):
        load_policy(tmp_path / "policy.zip")


def test_half_a_policy_or_no_checksum_is_named(policy_file):
    header, arrays = policy_file
    with pytest.raises(PolicyFileError, match="not found: .*other.npz"):
        load_policy(header.with_name("other.npz"))  # the file given, not its pair
    arrays.rename(arrays.with_name("moved.npz"))
    with pytest.raises(PolicyFileError, match="lacks its other half .*p.npz"):
        load_policy(header)
    arrays.with_name("moved.npz").rename(arrays)
    data = json.loads(header.read_text())
    header.write_text(json.dumps({k: v for k, v in data.items() if k != "weights_sha256"}))
    with pytest.raises(PolicyFileError, match="no weights_sha256"):
        load_policy(header)
    header.write_text(json.dumps(dict(data, net_arch=[64])))
    with pytest.raises(PolicyFileError, match=r"net_arch \[64\].*\[8\]"):
        load_policy(header)


def test_corrupt_header(policy_file):
    header, _ = policy_file
    header.write_text("{not json")
    with pytest.raises(PolicyFileError, match="not valid JSON"):
        load_policy(header)
    header.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(PolicyFileError, match="is not a 'fjoin-ppo-mlp'"):
        load_policy(header)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"version": 99}, "version 99"),
        ({"obs_size": 64}, "64 values"),
        ({"frame_stack": 0}, "frame_stack must be a positive integer"),
        ({"frame_stack": 3}, "frame_lags lists 1 lags for a frame_stack of 3"),
        ({"frame_stack": 3, "frame_lags": [0, 1, 2]}, "3 frame"),
        ({"frame_stack": 2, "frame_lags": [0, 0]}, "frame lags must rise from 0"),
        ({"frame_stack": 2, "frame_lags": [1, 2]}, "frame lags must rise from 0"),
        ({"frame_stack": 2, "frame_lags": [0, 5000]}, "further back than 1000 steps"),
        ({"frame_lags": "0"}, "a list of lags"),
        ({"features": "polar"}, "'polar' features"),
        ({"features": "pixels"}, "unknown features 'pixels'"),
    ],
)
def test_header_that_does_not_fit(policy_file, changes, message):
    header, _ = policy_file
    data = json.loads(header.read_text())
    data.update(changes)
    header.write_text(json.dumps(data))
    with pytest.raises(PolicyFileError, match=message):
        load_policy(header)


def test_version_1_files_still_load(policy_file):
    header, _ = policy_file
    data = json.loads(header.read_text())
    data["version"] = 1
    del data["frame_stack"], data["features"]  # version 1 had one raw frame
    header.write_text(json.dumps(data))
    policy = load_policy(header)
    assert policy.frame_stack == 1
    action, state = policy.predict(np.zeros(O.SIZE, dtype=np.float32), deterministic=True)
    assert action.shape == (2,) and state is None


def test_version_3_files_see_the_latest_frames(tmp_path):
    header = save_random(tmp_path / "p.json", 3, "polar")
    data = json.loads(header.read_text())
    data["version"] = 3
    del data["frame_lags"]  # before version 4, the frame_stack latest observations
    header.write_text(json.dumps(data))
    policy = load_policy(header)
    assert policy.frame_lags == (0, 1, 2) and policy.history_depth == 3


def test_the_perception_a_policy_was_trained_behind_travels_with_it(tmp_path, policy_file):
    from controllers.ppo import (
        BEFORE_VERSION_5,
        BEFORE_VERSION_6,
        BEFORE_VERSION_7,
        LEGACY_PERCEPTION,
    )

    header, _ = policy_file
    assert load_policy(header).perception == {}  # saved without: the wrapper's defaults
    kept = save_random(
        tmp_path / "q.json", perception={"member_out_of_view_s": None, "forget_s": 2}
    )
    saved = {"member_out_of_view_s": None, "forget_s": 2.0}
    assert load_policy(kept).perception == saved
    # Each older version adds what perception lacked then, as it was trained: up to version 6
    # a pair was side by side within recognise's 45 deg; up to 5 estimates froze on the spot
    # and a lost target was lost; up to 4 walkers were kept like anyone else.
    lacked = {
        6: {"side_by_side_within_deg": 45.0},
        5: {"settled_blend": 0.0, "target_hold_s": 0.0},
        4: {"walker_forget_s": None},
    }
    data = json.loads(kept.read_text())
    for version in (6, 5, 4):
        data["version"] = version
        kept.write_text(json.dumps(data))
        saved = {**saved, **lacked[version]}
        assert load_policy(kept).perception == saved
    # Versions 1 and 2 predate the key: they were trained behind the 30 s rule.
    data = json.loads(header.read_text())
    data["version"] = 2
    del data["perception"]
    header.write_text(json.dumps(data))
    assert load_policy(header).perception == {
        **BEFORE_VERSION_5,
        **BEFORE_VERSION_6,
        **BEFORE_VERSION_7,
        **LEGACY_PERCEPTION,
    }
    data["version"] = 3
    header.write_text(json.dumps(data))
    with pytest.raises(PolicyFileError, match="lacks 'perception'"):
        load_policy(header)
    for bad, message in (
        ([30], "must be an object"),
        ({"forget_s": "3"}, "must be a number"),
        ({"forget_s": float("inf")}, "must be finite"),  # JSON's Infinity
    ):
        data["perception"] = bad
        header.write_text(json.dumps(data))
        with pytest.raises(PolicyFileError, match=message):
            load_policy(header)
    # What the wrapper would refuse is refused when the policy is written, not when it runs.
    for bad, message in (({"forget": 3.0}, "unknown perception option"), ({"blend": 2}, "blend")):
        with pytest.raises(PolicyFileError, match=message):
            save_random(tmp_path / "r.json", perception=bad)


def test_evaluation_runs_a_policy_behind_the_perception_it_was_trained_behind(
    tmp_path, monkeypatch
):
    from train import evaluate

    monkeypatch.setattr(evaluate, "run_episode", lambda env, agent, seed, record=False: {})
    for options, kept_s in (({"member_out_of_view_s": 30.0}, 30.0), ({}, None)):
        path = save_random(tmp_path / "p30.json", perception=options)
        runner = evaluate._EpisodeRunner("ppo", path, None)
        runner.run("triangle", seed=0)  # builds the env (the episode itself is stubbed out)
        assert runner.envs[("triangle", False)].env.member_out_of_view_s == kept_s
    from perception.wrapper import resolved_options

    # The shipped policy records every option of its day, as the default config trained it
    # then; a file of version 4, it predates walkers being forgotten, estimates settling on
    # the spot, a lost target being kept and pairs side by side up to 65 deg.
    shipped = evaluate._EpisodeRunner("ppo", None, None)
    trained_behind = {
        **ppo_train.load_config()["perception"],
        "walker_forget_s": None,
        "settled_blend": 0.0,
        "target_hold_s": 0.0,
        "side_by_side_within_deg": 45.0,
    }
    assert shipped.perception == resolved_options(trained_behind)
    assert evaluate._EpisodeRunner("scripted", None, None).perception is None
    odd = tmp_path / "odd.json"
    data = json.loads(path.read_text())
    data["perception"] = {"forget": 3.0}  # edited by hand: save_policy refuses it
    odd.write_text(json.dumps(data))
    odd.with_suffix(".npz").write_bytes(path.with_suffix(".npz").read_bytes())
    with pytest.raises(ValueError, match="odd.json: unknown perception option.*'forget'"):
        evaluate._EpisodeRunner("ppo", odd, None)


def test_corrupt_or_replaced_arrays(policy_file):
    header, arrays = policy_file
    raw = bytearray(arrays.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    arrays.write_bytes(bytes(raw))
    with pytest.raises(PolicyFileError, match="checksum"):
        load_policy(header)


def test_arrays_of_the_wrong_size_are_refused(tmp_path):
    rng = np.random.default_rng(1)
    weights = random_weights(rng, [8])
    weights[0] = (weights[0][0][:, :60], weights[0][1])
    with pytest.raises(PolicyFileError, match="do not follow"):
        NumpyMlpPolicy(weights, np.zeros(2), observation_scale())
    with pytest.raises(PolicyFileError, match="65"):
        save_policy(tmp_path / "p.npz", weights, np.zeros(2), np.ones(60), "tanh", {})
    with pytest.raises(PolicyFileError, match="2 frame"):
        NumpyMlpPolicy(random_weights(rng, [8]), np.zeros(2), observation_scale(), frame_stack=2)


def test_npz_holds_no_pickles(policy_file):
    _, arrays = policy_file
    with np.load(arrays, allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)


# -- frame stacking --------------------------------------------------------------------------
def test_stack_frames_is_gymnasium_frame_stacking():
    """Same vectors as FrameStackObservation(padding "reset") + FlattenObservation, across a
    reset, so the policy sees in `fjoin evaluate` what it was trained on."""
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    config = tiny_config()
    stacked_env = FlattenObservation(FrameStackObservation(ppo_train.make_base_env(config), 3))
    history = None
    for expected, obs, start in in_step(stacked_env, ppo_train.make_base_env(config)):
        history = stack_frames(history, obs[None], start, 3)
        np.testing.assert_array_equal(history.reshape(-1), expected)


def in_step(expected_env, env, seeds=(4, 5), steps=6):
    """Both envs reset with each seed and driven by the same random actions: yields what
    ``expected_env`` gives, ``env``'s observation, and whether it starts an episode."""
    rng = np.random.default_rng(0)
    for seed in seeds:
        expected, _ = expected_env.reset(seed=seed)
        obs, _ = env.reset(seed=seed)
        start = np.ones(1, dtype=bool)
        for _ in range(steps):
            yield expected, obs, start
            action = rng.uniform(-1, 1, 2).astype(np.float32)
            expected, *_ = expected_env.step(action)
            obs, *_ = env.step(action)
            start = np.zeros(1, dtype=bool)


def test_polar_features_give_distance_and_bearing():
    obs = np.zeros(O.SIZE)
    obs[[0, 1, 4, 5, O.SPOT_KNOWN]] = [3.0, 4.0, 0.0, -2.0, 1.0]
    person = O.PEOPLE.start + O.PERSON_FIELDS  # the second person slot
    obs[person : person + O.PERSON_FIELDS] = [-1.0, 0.0, 1.0, 0.0, 0.0, 1.0]
    got = frame_features(obs[None], "polar")[0]
    assert got.shape == (frame_size("polar"),) == (95,)
    np.testing.assert_allclose(got[: O.SIZE], obs * observation_scale())
    polar = got[O.SIZE :].reshape(-1, 3)
    np.testing.assert_allclose(polar[0], [1.25, 0.6, 0.8])  # spot: 5 m at atan2(4, 3)
    np.testing.assert_allclose(polar[1], [0.5, 0.0, -1.0])  # centre: 2 m to the right
    np.testing.assert_allclose(polar[2], 0.0)  # first person slot: absent
    np.testing.assert_allclose(polar[3], [0.25, -1.0, 0.0])  # a person 1 m behind
    assert np.all(polar[4:] == 0.0)
    np.testing.assert_array_equal(frame_features(obs[None], "raw")[0], got[: O.SIZE])
    with pytest.raises(PolicyFileError, match="unknown features"):
        frame_features(obs, "pixels")


def test_handed_features_end_with_the_handedness():
    obs = sample_observations(3)
    polar = frame_features(obs, "polar")
    handed = frame_features(obs, "polar_handed")
    assert handed.shape == (3, frame_size("polar_handed")) == (3, 96)
    np.testing.assert_array_equal(handed[:, :-1], polar)
    np.testing.assert_array_equal(handed[:, -1], 1.0)  # the world as it is, by default
    mixed = frame_features(obs, "polar_handed", handedness=np.array([1.0, -1.0, 1.0]))
    np.testing.assert_array_equal(mixed[:, -1], [1.0, -1.0, 1.0])


def test_frame_lags():
    assert frame_lags(3) == (0, 1, 2)
    assert frame_lags([0, 1, 2, 4, 8, 16, 32, 64]) == (0, 1, 2, 4, 8, 16, 32, 64)
    for bad, message in [
        (0, "positive integer"),
        (True, "positive integer or a list"),
        ([], "rise from 0"),
        ([0, 2, 1], "rise from 0"),
        ([0, 1.5], "a list of lags"),
    ]:
        with pytest.raises(PolicyFileError, match=message):
            frame_lags(bad)


def test_spaced_frames_policy_keeps_a_history_as_deep_as_its_oldest_lag(tmp_path):
    header = save_random(tmp_path / "p.json", [0, 1, 4], "polar")
    saved = json.loads(header.read_text())
    assert saved["frame_stack"] == 3 and saved["frame_lags"] == [0, 1, 4]
    policy = load_policy(header)
    assert policy.frame_lags == (0, 1, 4) and policy.history_depth == 5
    obs = sample_observations(7)
    state = None
    for t in range(7):
        action, state = policy.predict(obs[t], state, np.array([t == 0]), deterministic=True)
    assert state.shape == (1, 5, O.SIZE)
    np.testing.assert_array_equal(state[0], obs[2:7])
    expected = policy.action_mean(frame_features(obs[[2, 5, 6]], "polar").reshape(1, -1))[0]
    np.testing.assert_allclose(action, np.clip(expected, -1, 1), atol=1e-6)


def test_stacking_policy_keeps_its_history_in_the_state(tmp_path):
    policy = load_policy(save_random(tmp_path / "p.json", frame_stack=3, features="polar"))
    assert policy.frame_stack == 3 and policy.obs_size == O.SIZE
    obs = sample_observations(4)
    _, state = policy.predict(obs[0], deterministic=True)
    assert state.shape == (1, 3, O.SIZE)
    np.testing.assert_array_equal(state[0], np.repeat(obs[:1], 3, axis=0))
    for t in (1, 2, 3):
        action, state = policy.predict(obs[t], state, np.zeros(1, bool), deterministic=True)
    np.testing.assert_array_equal(state[0], obs[1:4])
    expected = policy.action_mean(frame_features(obs[1:4], "polar").reshape(1, -1))[0]
    np.testing.assert_allclose(action, np.clip(expected, -1, 1), atol=1e-6)
    # A new episode forgets the old one: the same as starting with no state.
    fresh, _ = policy.predict(obs[0], None, deterministic=True)
    again, state = policy.predict(obs[0], state, np.ones(1, bool), deterministic=True)
    np.testing.assert_array_equal(fresh, again)
    with pytest.raises(ValueError, match="episode_start"):
        policy.predict(obs[:2], np.repeat(state, 2, axis=0), np.ones(3, bool))


# -- agreement with SB3 ----------------------------------------------------------------------
@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize(
    ("frame_stack", "features"),
    [(1, "raw"), (3, "polar"), (2, "polar_handed"), ([0, 2, 5], "polar_handed")],
)
def test_numpy_inference_equals_sb3(activation, frame_stack, features):
    pytest.importorskip("stable_baselines3")
    import torch

    torch.manual_seed(0)
    config = tiny_config(
        activation=activation, frame_stack=frame_stack, features=features, net_arch=[16, 8]
    )
    policy = ppo_train.make_policy(config)
    # Perturb the weights so biases and the action layer are not their near-zero init.
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(0.3 * torch.randn_like(p))
    raw = sample_observations(40)
    ours = ppo_train.numpy_policy(policy, config)
    state, got = None, []
    for obs in raw:
        action, state = ours.predict(obs, state, np.zeros(1, bool), deterministic=True)
        got.append(action)
    # Step t sees the observations at t - lag, oldest first, the first one before the start.
    oldest_first = np.array(frame_lags(frame_stack)[::-1])
    rows = np.maximum(np.arange(len(raw))[:, None] - oldest_first[None, :], 0)
    inputs = frame_features(raw[rows], features).reshape(len(raw), -1)
    expected, _ = policy.predict(inputs.astype(np.float32), deterministic=True)
    np.testing.assert_allclose(np.array(got), expected, atol=1e-5)


@pytest.mark.parametrize("frame_stack", [2, [0, 3]])
@pytest.mark.parametrize("features", ["raw", "polar", "polar_handed"])
def test_training_env_matches_the_policy_space(features, frame_stack):
    config = tiny_config(frame_stack=frame_stack, features=features)
    env = ppo_train.make_training_env(config)
    space = ppo_train.training_observation_space(config)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == space.shape == (2 * frame_size(features),)
    np.testing.assert_allclose(env.observation_space.low, space.low)
    np.testing.assert_allclose(env.observation_space.high, space.high)
    assert env.observation_space.contains(obs)
    raw = ppo_train.make_base_env(config).reset(seed=0)[0]
    np.testing.assert_allclose(obs, np.tile(frame_features(raw, features), 2), rtol=1e-6)


def test_training_env_stacks_the_frames_the_policy_sees(tmp_path):
    """With frames spaced out, PPO's env and the exported policy give the network the same
    inputs step by step, across a reset."""
    config = tiny_config(frame_stack=[0, 1, 3], features="polar_handed")
    env = ppo_train.make_training_env(config)
    policy = load_policy(save_random(tmp_path / "p.json", [0, 1, 3], "polar_handed"))
    history = None
    for expected, obs, start in in_step(env, ppo_train.make_base_env(config)):
        history = stack_frames(history, obs[None], start, policy.history_depth)
        np.testing.assert_allclose(policy.network_inputs(history)[0], expected, rtol=1e-6)


# -- the imitation's pieces ------------------------------------------------------------------
def test_demonstration_history_stays_inside_each_episode():
    data = ppo_train.Demonstrations(gamma=0.5)
    for length in (2, 4):
        data.add(
            [
                {
                    "observations": np.arange(length, dtype=np.float32)[:, None] * np.ones(O.SIZE),
                    "actions": np.zeros((length, 2), np.float32),
                    "rewards": np.ones(length, np.float32),
                }
            ]
        )
    arrays = data.arrays(frame_stack=3)
    assert len(data) == 6
    np.testing.assert_array_equal(
        arrays["history"],
        [[0, 0, 0], [0, 0, 1], [2, 2, 2], [2, 2, 3], [2, 3, 4], [3, 4, 5]],
    )
    spaced = data.arrays(frame_stack=[0, 2])  # now and two steps back, oldest first
    np.testing.assert_array_equal(
        spaced["history"], [[0, 0], [0, 1], [2, 2], [2, 3], [2, 4], [3, 5]]
    )
    np.testing.assert_allclose(arrays["returns"], [1.5, 1.0, 1.875, 1.75, 1.5, 1.0])


@pytest.mark.parametrize("formation", ["face-to-face", "L-shaped", "circle"])
def test_the_mirror_image_is_what_the_scripted_controller_sees_mirrored(formation):
    # The mirror augmentation is only sound if the expert, shown the mirror image of a state,
    # does the mirror image of what it does: the same speed, the opposite turn.
    from controllers.scripted import ScriptedJoinController
    from fjoin_env.env import JoinEnv

    env = JoinEnv(None, "oracle", {"scene": {"formations": [formation]}})
    fresh = np.ones(1, bool)
    turns = []
    for seed in (1, 2):
        obs, _ = env.reset(seed=seed)
        for _ in range(25):
            action, _ = ScriptedJoinController().predict(obs, None, fresh)
            mirrored = ppo_train.mirror_observations(obs)
            np.testing.assert_array_equal(ppo_train.mirror_observations(mirrored), obs)
            seen, _ = ScriptedJoinController().predict(mirrored, None, fresh)
            np.testing.assert_allclose(seen, ppo_train.mirror_actions(action), atol=1e-5)
            turns.append(action[1])
            obs, *_ = env.step(action)
    assert np.ptp(turns) > 0.1  # the check saw the controller turn, not only drive straight


def test_face_to_face_views_swap_sides_in_the_mirror():
    obs = np.zeros(O.SIZE, dtype=np.float32)
    obs[O.FORMATION.start] = 1.0  # face-to-face
    bins = np.arange(O.VIEW_BIN.start, O.VIEW_BIN.stop)  # -90, -60, ..., 90 deg
    obs[bins[1]], obs[O.VIEW_ANGLE] = 1.0, -60 / 90
    mirrored = ppo_train.mirror_observations(obs)
    assert mirrored[bins[5]] == 1.0 and mirrored[bins].sum() == 1.0
    assert mirrored[O.VIEW_ANGLE] == pytest.approx(60 / 90)
    obs[bins] = 0.0
    obs[bins[0]] = 1.0  # a pair seen end on: -90 and +90 are the same view
    assert ppo_train.mirror_observations(obs)[bins[0]] == 1.0
    obs[O.FORMATION.start], obs[O.FORMATION.start + 1] = 0.0, 1.0  # side-by-side: folded by abs
    np.testing.assert_array_equal(ppo_train.mirror_observations(obs)[bins], obs[bins])


def test_mirrored_demonstrations_double_the_data():
    episode = {
        "observations": np.random.default_rng(0).normal(size=(3, O.SIZE)).astype(np.float32),
        "actions": np.array([[0.5, 0.2], [0.4, -0.1], [0.0, 0.0]], np.float32),
        "rewards": np.ones(3, np.float32),
    }
    data = ppo_train.Demonstrations(gamma=0.5, mirror=True)
    data.add([episode])
    arrays = data.arrays(frame_stack=2)
    assert len(data) == 6
    np.testing.assert_allclose(arrays["actions"][3:], [[0.5, -0.2], [0.4, 0.1], [0.0, 0.0]])
    np.testing.assert_array_equal(arrays["history"][3:], [[3, 3], [3, 4], [4, 5]])
    np.testing.assert_allclose(arrays["returns"][3:], arrays["returns"][:3])
    np.testing.assert_array_equal(arrays["handedness"], [1, 1, 1, -1, -1, -1])


@pytest.mark.parametrize(("loss", "turn"), [("mse", 0.2), ("l1", 1.0)])
def test_the_median_fit_turns_one_way_where_the_expert_turns_either(loss, turn):
    """The same view, the expert turning left in 60 % of the steps and right in 40 % (what
    its memory decided): the mean is a slow turn, the median the expert's left turn."""
    pytest.importorskip("stable_baselines3")
    import torch

    torch.manual_seed(0)
    config = tiny_config(features="polar", frame_stack=1, net_arch=[16])
    config["fit"].update(loss=loss, learning_rate=0.01, batch_size=50, mirror=False)
    view = np.zeros((50, O.SIZE), np.float32)
    actions = np.zeros((50, 2), np.float32)
    actions[:30, 1], actions[30:, 1] = 1.0, -1.0
    data = ppo_train.Demonstrations(gamma=0.5)
    data.add([{"observations": view, "actions": actions, "rewards": np.zeros(50, np.float32)}])
    policy = ppo_train.make_policy(config)
    ppo_train.fit_demonstrations(policy, data, config, np.random.default_rng(0), epochs=400)
    action = ppo_train.numpy_policy(policy, config).predict(view[0], deterministic=True)[0]
    assert action[1] == pytest.approx(turn, abs=0.1)


@pytest.mark.parametrize(("features", "turn"), [("polar", 0.0), ("polar_handed", -1.0)])
def test_handedness_lets_the_imitation_turn_where_the_world_is_its_own_mirror(features, turn):
    """Nothing in view: the expert turns right (-1), its mirror image left. On its own the
    mirrored data teaches the mean of both, standing still; with the handedness input the
    network learns, for the world as it is, the expert's own way."""
    pytest.importorskip("stable_baselines3")
    import torch

    torch.manual_seed(0)
    config = tiny_config(features=features, frame_stack=1, net_arch=[16])
    config["fit"].update(learning_rate=0.01, batch_size=32)
    empty = np.zeros((50, O.SIZE), np.float32)  # the mirror image of nothing is nothing
    actions = np.tile(np.array([[0.0, -1.0]], np.float32), (50, 1))
    data = ppo_train.Demonstrations(gamma=0.5, mirror=True)
    data.add([{"observations": empty, "actions": actions, "rewards": np.zeros(50, np.float32)}])
    policy = ppo_train.make_policy(config)
    ppo_train.fit_demonstrations(policy, data, config, np.random.default_rng(0), epochs=60)
    action = ppo_train.numpy_policy(policy, config).predict(empty[0], deterministic=True)[0]
    assert action[1] == pytest.approx(turn, abs=0.1)


def test_teacher_is_the_scripted_controller_until_it_arrives():
    from controllers.scripted import ScriptedJoinController

    teacher, controller = ppo_train.Teacher(arrive_radius=0.1), ScriptedJoinController()
    env = ppo_train.make_base_env(tiny_config())
    obs, _ = env.reset(seed=10_001)
    ours = theirs = None
    for _ in range(20):  # far from the spot: the controller's own actions
        a, ours = teacher.predict(obs, ours, np.zeros(1, bool))
        b, theirs = controller.predict(obs, theirs, np.zeros(1, bool))
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
    near = np.zeros(O.SIZE, dtype=np.float32)
    near[[0, 1, O.SPOT_KNOWN]] = [0.06, -0.03, 1.0]
    near[2], near[3] = np.cos(0.3), np.sin(0.3)  # the centre is 0.3 rad to the left
    action, _ = teacher.predict(near)
    assert action[0] == 0.0 and action[1] > 0.3
    near[2], near[3] = 1.0, 0.0  # facing the centre: stand still
    np.testing.assert_array_equal(teacher.predict(near)[0], [0.0, 0.0])


def test_the_teacher_and_the_shield_take_the_training_envs_speed_limits():
    config = tiny_config()
    assert ppo_train.robot_limits(config) == {"max_speed": 0.6, "max_turn_rate": 1.2}
    config["env_config"] = dict(
        config["env_config"], robot={"max_speed": 0.9, "max_turn_rate": 1.5}
    )
    assert ppo_train.robot_limits(config) == {"max_speed": 0.9, "max_turn_rate": 1.5}
    before = dict(ppo_train._WORKER)
    ppo_train._init_worker(config)  # what each worker process does
    expert = ppo_train._WORKER["expert"].controller
    ppo_train._WORKER.pop("threads").restore_original_limits()
    ppo_train._WORKER.clear()
    ppo_train._WORKER.update(before)
    assert (expert.max_speed, expert.max_turn_rate) == (0.9, 1.5)
    assert ppo_train.numpy_policy(ppo_train.make_policy(config), config).max_speed == 0.9


def test_expert_labels_every_step_whoever_drives():
    config = tiny_config()
    env = ppo_train.make_base_env(config)
    expert = ppo_train.Teacher(config["teacher"]["arrive_radius"])
    demo = ppo_train.run_episode(env, expert, ppo_train.EpisodeJob(seed=10_003))
    assert demo["success"] and not demo["collision"]
    # Undisturbed, the expert's labels are what it executed: replaying them gives the same run.
    obs, _ = env.reset(seed=10_003)
    for t, action in enumerate(demo["actions"]):
        np.testing.assert_array_equal(obs, demo["observations"][t])
        obs, *_ = env.step(action)
    # A student drives: the labels are still the expert's, on the student's states.
    student = NumpyMlpPolicy(
        random_weights(np.random.default_rng(3), [8]), np.zeros(2), observation_scale()
    )
    driven = ppo_train.run_episode(env, expert, ppo_train.EpisodeJob(10_003, student))
    state, start = None, np.ones(1, bool)
    for obs, label in zip(driven["observations"], driven["actions"]):
        action, state = expert.predict(obs, state, start, True)
        np.testing.assert_array_equal(action, label)
        start = np.zeros(1, bool)
    assert len(driven["rewards"]) == len(driven["actions"]) >= 1


def test_config_rejects_unknown_keys_and_bad_values(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"ppo": {"n_step": 10}}))
    with pytest.raises(KeyError, match="ppo.n_step"):
        ppo_train.load_config(path)
    path.write_text(json.dumps({"ppo": 10}))
    with pytest.raises(ValueError, match="'ppo' takes a dict, got int"):
        ppo_train.load_config(path)
    with pytest.raises(ValueError, match="observation"):
        ppo_train.check_config(tiny_config(observation="camera"))
    with pytest.raises(ValueError, match="frame_stack"):
        ppo_train.check_config(tiny_config(frame_stack=0))
    with pytest.raises(ValueError, match="config frame_stack: frame lags must rise from 0"):
        ppo_train.check_config(tiny_config(frame_stack=[0, 4, 2]))
    path.write_text(json.dumps({"frame_stack": [0, 1, 2, 4]}))
    assert ppo_train.load_config(path)["frame_stack"] == [0, 1, 2, 4]
    # The wrapper's options merge over the defaults and are checked as the wrapper takes them.
    path.write_text(json.dumps({"perception": {"forget_s": 2.0}}))
    config = ppo_train.load_config(path)
    assert config["perception"] == {"member_out_of_view_s": None, "forget_s": 2.0}
    ppo_train.check_config(config)
    with pytest.raises(ValueError, match="config perception: unknown perception option"):
        ppo_train.check_config(tiny_config(perception={"forget": 2.0}))
    config = tiny_config()
    config["teacher"]["detours"] = "no"
    with pytest.raises(ValueError, match="teacher.detours must be true or false, got 'no'"):
        ppo_train.check_config(config)
    config = tiny_config()
    config["fit"]["loss"] = "huber"
    with pytest.raises(ValueError, match="fit.loss must be one of"):
        ppo_train.check_config(config)


def test_shipped_config_keeps_clear_of_evaluation_seeds():
    config = ppo_train.load_config()
    assert config["observation"] == "perception"
    assert config["seed"] >= 200 and config["validation"]["seed"] >= 200


def test_cli_knows_train_ppo():
    from train.cli import build_parser

    args = build_parser().parse_args(["train", "ppo", "--timesteps", "64", "--n-envs", "1"])
    assert args._module == "train.ppo_train" and args.timesteps == 64 and args.n_envs == 1


# -- the shipped policy ----------------------------------------------------------------------
class RandomPolicy:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return self.rng.uniform(-1, 1, 2).astype(np.float32), state


def joining_runs(controller, controller_name: str, seeds: range) -> list[dict]:
    from fjoin_env.formations import FORMATIONS
    from train.evaluate import make_env, run_episode

    envs = {}
    out = []
    for k, seed in enumerate(seeds):
        formation = FORMATIONS[k % len(FORMATIONS)]
        env = envs.setdefault(formation, make_env(controller_name, formation))
        out.append(run_episode(env, controller, seed)["info"])
    return out


def test_shipped_policy_is_small_and_stacks_frames():
    policy = load_policy()
    assert DEFAULT_POLICY.stat().st_size + DEFAULT_POLICY.with_suffix(".npz").stat().st_size < 1e6
    assert policy.header["training"]["observation"] == "perception"
    assert policy.frame_stack == policy.header["frame_stack"] >= 1
    assert policy.shield is True  # it runs behind controllers.safety's clearance shield


@pytest.mark.slow
def test_shipped_policy_beats_random_on_perception():
    """A few seeded episodes of `fjoin evaluate --controller ppo` (seeds it never trained on)."""
    ours = joining_runs(load_policy(), "ppo", range(900, 904))
    rand = joining_runs(RandomPolicy(0), "ppo", range(900, 904))
    assert sum(i["success"] for i in ours) >= 3 > sum(i["success"] for i in rand)


# -- training --------------------------------------------------------------------------------
@pytest.mark.slow
def test_training_smoke_run(tmp_path):
    pytest.importorskip("stable_baselines3")
    report = ppo_train.train(tiny_config(), tmp_path, show_progress=False)
    assert report["ppo"]["timesteps"] >= 128
    assert report["imitation"]["samples"] > 0
    assert report["chosen"]["stage"] in {v["stage"] for v in report["validation"]} | {"ppo 64"}
    assert (tmp_path / "progress.csv").is_file()
    assert list(tmp_path.glob("events.out.tfevents.*"))
    assert list((tmp_path / "checkpoints").glob("ppo_*_steps.zip"))
    policy = load_policy(tmp_path / "ppo_join.json")
    assert policy.header["net_arch"] == [16]
    assert policy.frame_stack == ppo_train.load_config()["frame_stack"]
    assert policy.features == ppo_train.load_config()["features"] == "polar_handed"
    assert policy.shield is True  # the default config's shield "run": trained bare, run behind
    assert policy.perception == {}  # trained on the oracle: no perception to record
    assert policy.header["training"]["ppo"]["timesteps"] == report["ppo"]["timesteps"]
    action, _ = policy.predict(np.zeros(O.SIZE, dtype=np.float32), deterministic=True)
    assert action.shape == (2,)
    json.dumps(report, allow_nan=False)  # the --json report is strict JSON


@pytest.mark.slow
def test_train_command_end_to_end(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    config = tmp_path / "c.json"
    config.write_text(
        json.dumps(
            {
                "observation": "oracle",
                "vec_env": "dummy",
                "frame_stack": 2,
                "net_arch": [16],
                "demos": {"episodes": 1},
                "fit": {"epochs": 1},
                "dagger": {"rounds": 0},
                "validation": {"episodes": 0},
                "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1},
            }
        )
    )
    code = ppo_train.main(
        [
            "--config",
            str(config),
            "--timesteps",
            "64",
            "--n-envs",
            "1",
            "--seed",
            "10003",
            "--out",
            str(tmp_path / "run"),
            "--json",
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["seed"] == 10003 and report["n_envs"] == 1 and report["frame_stack"] == 2
    assert report["training_episode_seeds"] == [10003, 10003]
    assert (tmp_path / "run" / "ppo_join.npz").is_file()


def test_loading_and_running_the_policy_needs_no_torch():
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from controllers.ppo import load_policy; import train.ppo_train;"
        "p = load_policy(); a, s = p.predict(np.zeros(65, dtype=np.float32), deterministic=True);"
        "p.predict(np.zeros(65, dtype=np.float32), s, np.zeros(1, bool), deterministic=True);"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    root = str(Path(__file__).resolve().parents[1])
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root)
