"""The paper's feature encoding: confidence labels, normalisation, layout, sklearn contract."""

from __future__ import annotations

import numpy as np
import pytest
from _poses import formation_poses, person_pose
from sklearn.base import clone
from sklearn.utils.validation import check_is_fitted

from perception.features import (
    CONFIDENCE_LABELS,
    Group,
    PoseFeatures,
    as_group,
    confidence_label,
    normalise_group,
    pose_descriptors,
    with_formations,
)
from perception.keypoints import Detections, Pose


def test_confidence_labels_follow_the_paper_bins() -> None:
    scores = np.array([0.0, 0.2499, 0.25, 0.49, 0.5, 0.7499, 0.75, 1.0, np.nan])
    assert confidence_label(scores).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 0]
    assert CONFIDENCE_LABELS == ("low", "medium", "high", "very_high")


def test_paper_layout_and_names() -> None:
    triangle = formation_poses("triangle")
    enc = PoseFeatures().fit([triangle])
    out = enc.transform([triangle, formation_poses("face-to-face")])
    # 3 slots x (present + 17 x (x, y) + 17 x 4 one-hot labels)
    assert out.shape == (2, 3 * (1 + 34 + 68))
    names = enc.get_feature_names_out()
    assert len(names) == out.shape[1] and names[0] == "p0_present"
    # each present keypoint has exactly one label set
    labels = out[0, 35:103].reshape(17, 4)
    assert np.all(labels.sum(axis=1) == 1.0)
    # the face-to-face pair leaves the third slot empty
    third = slice(2 * 103, 3 * 103)
    assert out[1, third].sum() == 0.0 and out[0, 2 * 103] == 1.0


def test_encoding_is_invariant_to_image_position_and_distance() -> None:
    kp = formation_poses("L-shaped")
    moved = kp.copy()
    moved[:, :, :2] = moved[:, :, :2] * 1.7 + np.array([40.0, -25.0])
    enc = PoseFeatures().fit([kp])
    np.testing.assert_allclose(enc.transform([kp]), enc.transform([moved]), atol=1e-9)


def test_normalised_coordinates_span_the_group_box() -> None:
    kp = formation_poses("side-by-side")
    xy = normalise_group(kp, (640, 480))
    good = kp[:, :, 2] >= 0.25
    assert xy[..., 1][good].min() == pytest.approx(-0.5) and xy[..., 1][
        good
    ].max() == pytest.approx(0.5)
    assert abs(xy[..., 0][good].min() + xy[..., 0][good].max()) < 1e-9  # centred


def test_more_people_than_slots_keeps_the_best_seen_left_to_right() -> None:
    rng = np.random.default_rng(3)
    poses = [person_pose(3.0, y, 180.0, rng=rng) for y in (1.0, 0.3, -0.4, -1.1)]
    poses[1][:, 2] = 0.1  # badly seen: dropped
    g = as_group(np.stack(poses))
    enc = PoseFeatures(max_people=3).fit([g])
    out = enc.transform([g])
    expected = (
        PoseFeatures(max_people=3).fit([g]).transform([np.stack([poses[0], poses[2], poses[3]])])
    )
    np.testing.assert_allclose(out, expected)


def test_nan_keypoints_give_finite_features() -> None:
    kp = formation_poses("triangle")
    kp[0, :5] = np.nan
    kp[2, :, 2] = np.nan
    for encoding in ("paper", "extended"):
        out = PoseFeatures(encoding=encoding).fit([kp]).transform([kp])
        assert np.isfinite(out).all()


def test_empty_group_encodes_to_zeros() -> None:
    empty = Group(np.zeros((0, 17, 3)))
    out = PoseFeatures().fit([empty]).transform([empty])
    assert out.shape == (1, 309) and not out.any()


def test_ordinal_and_extended_variants() -> None:
    kp = formation_poses("triangle")
    ordinal = PoseFeatures(label_encoding="ordinal").fit([kp]).transform([kp])
    assert ordinal.shape == (1, 3 * (1 + 34 + 17))
    assert set(np.unique(ordinal[0, 35:52])) <= {0.0, 1 / 3, 2 / 3, 1.0}
    ext = PoseFeatures(encoding="extended").fit([kp])
    assert ext.transform([kp]).shape == (1, 3 * (103 + 9) + 2)


