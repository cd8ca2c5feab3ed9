"""Perception in the loop: the ego view becomes the oracle's vector layout."""

import numpy as np
import pytest

from fjoin_env import observation as O
from fjoin_env.env import JoinEnv
from perception.wrapper import PerceptionObservation


def make(seed_cfg=None, **options):
    cfg = {"scene": {"outliers": [0, 1], "clutter": [0, 1]}}
    return PerceptionObservation(JoinEnv(observation="ego", config=seed_cfg or cfg), **options)


def test_observations_fill_the_oracle_layout_and_stay_in_space():
    env = make()
    obs, _ = env.reset(seed=4)
    assert obs.shape == (O.SIZE,) and obs.dtype == np.float32
    for _ in range(15):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))
    # Standing still in front of a group for a while, perception has found it.
    assert obs[O.SPOT_KNOWN] == 1.0 and obs[O.CONFIDENCE] > 0.2
    assert obs[O.FORMATION].sum() == 1.0


def test_estimate_is_close_to_the_oracle_when_the_group_is_in_view():
    env = make({"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["triangle"]}})
    errors = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        truth = env.unwrapped.oracle_vector()
        if obs[O.SPOT_KNOWN]:
            errors.append(float(np.hypot(*(obs[O.CENTER] - truth[O.CENTER]))))
    assert len(errors) >= 3 and np.median(errors) < 0.5


def test_same_seed_same_observations():
    runs = []
    for _ in range(2):
        env = make()
        obs, _ = env.reset(seed=9)
        seq = [obs]
        for _ in range(5):
            obs, *_ = env.step(np.array([0.3, 0.1], dtype=np.float32))
            seq.append(obs)
        runs.append(np.stack(seq))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_needs_the_ego_observation():
    with pytest.raises(ValueError, match="ego"):
        PerceptionObservation(JoinEnv())


def _world(env, xy):
    x0, y0, yaw0 = env.unwrapped.start_pose
    c, s = np.cos(yaw0), np.sin(yaw0)
    return np.array([x0 + c * xy[0] - s * xy[1], y0 + s * xy[0] + c * xy[1]])


def test_people_are_tracks_not_obstacles():
    env = make({"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["triangle"]}})
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(10):
            env.step(np.zeros(2, dtype=np.float32))
        people = env.unwrapped.scene.positions
        points = [_world(env, v[:2]) for v in env.obstacles.values()]
        assert env.tracks, "the group in view is tracked"
        for p in points:
            # Body pixels lie within 0.3 m of a person's centre; none may be an obstacle.
            assert np.hypot(*(people - p).T).min() > 0.3


def test_someone_out_of_view_is_not_forgotten():
    env = make({"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}})
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.zeros(2, dtype=np.float32))
    seen = len(env.tracks)
    assert seen >= 2
    for _ in range(60):  # turn away for 6 s, twice the time a person in view is forgotten
        env.step(np.array([0.0, 1.0], dtype=np.float32))
        if (
            abs(
                np.remainder(env.unwrapped.pose[2] - env.unwrapped.start_pose[2], 2 * np.pi) - np.pi
            )
            < 0.5
        ):
            break
    for _ in range(40):
        env.step(np.zeros(2, dtype=np.float32))
    assert len(env.tracks) >= seen


def test_a_far_new_spot_must_persist_to_replace_one_seen_free():
    from perception.wrapper import SPOT_CONFIRM, SPOT_INSIST

    env = make()
    env.reset(seed=0)
    center = np.array([0.0, 0.0])
    here, there = np.array([[1.0, 0.0, np.pi]]), np.array([[-1.0, 0.0, 0.0]])
    # A spot the camera saw free, far from the robot (new estimates would blend in fully).
    env.spot, env.seen_free = here[0, :2].copy(), [here[0, :2].copy()]
    # A spot far away that the camera never looked at changes nothing ...
    for frame in range(1, SPOT_INSIST):
        spot = env._smoothed_spot(there, center, (5.0, 5.0), 1.0)
        assert np.allclose(spot[:2], here[0, :2]), frame
    # ... until it has been seen in SPOT_INSIST frames in a row (a gap behind the group).
    spot = env._smoothed_spot(there, center, (5.0, 5.0), 1.0)
    assert np.allclose(spot[:2], there[0, :2])
    # Without the spot seen free, SPOT_CONFIRM frames are enough.
    env.spot, env.seen_free, env.candidate = here[0, :2].copy(), [], None
    moved = [env._smoothed_spot(there, center, (5.0, 5.0), 1.0)[0] for _ in range(SPOT_CONFIRM)]
    assert moved[-2] == 1.0 and moved[-1] == -1.0


def test_a_spot_seen_free_inside_the_group_ring_gives_way_at_once():
    # Seed 3124: a circle's first view showed two of its members, their spot fell 0.4 m from
    # the circle's centre (seen free: nobody stands in an o-space), and the robot drove into
    # the circle for 9 s while the whole circle's spot waited SPOT_INSIST frames.
    from perception.wrapper import SPOT_CONFIRM

    env = make()
    env.reset(seed=0)
    center = np.array([0.0, 0.0])
    inside, ring = np.array([0.4, 0.0]), np.array([[0.0, 1.2, -np.pi / 2]])
    env.spot, env.seen_free = inside.copy(), [inside.copy()]
    moved = [env._smoothed_spot(ring, center, (5.0, 5.0), 1.2)[1] for _ in range(SPOT_CONFIRM)]
    assert moved[-2] == 0.0 and moved[-1] == 1.2


def test_a_track_reads_its_speed_over_a_window_not_a_frame():
    from perception.wrapper import SPEED_WINDOW_S, Track

    rng = np.random.default_rng(0)
    still = Track(np.zeros(2), 0.0, 1.0, 0.0)
    walker = Track(np.zeros(2), 0.0, 1.0, 0.0)
    for step in range(40):
        t = 0.1 * step
        still.xy = rng.normal(0.0, 0.05, 2)  # 5 cm of estimate noise: 0.5 m/s over one step
        still.update_speed(t)
        walker.xy = np.array([0.7 * t, 0.0]) + rng.normal(0.0, 0.05, 2)
        walker.update_speed(t)
        if t >= SPEED_WINDOW_S:
            assert still.speed < 0.2, t
            assert 0.5 < walker.speed < 0.9, t


def test_someone_walking_past_is_not_taken_into_the_group():
    from perception.wrapper import Track

    env = make({"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}})
    env.reset(seed=0)

    # Two people face to face 1.2 m apart, and a third 0.8 m from their shared space,
    # facing it: standing still, a third member of their ring; walking, a passer-by.
    def track(x, y, yaw, speed):
        t = Track(np.array([x, y]), yaw, 0.9, env.time_s, seen=10)
        t.speed = speed
        return t

    for speed, expected in ((0.0, {0, 1, 2}), (0.8, {0, 1})):
        env.tracks = [track(3.0, 0.6, -np.pi / 2, 0.0), track(3.0, -0.6, np.pi / 2, 0.0)]
        env.tracks.append(track(3.8, 0.0, np.pi, speed))
        env.target_center, env.target_members = None, set()
        group = env._target_group()
        assert group is not None and set(group["members"]) == expected, speed


def test_someone_walking_is_forgotten_soon_after_last_seen():
    from perception.wrapper import CONFIRM_SEEN, Track

    env = make({"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}})
    env.reset(seed=0)
    # Both behind the robot, out of view, last seen a little longer ago than a walker is kept.
    assert env.walker_forget_s is not None
    a_while_ago = env.time_s - env.walker_forget_s - 0.5
    walker = Track(np.array([-2.0, 0.5]), 0.0, 0.9, a_while_ago, seen=CONFIRM_SEEN + 5)
    walker.speed = 0.8
    standing = Track(np.array([-2.0, -1.5]), 0.0, 0.9, a_while_ago, seen=CONFIRM_SEEN + 5)
    env.tracks = [walker, standing]
    env.step(np.zeros(2, dtype=np.float32))
    kept = [t.xy.tolist() for t in env.tracks]
    assert [-2.0, -1.5] in kept and [-2.0, 0.5] not in kept


def _members_left_behind(**options):
    """Tracks after one step with a member of the target group and a passer-by behind the
    robot (the odometry frame's -x), both last seen more than OUT_OF_VIEW_FORGET_S ago."""
    from perception.wrapper import CONFIRM_SEEN, OUT_OF_VIEW_FORGET_S, Track

    env = PerceptionObservation(
        JoinEnv(
            observation="ego",
            config={"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}},
        ),
        **options,
    )
    env.reset(seed=0)
    long_ago = env.time_s - OUT_OF_VIEW_FORGET_S - 1.0
    member = Track(np.array([-3.0, 0.5]), 0.0, 0.9, long_ago, seen=CONFIRM_SEEN + 5)
    member.member = True
    stranger = Track(np.array([-3.0, -1.5]), 0.0, 0.9, long_ago, seen=CONFIRM_SEEN + 5)
    env.tracks = [member, stranger]
    env.step(np.zeros(2, dtype=np.float32))
    member_kept = any(t.member and np.hypot(*(t.xy - [-3.0, 0.5])) < 1e-9 for t in env.tracks)
    stranger_kept = any(np.hypot(*(t.xy - [-3.0, -1.5])) < 1e-9 for t in env.tracks)
    return member_kept, stranger_kept


def test_a_member_out_of_view_is_kept_however_long():
    # Forgotten after 30 s out of view, a circle member was driven into (seed 13004).
    assert _members_left_behind() == (True, False)


def test_how_long_members_are_kept_out_of_view_is_an_option():
    # What the shipped PPO policy was trained behind: members forgotten like anyone else.
    assert _members_left_behind(member_out_of_view_s=30.0) == (False, False)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"forget": 3.0}, "unknown perception option.*'forget'"),
        ({"forget_s": -1.0}, "forget_s must be finite and >= 0"),
        ({"blend": 1.5}, r"blend must be in \[0, 1\]"),
        ({"settled_blend": 2.0}, r"settled_blend must be in \[0, 1\]"),
        ({"side_by_side_within_deg": 135.0}, "side_by_side_within_deg must be below 135"),
        ({"match_gate": None}, "match_gate must be a number"),
        ({"member_forget_s": "30"}, "member_forget_s must be a number"),
        ({"obstacle_memory_s": float("nan")}, "obstacle_memory_s must be finite"),
    ],
)
def test_bad_wrapper_options_are_named(options, message):
    from perception.wrapper import check_options

    with pytest.raises(ValueError, match=message):
        check_options(options)
    assert check_options(
        {"member_out_of_view_s": None, "forget_s": 2, "blend": np.float32(0.5)}
    ) == {
        "member_out_of_view_s": None,
        "forget_s": 2.0,
        "blend": 0.5,
    }


def _center_moves_on_the_spot(**options):
    """How far the smoothed o-space centre moves in one frame toward a fresh estimate 0.3 m
    away, with the robot on its spot and both members of a pair seen in that frame."""
    from perception.wrapper import CONFIRM_SEEN, Track

    pair = {"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}}
    env = make(pair, **options)
    env.reset(seed=0)
    # An L-shaped pair 2 m ahead; the centre closes their square, 0.6 m further on.
    env.tracks = [
        Track(np.array([2.0, 0.6]), -np.pi / 4, 0.9, env.time_s, seen=CONFIRM_SEEN + 5),
        Track(np.array([2.0, -0.6]), np.pi / 4, 0.9, env.time_s, seen=CONFIRM_SEEN + 5),
    ]
    fresh = env._target_group()
    assert fresh is not None
    old = fresh["center"] + np.array([0.0, 0.3])
    env.target_center, env.target_members = old.copy(), {0, 1}
    env.spot = env._pose_xy.copy()  # on the spot
    group = env._target_group()
    assert group is not None
    return float(np.hypot(*(group["center"] - old)))


def test_estimates_keep_settling_on_the_spot_while_the_group_is_in_view():
    # Frozen on the spot, an L-shaped pair's centre kept the 0.2 m error it had when the robot
    # came close, though both members were tracked to 5 cm (seed 5128).
    from perception.wrapper import CENTER_BLEND

    assert _center_moves_on_the_spot() == pytest.approx(0.3 * CENTER_BLEND * 0.3, abs=1e-6)
    # As PPO policy files up to version 5 were trained behind: frozen.
    assert _center_moves_on_the_spot(settled_blend=0.0) == pytest.approx(0.0, abs=1e-9)


def _parallel_pair_after_losing_it(**options):
    """The target group ``_target_group`` reports for a side-by-side pair that looks parallel
    from close by (the detector groups no one), after it was found."""
    from perception.wrapper import CONFIRM_SEEN, Track

    pair = {"scene": {"outliers": [0, 0], "clutter": [0, 0], "formations": ["L-shaped"]}}
    env = make(pair, **options)
    env.reset(seed=0)
    env.tracks = [
        Track(np.array([1.6, 0.55]), np.pi, 0.9, env.time_s, seen=CONFIRM_SEEN + 5),
        Track(np.array([1.6, -0.55]), np.pi, 0.9, env.time_s, seen=CONFIRM_SEEN + 5),
    ]
    env.target_center, env.target_members = np.array([1.0, 0.0]), {0, 1}
    return env._target_group()


def test_a_target_the_detector_loses_is_kept_while_its_members_are_tracked():
    # Lost on its spot for 10 s, the robot's search walked into the pair (seed 5103).
    group = _parallel_pair_after_losing_it()
    assert group is not None and sorted(group["members"]) == [0, 1]
    # Side by side: the shared space in front of them (toward the robot), square to their line.
    assert group["center"][0] < 1.6 and abs(group["center"][1]) < 0.05
    # As PPO policy files up to version 5 were trained behind: lost with the detector.
    assert _parallel_pair_after_losing_it(target_hold_s=0.0) is None
