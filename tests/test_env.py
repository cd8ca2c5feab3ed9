"""fjoin/Join-v0: API conformance, determinism, episode ends, reward signs and bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fjoin_env  # noqa: F401  (registers fjoin/Join-v0)
from controllers.goto import GoToSpotController
from fjoin_env import observation as O
from fjoin_env.config import default_config, merge_config, validate_config
from fjoin_env.env import JoinEnv
from fjoin_env.scene import build_scene


def test_gymnasium_check_env():
    check_env(JoinEnv(), skip_render_check=False)


def test_stable_baselines3_checker():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(JoinEnv(), warn=True)


def test_registered_with_a_time_limit():
    env = gym.make("fjoin/Join-v0")
    assert env.spec.max_episode_steps == 600
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def rollout(seed: int, steps: int = 150) -> tuple[list[np.ndarray], list[float], list[dict]]:
    env = JoinEnv(config={"scene": {"outliers": [3, 3], "outlier_kinds": ["walker"]}})
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards, infos = [obs], [], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        infos.append({k: v for k, v in info.items() if k != "rewards"})
        if terminated:
            break
    return observations, rewards, infos


def test_same_seed_same_episode():
    a, b = rollout(11), rollout(11)
    assert len(a[0]) == len(b[0])
    for x, y in zip(a[0], b[0]):
        np.testing.assert_array_equal(x, y)
    assert a[1] == b[1]
    assert a[2] == b[2]


def test_different_seeds_differ():
    assert not np.array_equal(rollout(1, 5)[0][0], rollout(2, 5)[0][0])


@pytest.mark.parametrize("seed", range(20))
def test_observations_stay_in_their_space(seed):
    env = JoinEnv(
        config={"scene": {"n_groups": [1, 3], "outliers": [0, 3]}, "room": {"size": [14.0, 14.0]}}
    )
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(30):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(env.action_space.sample())


def scene_with_robot_at(pose, seed=0, **scene_cfg):
    cfg = validate_config(
        merge_config(
            default_config(), {"scene": {"outliers": [0, 0], "clutter": [0, 0], **scene_cfg}}
        )
    )
    scene = build_scene(cfg, np.random.default_rng(seed))
    scene.robot_start = np.array(pose(scene), dtype=float)
    return scene


@pytest.mark.parametrize("kind", fjoin_env.FORMATIONS)
def test_robot_placed_on_the_spot_and_stopped_succeeds(kind):
    scene = scene_with_robot_at(lambda s: s.target.spots[0], formations=[kind])
    env = JoinEnv()
    env.reset(seed=0, options={"scene": scene})
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["success"] and not info["collision"]
    assert info["final_position_error"] < 0.05
    assert info["heading_error_deg"] < 1.0
    assert info["rewards"]["success"] == 1.0 and reward > 5.0


def test_collision_terminates_with_a_penalty():
    def facing_member(s):
        m = s.positions[s.target.members[0]]
        return (m[0] - 0.8, m[1], 0.0)

    scene = scene_with_robot_at(facing_member)
    env = JoinEnv()
    env.reset(seed=0, options={"scene": scene})
    for _ in range(60):
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and info["collision"] and not info["success"]
    assert info["rewards"]["collision"] == 1.0 and reward < -5.0


def test_reward_term_signs():
    env = JoinEnv()
    weights = env.config["rewards"]
    assert weights["progress"] > 0 and weights["success"] > 0
    for bad in ("collision", "ospace_intrusion", "personal_space", "time"):
        assert weights[bad] < 0
    # Driving toward the spot earns positive progress; away, negative.
    scene = scene_with_robot_at(
        lambda s: (
            *(
                s.target.spots[0][:2]
                + 2.0
                * np.array(
                    [
                        math.cos(s.target.spots[0][2] + math.pi),
                        math.sin(s.target.spots[0][2] + math.pi),
                    ]
                )
            ),
            s.target.spots[0][2],
        )
    )
    env.reset(seed=0, options={"scene": scene})
    gains = [
        env.step(np.array([1.0, 0.0], dtype=np.float32))[4]["rewards"]["progress"] for _ in range(5)
    ]
    assert sum(gains) > 0.05
    env.reset(seed=0, options={"scene": scene})
    gains = [
        env.step(np.array([-1.0, 0.0], dtype=np.float32))[4]["rewards"]["progress"]
        for _ in range(5)
    ]
    assert sum(gains) < -0.01


def test_ospace_intrusion_is_counted():
    scene = scene_with_robot_at(lambda s: (*s.target.center, 0.0), formations=["circle"])
    env = JoinEnv()
    env.reset(seed=0, options={"scene": scene})
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["rewards"]["ospace_intrusion"] == 1.0 and info["ospace_intrusion_steps"] == 1


def test_goto_controller_joins_on_oracle():
    env = gym.make("fjoin/Join-v0", config={"scene": {"outliers": [0, 0], "clutter": [0, 0]}})
    controller = GoToSpotController()
    successes = 0
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            action, _ = controller.predict(obs)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += info["success"]
        if info["success"]:
            assert info["ospace_intrusion_steps"] == 0
    assert successes >= 9


def test_rgb_array_render():
    env = JoinEnv(render_mode="rgb_array")
    env.reset(seed=3)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 5  # something is drawn


@pytest.mark.parametrize(
    "action",
    [
        np.array([np.nan, 0.0]),
        np.array([0.0, np.inf]),
        np.zeros(3),
        np.zeros((2, 1)),
        "go",
    ],
)
def test_bad_actions_raise_clear_errors(action):
    env = JoinEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_out_of_range_actions_are_clipped():
    env = JoinEnv()
    env.reset(seed=0)
    env.step(np.array([5.0, -5.0]))
    assert env.drive.v <= env.drive.max_speed + 1e-9


def test_unknown_config_keys_and_names_raise():
    with pytest.raises(KeyError, match="robot.wheels"):
        JoinEnv(config={"robot": {"wheels": 3}})
    with pytest.raises(KeyError, match="colour"):
        JoinEnv(config={"colour": "red"})
    with pytest.raises(ValueError, match="unknown formation 'pentagon'"):
        JoinEnv(config={"scene": {"formations": ["pentagon"]}})
    with pytest.raises(ValueError, match="unknown observation"):
        JoinEnv(observation="lidar")
    with pytest.raises(ValueError, match="render_mode"):
        JoinEnv(render_mode="human")
    with pytest.raises(KeyError, match="unknown reset options"):
        JoinEnv().reset(seed=0, options={"difficulty": 3})


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"robot": {"max_speed": "fast"}}, "robot.max_speed' takes a number, got 'fast'"),
        ({"rewards": {"success": None}}, "rewards.success' takes a number"),
        ({"scene": {"formations": "triangle"}}, "scene.formations' takes a list"),
        ({"render": {"ego": 1}}, "render.ego' takes true or false"),
        ({"robot": {"start_distance": [-5.0, -2.0]}}, "robot.start_distance must be > 0"),
        ({"people": {"walker_speed": [-1.0, -0.5]}}, "people.walker_speed must be >= 0"),
        ({"success": {"position_tolerance": -1.0}}, "success.position_tolerance must be >= 0"),
        ({"social": {"personal_space": -3.0}}, "social.personal_space must be >= 0"),
        ({"observation": {"n_people": 8}}, "n_people is fixed at 5"),
        ({"robot": 0.5}, "'robot' takes a dict, got float"),
    ],
)
def test_config_values_of_the_wrong_kind_name_their_key(config, message):
    with pytest.raises(ValueError, match=message):
        JoinEnv(config=config)


def test_numpy_numbers_are_numbers_in_a_config():
    env = JoinEnv(
        config={
            "robot": {"max_speed": np.float32(0.5)},
            "scene": {"clutter": [np.int64(0), np.int64(1)]},
        }
    )
    assert env.config["robot"]["max_speed"] == 0.5


def test_camera_keys_are_checked_without_an_ego_camera_too():
    with pytest.raises(KeyError, match="camera.fovx"):
        JoinEnv(observation="oracle", config={"camera": {"fovx": 1.0}})


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        JoinEnv().step(np.zeros(2))


def test_several_groups_name_the_nearest_as_target():
    env = JoinEnv(config={"scene": {"n_groups": [3, 3]}, "room": {"size": [16.0, 16.0]}})
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        scene = env.scene
        d = [np.hypot(*(g.center - scene.robot_start[:2])) for g in scene.groups]
        assert info["target_group"] == int(np.argmin(d)) and info["n_groups"] == 3
        # The oracle observation describes the target group.
        c = scene.target.center - scene.robot_start[:2]
        yaw = scene.robot_start[2]
        local = (
            c[0] * math.cos(yaw) + c[1] * math.sin(yaw),
            -c[0] * math.sin(yaw) + c[1] * math.cos(yaw),
        )
        np.testing.assert_allclose(obs[O.CENTER], local, atol=1e-5)


def test_target_group_can_be_chosen():
    env = JoinEnv(
        config={"scene": {"n_groups": [2, 2], "target_group": 1}, "room": {"size": [14.0, 14.0]}}
    )
    _, info = env.reset(seed=0)
    assert info["target_group"] == 1
    with pytest.raises(ValueError, match="target_group"):
        JoinEnv(config={"scene": {"target_group": 4}}).reset(seed=0)


def test_accommodation_opens_the_circle():
    scene = scene_with_robot_at(lambda s: s.target.spots[0], formations=["triangle"])
    before = scene.positions.copy()
    env = JoinEnv(config={"success": {"position_tolerance": 0.0}})
    env.reset(seed=0, options={"scene": scene})
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    moved = np.hypot(*(env.scene.positions - before).T)
    assert 0.05 < moved.max() <= env.config["accommodation"]["max_shift"] + 1e-9
    spot = scene.target.spots[0][:2]
    assert (np.hypot(*(env.scene.positions - spot).T) >= np.hypot(*(before - spot).T) - 1e-9).all()


def test_the_ospace_moves_with_the_members_making_room():
    # A side-by-side pair steps back as the robot takes its spot in front of them: their
    # shared space goes back with them, and the robot stepping in after them intrudes only
    # when it enters that space where it now is.
    scene = scene_with_robot_at(lambda s: s.target.spots[0], formations=["side-by-side"])
    g = scene.target
    home, center, spot = scene.positions[g.members].copy(), g.center.copy(), g.spots[0][:2]
    margin = default_config()["social"]["ospace_margin"]
    env = JoinEnv(config={"success": {"position_tolerance": 0.0}})
    env.reset(seed=0, options={"scene": scene})
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    now = env.scene.positions[g.members]
    moved = center + (now - home).mean(axis=0)
    cx, cy, inner = env.rings[scene.target_group]
    np.testing.assert_allclose((cx, cy), moved, atol=1e-12)
    assert inner == pytest.approx(np.hypot(*(now - moved).T).mean() - margin)
    assert np.hypot(*(moved - spot)) > np.hypot(*(center - spot)) + 0.05
    assert info["ospace_intrusion_steps"] == 0
    old_first = new_first = None
    for step in range(40):  # creep toward the pair
        _, _, _, _, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
        x, y, _ = env.pose
        if old_first is None and np.hypot(x - center[0], y - center[1]) < g.radius - margin:
            old_first = step
        if new_first is None and info["ospace_intrusion_steps"] > 0:
            new_first = step
            cx, cy, inner = env.rings[scene.target_group]
            assert np.hypot(x - cx, y - cy) < inner
    assert old_first is not None and new_first is not None and new_first > old_first


def walkers_among_clutter(seed: int) -> JoinEnv:
    env = JoinEnv(
        config={
            "scene": {"outliers": [3, 3], "outlier_kinds": ["walker"], "clutter": [3, 3]},
            "room": {"size": [8.0, 8.0]},
        }
    )
    env.reset(seed=seed)
    return env


def test_walkers_skip_only_clutter_out_of_reach():
    # Walkers compute clutter pushes only near some clutter; with every piece "in reach" they
    # must walk exactly the same paths (the skipped pieces could not have pushed).
    for seed in range(3):
        pruned, full = walkers_among_clutter(seed), walkers_among_clutter(seed)
        full.crowd.clutter_reach = [(x, y, math.inf) for x, y, _ in full.crowd.clutter_reach]
        near = 0
        for _ in range(150):
            action = np.array([0.3, 0.5], dtype=np.float32)
            pruned.step(action)
            full.step(action)
            np.testing.assert_array_equal(pruned.scene.positions, full.scene.positions)
            np.testing.assert_array_equal(pruned.scene.velocities, full.scene.velocities)
            for i in pruned.crowd.walker_list:
                points = pruned.clutter_points(*pruned.scene.positions[i])
                near += any(math.dist(p, pruned.scene.positions[i]) < 1.2 for p in points)
        assert pruned.crowd.walker_list
    assert near > 0  # some walker did pass close to clutter


def test_heads_settle_on_their_targets_and_turn_again_for_a_new_speaker():
    env = JoinEnv(
        config={
            "scene": {"formations": ["circle"], "outliers": [0, 0]},
            "people": {"speaker_change_rate": 0.0},
        }
    )
    env.reset(seed=3)
    crowd = env.crowd
    for _ in range(30):  # heads turn at most 1.5 rad/s: settled well within 3 s
        env.step(np.zeros(2, dtype=np.float32))
    assert crowd.heads_settled
    np.testing.assert_array_equal(env.scene.head_offset, crowd._head_targets())
    before = env.scene.head_offset.copy()
    while np.array_equal(crowd._head_targets(), before):
        crowd._new_speaker(0)  # someone else speaks: some heads must turn
    env.step(np.zeros(2, dtype=np.float32))
    assert not np.array_equal(env.scene.head_offset, before)
    for _ in range(30):
        env.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_array_equal(env.scene.head_offset, crowd._head_targets())