def test_descriptors_tell_front_from_back_and_profile() -> None:
    front = pose_descriptors(person_pose(3.0, 0.0, 180.0))
    back = pose_descriptors(person_pose(3.0, 0.0, 0.0))
    right = pose_descriptors(person_pose(3.0, 0.0, -90.0, rng=np.random.default_rng(1)))
    assert front[0] > 0.1 and back[3] < 0.3 < front[3]
    assert right[2] > 0.0  # facing the image's right: the nose is right of the shoulders


def test_formation_feature_one_hot_and_errors() -> None:
    kp = formation_poses("face-to-face")
    enc = PoseFeatures(formation_feature=True).fit([as_group(kp, formation="L-shaped")])
    row = enc.transform(with_formations([kp], ["L-shaped"]))[0]
    assert row[-4:].tolist() == [0.0, 0.0, 1.0, 0.0]
    with pytest.raises(ValueError, match="needs each group's formation"):
        enc.transform([kp])
    with pytest.raises(ValueError, match="unknown formation"):
        enc.transform(with_formations([kp], ["circle"]))


def test_detections_and_arrays_encode_the_same() -> None:
    kp = formation_poses("triangle")
    det = Detections([Pose(p, 0.9) for p in kp[::-1]], (640, 480))
    enc = PoseFeatures().fit([kp])
    np.testing.assert_allclose(enc.transform([det]), enc.transform([kp[::-1]]))


def test_sklearn_contract_and_bad_parameters() -> None:
    enc = PoseFeatures(encoding="extended", max_people=2)
    assert clone(enc).get_params() == enc.get_params()
    with pytest.raises(Exception, match="not fitted"):
        enc.transform([formation_poses("triangle")])
    enc.fit([formation_poses("triangle")])
    check_is_fitted(enc)
    for bad in ({"encoding": "fancy"}, {"label_encoding": "bits"}, {"max_people": 0}):
        with pytest.raises(ValueError):
            PoseFeatures(**bad).fit([formation_poses("triangle")])
    with pytest.raises(TypeError, match="a group is"):
        PoseFeatures().fit(["not poses"])
    with pytest.raises(ValueError, match=r"\(n, 17, 3\)"):
        PoseFeatures().fit([np.zeros((2, 5, 3))])


# -- geometry -------------------------------------------------------------------------------
SYNTHETIC_CAMERA = None


def _synthetic_camera():
    from _poses import CAM_HEIGHT, FX, IMAGE

    from perception.features import GroundCamera

    hfov = float(np.degrees(2 * np.arctan(IMAGE[0] / 2 / FX)))
    return GroundCamera(hfov_deg=hfov, height=CAM_HEIGHT, pitch_deg=0.0)


def test_ground_estimate_from_the_ground_plane() -> None:
    from _poses import oriented_poses

    from perception.features import estimate_ground

    poses, ground, _ = oriented_poses(40, np.random.default_rng(5))
    est = estimate_ground(poses, (640, 480), _synthetic_camera())
    dist = np.hypot(*(est - ground).T) / np.hypot(*ground.T)
    assert np.median(dist) < 0.05, np.median(dist)
    assert np.all(np.isnan(estimate_ground(np.zeros((1, 17, 3)), (640, 480))))
    assert estimate_ground(np.zeros((0, 17, 3)), (640, 480)).shape == (0, 2)


@pytest.fixture(scope="module")
def orientation():
    from _poses import oriented_poses
    from sklearn.frozen import FrozenEstimator

    from perception.features import OrientationRegressor, view_relative_yaw

    poses, ground, yaw = oriented_poses(600, np.random.default_rng(9))
    reg = OrientationRegressor(hidden=(32,), max_iter=300).fit(
        poses, view_relative_yaw(yaw, ground)
    )
    return FrozenEstimator(reg)


