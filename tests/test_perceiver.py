"""The Perceiver, ground projection and the learned orientation: defined outputs always."""

import numpy as np
import pytest

from fjoin_env.env import JoinEnv
from fjoin_env.frames import CameraIntrinsics
from fjoin_env.geometry import world_to_robot
from perception.ground import CameraMount, GroundProjector
from perception.keypoints import Detections, Pose
from perception.perceiver import Perceiver

INTRINSICS = CameraIntrinsics(fx=460.0, fy=460.0, cx=320.0, cy=240.0, width=640, height=480)


def test_a_pixel_on_the_floor_projects_where_its_ray_meets_it():
    proj = GroundProjector(INTRINSICS, CameraMount(height=1.2, pitch=0.0))
    # A floor point 3 m ahead and 1 m to the left: camera x = -1 (right is -y), y = 1.2 down.
    u = INTRINSICS.cx + INTRINSICS.fx * (-1.0) / 3.0
    v = INTRINSICS.cy + INTRINSICS.fy * 1.2 / 3.0
    hit = proj.on_plane(np.array([[u, v]]), 0.0)[0]
    np.testing.assert_allclose(hit, [3.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(
        proj.with_depth(np.array([[u, v]]), np.array([3.0]))[0], [3.0, 1.0, 0.0], atol=1e-9
    )


def test_rays_follow_new_intrinsics():
    # The projector keeps the principal point and focal lengths as arrays: a new camera set
    # on it replaces them too.
    proj = GroundProjector(INTRINSICS, CameraMount(pitch=0.1))
    uv = np.array([[100.0, 400.0], [320.0, 240.0], [600.0, 30.0]])
    wider = CameraIntrinsics(fx=300.0, fy=310.0, cx=330.0, cy=250.0, width=640, height=480)
    proj.intrinsics = wider
    fresh = GroundProjector(wider, CameraMount(pitch=0.1))
    np.testing.assert_array_equal(proj.rays(uv), fresh.rays(uv))
    cam = np.column_stack([(uv[:, 0] - 330.0) / 300.0, (uv[:, 1] - 250.0) / 310.0, np.ones(3)])
    np.testing.assert_array_equal(proj.rays(uv), cam @ proj.rot)


def test_a_pixel_above_the_horizon_never_meets_the_floor():
    proj = GroundProjector(INTRINSICS, CameraMount())
    assert np.isnan(proj.on_plane(np.array([[320.0, 10.0]]), 0.0)).all()


def empty_detections(poses=()):
    return Detections(list(poses), (640, 480))


@pytest.mark.parametrize("n", [0, 1])
def test_zero_or_one_person_gives_no_group(n):
    perceiver = Perceiver(INTRINSICS, models={})
    kp = np.zeros((17, 3))
    kp[:, 0], kp[:, 1], kp[:, 2] = 320.0, np.linspace(150, 400, 17), 0.9
    estimate = perceiver.from_detections(empty_detections([Pose(kp, 0.9)] * n))
    assert estimate.groups == [] and estimate.target is None and estimate.target_group is None
    assert len(estimate.people) == n


def test_nan_keypoints_are_survived():
    perceiver = Perceiver(INTRINSICS, models={})
    kp = np.full((17, 3), np.nan)
    estimate = perceiver.from_detections(empty_detections([Pose(kp, 0.0), Pose(kp, 0.0)]))
    assert estimate.people == [] and estimate.target is None


def test_depth_of_the_wrong_shape_is_rejected():
    with pytest.raises(ValueError, match="depth"):
        Perceiver(INTRINSICS, models={}).from_detections(empty_detections(), np.zeros((10, 10)))


def test_unknown_options_are_rejected():
    with pytest.raises(ValueError, match="grouping"):
        Perceiver(INTRINSICS, grouping="kmeans", models={})
    with pytest.raises(ValueError, match="target"):
        Perceiver(INTRINSICS, target="biggest", models={})
    with pytest.raises(ValueError, match="CRF"):
        Perceiver(INTRINSICS, grouping="crf", models={})


def rendered(seed, **scene):
    env = JoinEnv(
        observation="ego", config={"scene": {"outliers": [0, 0], "clutter": [0, 0], **scene}}
    )
    _, info = env.reset(seed=seed)
    return env, info["ego_frame"]


def test_a_rendered_group_is_found_near_its_true_centre():
    found = 0
    for seed in range(6):
        env, frame = rendered(seed, formations=["face-to-face", "triangle", "circle"])
        perceiver = Perceiver(
            frame.intrinsics, CameraMount.from_camera_config(env.config["camera"])
        )
        estimate = perceiver.perceive(frame, np.random.default_rng(seed))
        if estimate.target is None:
            continue
        x, y, yaw = env.pose
        true_center = world_to_robot(env.scene.target.center, np.array([x, y]), yaw)
        if np.hypot(*(estimate.target_group.center - true_center)) < 0.5:
            found += 1
        g = estimate.target_group
        assert g.spots.shape[1] == 3 and 0.0 <= g.confidence <= 1.0
        assert g.view_bin in (-90, -60, -30, 0, 30, 60, 90)
    assert found >= 4


def test_same_frame_same_estimate():
    env, frame = rendered(3)
    perceiver = Perceiver(frame.intrinsics, CameraMount.from_camera_config(env.config["camera"]))
    a = perceiver.perceive(frame, np.random.default_rng(1))
    b = perceiver.perceive(frame, np.random.default_rng(1))
    assert [p.position.tolist() for p in a.people] == [p.position.tolist() for p in b.people]
    assert a.target == b.target


def test_positions_at_once_are_the_pose_by_pose_ones():
    env, frame = rendered(2, formations=["triangle"])
    perceiver = Perceiver(frame.intrinsics, CameraMount.from_camera_config(env.config["camera"]))
    assert perceiver.projector.orientation is not None  # the shipped regressor
    poses = perceiver.detector.detect(frame, np.random.default_rng(0)).poses
    assert len(poses) >= 2
    for depth in (frame.depth, None):
        batch = perceiver.projector.estimate_all(poses, depth)
        one = [perceiver.projector.estimate(p, depth, learned=False, facing=False) for p in poses]
        one = [e for e in one if e]
        assert [e.source for e in batch] == [e.source for e in one]
        for a, b in zip(batch, one, strict=True):
            np.testing.assert_array_equal(a.position, b.position)
            assert a.confidence == b.confidence and a.view_yaw is not None


def test_the_cascade_is_the_formation_then_angle_classifiers():
    from perception.features import Group, with_formations
    from perception.perceiver import svm_route

    env, frame = rendered(2, formations=["triangle"])
    perceiver = Perceiver(frame.intrinsics, CameraMount.from_camera_config(env.config["camera"]))
    assert svm_route(perceiver.models) == "cascade"  # the shipped models share one encoding
    assert svm_route({"joint": perceiver.models["joint"]}) == "joint" and svm_route({}) is None
    poses = perceiver.detector.detect(frame, np.random.default_rng(0)).poses
    people = perceiver.projector.estimate_all(poses, frame.depth)
    assert len(people) >= 2
    size = (frame.intrinsics.width, frame.intrinsics.height)
    for members in (people[:2], people[-2:], people[:3]):
        kind, view = perceiver._classify(members, size)
        group = Group(np.stack([p.pose.keypoints for p in members]), size)
        assert kind == perceiver.models["formation"].predict([group])[0]
        assert view == perceiver.models["angle"].predict(with_formations([group], [kind]))[0]


def test_frames_of_another_size_are_classified_by_geometry_not_the_svms():
    # The SVMs' encoding reads keypoints through a ground regressor trained on the simulated
    # 640 x 480 camera; a camera of another size must not be fed to it as if it were that one.
    env, frame = rendered(2, formations=["triangle"])
    mount = CameraMount.from_camera_config(env.config["camera"])
    poses = Perceiver(frame.intrinsics, mount).detector.detect(frame, np.random.default_rng(0))
    i = frame.intrinsics
    big = CameraIntrinsics(2 * i.fx, 2 * i.fy, 2 * i.cx, 2 * i.cy, 2 * i.width, 2 * i.height)
    scaled = [Pose(p.keypoints * [2.0, 2.0, 1.0], p.score) for p in poses.poses]
    at_size = Perceiver(frame.intrinsics, mount).from_detections(poses)
    at_double = Perceiver(big, mount).from_detections(Detections(scaled, (1280, 960)))
    assert at_size.groups and at_double.groups
    assert at_size.target_group.methods["formation"] == "svm"
    assert at_double.target_group.methods["formation"] == "geometry"
    assert at_double.target_group.view_bin in (-90, -60, -30, 0, 30, 60, 90)