def test_orientation_regressor_learns_view_relative_yaw(orientation) -> None:
    from _poses import oriented_poses

    from perception.features import view_relative_yaw

    poses, ground, yaw = oriented_poses(100, np.random.default_rng(10))
    err = np.degrees(
        np.abs(np.angle(np.exp(1j * (orientation.predict(poses) - view_relative_yaw(yaw, ground)))))
    )
    assert np.median(err) < 20.0, np.median(err)
    robot = orientation.estimator.predict_yaw(poses, ground)
    err = np.degrees(np.abs(np.angle(np.exp(1j * (robot - yaw)))))
    assert np.median(err) < 20.0
    assert orientation.predict(np.zeros((0, 17, 3))).shape == (0,)
    weights = orientation.estimator.mlp_.coefs_ + orientation.estimator.mlp_.intercepts_
    assert all(w.dtype == np.float64 and np.array_equal(w, w.astype(np.float32)) for w in weights)
    # the direct forward pass is scikit-learn's own prediction, averaged with the twin's
    reg = orientation.estimator
    from perception.features import mirror_pose_encoding, single_pose_encoding

    Z = single_pose_encoding(poses)
    cs = reg.mlp_.predict(reg.scaler_.transform(Z))
    twin = reg.mlp_.predict(reg.scaler_.transform(mirror_pose_encoding(Z)))
    np.testing.assert_allclose(
        orientation.predict(poses),
        np.arctan2(cs[:, 1] - twin[:, 1], cs[:, 0] + twin[:, 0]),
        atol=1e-9,
    )


def test_a_mirrored_pose_is_encoded_and_turned_as_its_twin(orientation) -> None:
    from _poses import oriented_poses

    from perception.features import mirror_keypoints, mirror_pose_encoding, single_pose_encoding

    poses, _, _ = oriented_poses(60, np.random.default_rng(11))
    twins = np.stack([mirror_keypoints(k[None], (640, 480))[0] for k in poses])
    np.testing.assert_allclose(
        mirror_pose_encoding(single_pose_encoding(poses)), single_pose_encoding(twins), atol=1e-12
    )
    turned = orientation.predict(twins) + orientation.predict(poses)
    np.testing.assert_allclose(np.angle(np.exp(1j * turned)), 0.0, atol=1e-9)


def test_geometric_encoding(orientation) -> None:
    kp = formation_poses("triangle")
    with pytest.raises(ValueError, match="needs orientation"):
        PoseFeatures(encoding="geometric").fit([kp])
    enc = PoseFeatures(encoding="geometric", orientation=orientation).fit([kp])
    out = enc.transform([kp, formation_poses("face-to-face"), Group(np.zeros((0, 17, 3)))])
    assert out.shape == (3, 3 * (1 + 9 + 7) + 2 + 9) and np.isfinite(out).all()
    names = list(enc.get_feature_names_out())
    assert "p0_yaw_cos" in names and "pair01_cos" in names and "p0_k0_x" not in names
    # face-to-face: the two members face each other, their yaws differ by about half a turn
    assert out[1, names.index("pair01_cos")] < -0.5
    twin = clone(enc).fit([kp])  # the frozen regressor survives clone
    np.testing.assert_allclose(twin.transform([kp]), enc.transform([kp]))


def test_batched_pose_functions_match_the_single_pose_ones() -> None:
    from perception.features import group_box, pose_boxes, pose_descriptors_batch

    rng = np.random.default_rng(4)
    poses = np.stack([person_pose(3.0, y, a, rng=rng) for y, a in ((0.5, 180), (-0.4, 90))])
    dim = poses.copy()
    dim[0, :, 2] = 0.1  # nothing at medium or better: the box falls back to scored keypoints
    dim[1, :5] = np.nan
    for kp in (poses, dim):
        np.testing.assert_array_equal(
            pose_descriptors_batch(kp), np.stack([pose_descriptors(p) for p in kp])
        )
        np.testing.assert_array_equal(pose_boxes(kp), np.stack([group_box(p) for p in kp]))


@pytest.mark.parametrize("encoding", ["extended", "geometric", "geometric_view", "geometric_ring"])
def test_known_view_yaws_and_encodings_give_the_same_features(orientation, encoding) -> None:
    from perception.features import pose_boxes, single_pose_encoding, single_pose_encoding_and_boxes

    kp = np.concatenate([formation_poses("L-shaped"), formation_poses("triangle")])
    kp[1, :4] = np.nan  # a pose to clean
    kp[4, :, 2] = 0.1  # a dim pose: its box falls back to the scored keypoints
    enc = PoseFeatures(encoding=encoding, orientation=orientation, max_people=3).fit([kp])
    view_yaw, (pose_encoding, boxes) = orientation.predict(kp), single_pose_encoding_and_boxes(kp)
    np.testing.assert_array_equal(pose_encoding, single_pose_encoding(kp))
    np.testing.assert_array_equal(boxes, pose_boxes(kp))
    cached = Group(kp, view_yaw=view_yaw, pose_encoding=pose_encoding, pose_boxes=boxes)
    # The same to rounding: a batch of poses and one group's poses may round differently
    # (1e-15 apart on a machine set up on 2026-12-22; bit-equal on the one before).
    same = {"rtol": 0.0, "atol": 1e-12}
    np.testing.assert_allclose(enc.transform([cached]), enc.transform([Group(kp)]), **same)
    two = [cached, Group(kp[:3], pose_encoding=pose_encoding[:3], pose_boxes=boxes[:3])]
    np.testing.assert_allclose(
        enc.transform(two), enc.transform([Group(kp), Group(kp[:3])]), **same
    )
    with pytest.raises(ValueError, match="view yaws"):
        Group(kp, view_yaw=view_yaw[:1])
    with pytest.raises(ValueError, match="pose_encoding"):
        Group(kp, pose_encoding=pose_encoding[:, :5])
    with pytest.raises(ValueError, match="pose_boxes"):
        Group(kp, pose_boxes=boxes[:2])
    # with_formations keeps them
    kept = with_formations([cached], ["L-shaped"])[0]
    assert kept.view_yaw is not None and kept.pose_encoding is not None
    assert kept.pose_boxes is not None


def test_mirror_flips_the_image_and_swaps_left_and_right() -> None:
    from perception.features import mirror_group, mirror_keypoints

    kp = formation_poses("L-shaped")
    flipped = mirror_keypoints(kp, (640, 480))
    assert flipped.shape == kp.shape
    # the rightmost person becomes the leftmost, their left eye where their right eye was
    np.testing.assert_allclose(flipped[0, 1, 0], 640.0 - kp[-1, 2, 0])
    np.testing.assert_allclose(flipped[0, 1, 1:], kp[-1, 2, 1:])
    np.testing.assert_allclose(mirror_keypoints(flipped, (640, 480)), kp)  # an involution
    g = mirror_group(Group(kp, formation="L-shaped", view_yaw=np.array([0.3, -0.5])))
    assert g.formation == "L-shaped" and g.view_yaw.tolist() == [0.5, -0.3]
    # the descriptors see the other side: a signed shoulder width keeps its sign (a front
    # stays a front), the nose's side of the shoulders changes
    d, m = pose_descriptors(kp[0]), pose_descriptors(flipped[-1])
    assert d[0] == pytest.approx(m[0]) and d[2] == pytest.approx(-m[2])


def test_group_view_reads_the_viewing_angle() -> None:
    from perception.features import group_view

    # two people side by side 3 m ahead, both facing the camera: the camera is where they
    # look, rel = 0; turned away, rel = pi
    ground = np.array([[3.0, 0.5], [3.0, -0.5]])
    toward = group_view(ground, np.array([np.pi, np.pi]))
    away = group_view(ground, np.array([0.0, 0.0]))
    assert toward[0] == pytest.approx(1.0) and toward[2] == pytest.approx(0.0)
    assert away[0] == pytest.approx(-1.0) and away[2] == pytest.approx(1.0)
    assert toward[3] == pytest.approx(1.0) and toward[6] == pytest.approx(1.0)
    assert toward[7] == pytest.approx(3.0)
    # facing each other: the mean facing cancels
    assert group_view(ground, np.array([-np.pi / 2, np.pi / 2]))[3] == pytest.approx(0.0)


def _old_group_view(ground: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    # group_view as numpy computed it before it moved to Python floats (the reference).
    n = len(ground)
    centre = ground.sum(axis=0) / n
    to_camera = np.arctan2(-centre[1], -centre[0])
    cos_sum, sin_sum = np.cos(yaw).sum(), np.sin(yaw).sum()
    rel = np.angle(np.exp(1j * (to_camera - np.arctan2(sin_sum, cos_sum))))
    line2, span = 0.0, 0.0
    if n >= 2:
        apart = ground[:, None, :] - ground[None, :, :]
        i, j = divmod(int(np.argmax((apart * apart).sum(axis=2))), n)
        v = apart[i, j]
        line2 = 2.0 * (to_camera - np.arctan2(v[1], v[0]))
        span = float(np.hypot(v[0], v[1]))
    cos_sin = [np.cos(rel), np.sin(rel), abs(rel) / np.pi, np.hypot(cos_sum, sin_sum) / n]
    return np.array([*cos_sin, np.cos(line2), np.sin(line2), span, np.hypot(*centre)])


def test_group_view_in_python_floats_matches_numpy() -> None:
    from perception.features import group_view

    rng = np.random.default_rng(8)
    for _ in range(300):
        n = int(rng.integers(1, 4))
        ground = rng.normal(size=(n, 2)) * 0.7 + [rng.uniform(1.0, 6.0), rng.uniform(-2.0, 2.0)]
        yaw = rng.uniform(-np.pi, np.pi, n)
        want = _old_group_view(ground, yaw)
        np.testing.assert_allclose(group_view(ground, yaw), want, atol=1e-12)


def _facing(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    return np.arctan2(centre[1] - points[:, 1], centre[0] - points[:, 0])


def test_group_ring_finds_where_a_hidden_member_would_stand() -> None:
    from perception.features import _RING_NAMES, RING_CANDIDATES, group_ring

    half_fov = np.radians(34.5)
    names = list(_RING_NAMES)
    sep = [names.index(f"hidden{k}_sep") for k in range(len(RING_CANDIDATES))]
    centre = np.array([4.0, 0.0])
    # an L-shaped pair, 0.75 m from its centre, whose open side faces the camera: the places
    # in it are in plain view (nothing nearer hides them)
    at = np.radians([135.0, 225.0]) + np.pi
    pair = centre + 0.75 * np.stack([np.cos(at), np.sin(at)], axis=1)
    open_to_camera = group_ring(pair, _facing(pair, centre), half_fov)
    assert open_to_camera.shape == (len(names),)
    assert min(open_to_camera[sep]) > 0.5
    # the open side's middle points at the camera: the bearing against it is 0
    assert open_to_camera[names.index("open_cos")] == pytest.approx(1.0, abs=1e-6)
    assert open_to_camera[names.index("open_fraction")] == pytest.approx(0.75, abs=1e-6)
    # two of a triangle, the third straight behind the nearer one: the open side's middle
    # lies behind it, within a few centimetres of its line of sight
    at = np.radians([180.0, 70.0])
    two = centre + 0.75 * np.stack([np.cos(at), np.sin(at)], axis=1)
    hidden = group_ring(two, _facing(two, centre), half_fov)
    assert min(hidden[sep]) < 0.3
    # the ring's radius and the centre come out of the facings
    assert hidden[names.index("ring_radius")] == pytest.approx(0.75, abs=1e-6)
    # three members: the circle through them; a member far to the side is out of view
    at = np.radians([70.0, 180.0, -70.0])
    three = np.array([2.0, 3.0]) + 0.8 * np.stack([np.cos(at), np.sin(at)], axis=1)
    out = group_ring(three, _facing(three, np.array([2.0, 3.0])) + 0.1, half_fov)
    assert out[names.index("ring_radius")] == pytest.approx(0.8, abs=1e-6)
    assert max(out[[names.index(f"hidden{k}_outside") for k in range(3)]]) > 0.0
    # one member, and none
    assert np.isfinite(group_ring(pair[:1], np.array([0.0]), half_fov)).all()
    assert np.array_equal(group_ring(np.zeros((0, 2)), np.zeros(0), half_fov), np.zeros(len(names)))


def test_group_ring_is_mirror_symmetric() -> None:
    from perception.features import _RING_NAMES, group_ring

    # mirrored left to right (y -> -y, yaw -> -yaw): every cue keeps its value but the sines
    sines = [k for k, name in enumerate(_RING_NAMES) if name.endswith("_sin")]
    rng = np.random.default_rng(3)
    for n in (1, 2, 3):
        ground = rng.normal(size=(n, 2)) * 0.6 + [3.0, 0.4]
        yaw = rng.uniform(-np.pi, np.pi, n)
        a = group_ring(ground, yaw, 0.6)
        b = group_ring(ground * [1.0, -1.0], -yaw, 0.6)
        flip = np.ones(len(a))
        flip[sines] = -1.0
        np.testing.assert_allclose(b, a * flip, atol=1e-9)


def test_ring_encoding_extends_the_view_encoding(orientation) -> None:
    kp = np.concatenate([formation_poses("L-shaped"), formation_poses("triangle")])
    groups = [Group(kp[:2]), Group(kp[2:]), Group(kp[:1]), Group(kp[:0])]
    view = PoseFeatures(encoding="geometric_view", orientation=orientation).fit(groups)
    ring = PoseFeatures(encoding="geometric_ring", orientation=orientation).fit(groups)
    a, b = view.transform(groups), ring.transform(groups)
    assert b.shape == (4, a.shape[1] + 16) and len(ring.get_feature_names_out()) == b.shape[1]
    np.testing.assert_array_equal(b[:, : a.shape[1]], a)
    assert np.isfinite(b).all() and not b[3].any()  # an empty group: all zero
    # the angle classifier's input: the formation one-hot last
    angle = PoseFeatures(encoding="geometric_ring", orientation=orientation, formation_feature=True)
    rows = angle.fit(groups[:1]).transform(with_formations(groups[:2], ["L-shaped", "triangle"]))
    # to the last bit or two: a group's row can round differently in a batch of other size
    np.testing.assert_allclose(rows[:, :-4], b[:2], rtol=0.0, atol=1e-12)


def test_ground_regressor_learns_positions(orientation) -> None:
    from _poses import oriented_poses
    from sklearn.frozen import FrozenEstimator

    from perception.features import GroundRegressor, pose_geometry

    poses, ground, _ = oriented_poses(500, np.random.default_rng(6))
    reg = GroundRegressor(hidden=(32,), max_iter=200, camera=_synthetic_camera()).fit(poses, ground)
    test, truth, _ = oriented_poses(100, np.random.default_rng(7))
    err = np.hypot(*(reg.predict(test) - truth).T) / np.hypot(*truth.T)
    assert np.median(err) < 0.1, np.median(err)
    assert np.isnan(reg.predict(np.zeros((1, 17, 3)))).all()
    assert reg.predict(np.zeros((0, 17, 3))).shape == (0, 2)
    with pytest.raises(ValueError, match="trained on"):
        reg.predict(test, (320, 240))
    with pytest.raises(ValueError, match="ground positions"):
        GroundRegressor().fit(poses, ground[:5])
    from perception.features import single_pose_encoding

    np.testing.assert_array_equal(
        reg.predict(test, pose_encoding=single_pose_encoding(test)), reg.predict(test)
    )
    # pose_geometry takes it in place of the ground plane
    frozen = FrozenEstimator(reg)
    xy, _ = pose_geometry(test, (640, 480), orientation, ground_model=frozen)
    np.testing.assert_allclose(xy, reg.predict(test))


def test_descriptors_of_a_batch_are_each_poses_own() -> None:
    # A batch with a barely seen pose takes the fallback branch for everyone; poses alone
    # (all well seen) take the short one: the same numbers either way.
    from perception.features import pose_descriptors_batch

    rng = np.random.default_rng(4)
    poses = [person_pose(2.0 + k, 0.3 * k, 150.0 + 20 * k, rng=rng) for k in range(4)]
    faint = poses[0].copy()
    faint[:, 2] = 0.1
    faint[3, 2] = 0.6  # one confident keypoint: fewer than two, so every scored one is used
    batch = np.stack(poses + [faint])
    together = pose_descriptors_batch(batch)
    alone = np.vstack([pose_descriptors_batch(kp[None]) for kp in batch])
    np.testing.assert_array_equal(together, alone)
    assert together[-1, 6] != 0.0  # the faint pose still has an aspect from its scored points


def test_single_pose_encoding_labels_are_the_paper_bins_one_hot() -> None:
    # single_pose_encoding reads the labels in one searchsorted: the same one-hot rows as
    # confidence_label's integers, scores on the bin edges, outside 0..1 and NaN included.
    from perception.features import N_DESCRIPTORS, N_KEYPOINTS, single_pose_encoding

    rng = np.random.default_rng(6)
    kp = np.stack([person_pose(2.5, 0.2 * k, 40.0 * k, rng=rng) for k in range(6)])
    edges = np.array([0.0, 0.25, 0.5, 0.75, 1.0, -0.2, 1.3, np.nan])
    kp[:, :, 2] = rng.choice(np.concatenate([edges, rng.uniform(0, 1, 8)]), kp.shape[:2])
    scores = np.clip(np.nan_to_num(kp[:, :, 2], nan=0.0), 0.0, 1.0)  # as the encoding cleans
    want = np.eye(4)[confidence_label(scores)].reshape(len(kp), -1)
    onehot = single_pose_encoding(kp)[:, 2 * N_KEYPOINTS : -N_DESCRIPTORS]
    np.testing.assert_array_equal(onehot, want)
