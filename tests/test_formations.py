"""Geometry of every formation: o-space centre, joining spots, viewing-angle bins."""

import math

import numpy as np
import pytest

from fjoin_env import formations as F
from fjoin_env.geometry import angular_gaps, unit

ROBOT_RADIUS = 0.25


@pytest.mark.parametrize("kind", F.FORMATIONS)
@pytest.mark.parametrize("seed", range(5))
def test_spots_clear_of_intimate_space_and_in_the_widest_gap(kind, seed):
    rng = np.random.default_rng(seed)
    center = np.array([3.0, -1.0])
    join_yaw = rng.uniform(-math.pi, math.pi)
    pos, yaw = F.generate(kind, center, join_yaw, rng)
    truth = F.make_truth(kind, np.arange(len(pos)), pos, center, join_yaw, ROBOT_RADIUS)
    assert len(truth.spots) >= 1
    rel = pos - center
    start, width = angular_gaps(np.arctan2(rel[:, 1], rel[:, 0]))
    widest = width.max()
    for sx, sy, heading in truth.spots:
        d = np.hypot(pos[:, 0] - sx, pos[:, 1] - sy)
        assert d.min() - ROBOT_RADIUS >= F.INTIMATE_SPACE - 1e-9
        # The spot faces the o-space centre.
        to_c = math.atan2(center[1] - sy, center[0] - sx)
        assert abs(math.remainder(heading - to_c, 2 * math.pi)) < 1e-9
        # It lies in a gap at most the tolerance narrower than the widest.
        a = math.atan2(sy - center[1], sx - center[0]) % (2 * math.pi)
        k = np.argmax([(a - s) % (2 * math.pi) < w for s, w in zip(start, width)])
        assert width[k] >= widest - F.JOIN_GAP_TOLERANCE - 1e-9
        # About at the members' own spacing: not closer than the ring, not far beyond it.
        r = math.hypot(sx - center[0], sy - center[1])
        assert truth.radius - 1e-9 <= r <= truth.radius + 0.6


@pytest.mark.parametrize("kind", [k for k in F.FORMATIONS if k != "side-by-side"])
def test_members_face_the_ospace(kind):
    rng = np.random.default_rng(0)
    pos, yaw = F.generate(kind, np.zeros(2), 0.3, rng, jitter=False)
    for p, a in zip(pos, yaw):
        to_c = math.atan2(-p[1], -p[0])
        assert abs(math.remainder(a - to_c, 2 * math.pi)) < math.radians(25)


def test_side_by_side_members_face_forward_turned_slightly_inward():
    pos, yaw = F.generate("side-by-side", np.zeros(2), 0.5, np.random.default_rng(2), jitter=False)
    turned = [math.degrees(math.remainder(a - 0.5, 2 * math.pi)) for a in yaw]
    assert all(10 <= abs(t) <= 20 for t in turned)
    # Both turn toward the other: the one on the left (+y side of j) turns right.
    left = int(np.argmax(pos @ np.array([-math.sin(0.5), math.cos(0.5)])))
    assert turned[left] < 0 < turned[1 - left]


def test_preferred_spot_lies_along_the_joining_direction():
    rng = np.random.default_rng(1)
    for kind in ("side-by-side", "L-shaped", "triangle", "circle", "semicircle"):
        pos, _ = F.generate(kind, np.zeros(2), 1.0, rng, jitter=False)
        spots = F.joining_spots(pos, np.zeros(2))
        assert len(spots) == 1, kind
        assert abs(math.remainder(math.atan2(spots[0, 1], spots[0, 0]) - 1.0, 2 * math.pi)) < 1e-6


def test_face_to_face_has_two_spots():
    pos, _ = F.generate("face-to-face", np.zeros(2), 0.0, np.random.default_rng(0), jitter=False)
    spots = F.joining_spots(pos, np.zeros(2))
    assert len(spots) == 2
    assert sorted(np.round(np.degrees(np.arctan2(spots[:, 1], spots[:, 0])))) == [0.0, 180.0]


@pytest.mark.parametrize("kind", ["side-by-side", "L-shaped", "triangle", "circle"])
@pytest.mark.parametrize("angle", F.VIEW_BINS_DEG)
def test_viewing_angle_bins_for_cameras_at_known_angles(kind, angle):
    center, join_yaw = np.array([1.0, 2.0]), 0.7
    for distance in (2.0, 5.0):
        for mirror in (1, -1):
            # The paper's angle a is seen from d = a + 90 deg off the joining direction; the
            # mirrored half circle folds onto the same bin.
            camera = center + distance * unit(join_yaw + mirror * math.radians(angle + 90))
            assert F.viewing_angle(kind, center, join_yaw, camera) == pytest.approx(angle)
            assert F.viewing_bin(kind, F.viewing_angle(kind, center, join_yaw, camera)) == angle


def test_face_to_face_folds_by_a_half_turn():
    center, join_yaw = np.zeros(2), 0.0
    for angle in (-90, -60, -30, 0, 30, 60):
        camera = 3.0 * unit(math.radians(angle + 90))
        opposite = -camera
        a = F.viewing_angle("face-to-face", center, join_yaw, camera)
        b = F.viewing_angle("face-to-face", center, join_yaw, opposite)
        assert F.viewing_bin("face-to-face", a) == F.viewing_bin("face-to-face", b) == angle
    # Seen from the far perpendicular it is the same view as from the joining side.
    assert F.viewing_bin("face-to-face", 90.0) == -90


def test_zero_degrees_looks_along_the_members_line():
    rng = np.random.default_rng(3)
    for kind in ("face-to-face", "side-by-side"):
        pos, _ = F.generate(kind, np.zeros(2), 0.4, rng, jitter=False)
        line = pos[1] - pos[0]
        camera = pos[0] - 3.0 * line / np.linalg.norm(line)
        center = np.zeros(2) if kind == "face-to-face" else pos.mean(axis=0)
        # From the end of the line the two members are behind each other: angle near 0.
        a = F.viewing_angle(kind, center, 0.4, camera)
        assert abs(a) < 20


def test_unknown_formation_names_are_rejected():
    with pytest.raises(ValueError, match="unknown formation 'pentagon'"):
        F.generate("pentagon", np.zeros(2), 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown formation"):
        F.viewing_angle("square", np.zeros(2), 0.0, np.ones(2))


@pytest.mark.parametrize(
    "kind", ["face-to-face", "side-by-side", "L-shaped", "triangle", "circle", "semicircle"]
)
def test_recognise_names_generated_formations(kind):
    hits = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        pos, yaw = F.generate(kind, np.zeros(2), rng.uniform(-3, 3), rng)
        hits += F.recognise(pos, yaw, np.zeros(2)) == kind
    assert hits >= 18


def _reference_gaps(angles):
    # angular_gaps as first written (np.roll): the fast version must give the same bits.
    ordered = np.sort(np.mod(np.asarray(angles, dtype=float), 2 * math.pi))
    width = np.mod(np.roll(ordered, -1) - ordered, 2 * math.pi)
    return ordered, (np.array([2 * math.pi]) if ordered.size == 1 else width)


def _reference_spots(positions, center, robot_radius, tolerance):
    # joining_spots as first written, one numpy call after another (bitwise reference).
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    rel = positions - center
    ring = float(np.mean(np.hypot(rel[:, 0], rel[:, 1])))
    start, width = _reference_gaps(np.arctan2(rel[:, 1], rel[:, 0]))
    order = np.argsort(-width, kind="stable")
    clearance = robot_radius + F.INTIMATE_SPACE + F.SPOT_MARGIN
    spots = []
    for k in order:
        if width[k] < width[order[0]] - tolerance:
            break
        bisector = start[k] + width[k] / 2.0
        u = np.array([math.cos(bisector), math.sin(bisector)])
        radius = max(ring, 0.3)
        along = rel @ u
        across2 = np.sum(rel * rel, axis=1) - along**2
        inside = across2 < clearance**2
        if np.any(inside):
            reach = along[inside] + np.sqrt(clearance**2 - across2[inside])
            radius = max(radius, float(np.max(reach)))
        xy = center + radius * u
        spots.append([xy[0], xy[1], F.wrap_angle(bisector + math.pi)])
    return np.array(spots)


def _random_groups(n_groups, seed=0):
    rng = np.random.default_rng(seed)
    for trial in range(n_groups):
        if trial % 2:
            kind = F.FORMATIONS[trial % len(F.FORMATIONS)]
            pos, yaw = F.generate(kind, rng.normal(size=2) * 3, rng.uniform(-4, 4), rng)
        else:  # arbitrary arrangements, some with members on the same spot or direction
            n = int(rng.integers(1, 8))
            pos = np.round(rng.normal(size=(n, 2)), 1 if trial % 4 else 3)
            yaw = rng.uniform(-4, 4, n)
        center = pos.mean(axis=0) + rng.normal(size=2) * 0.2
        yield pos, yaw, center


def test_angular_gaps_match_the_rolled_reference_bitwise():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5, 8):
        for _ in range(50):
            angles = rng.uniform(-10, 10, n)
            for got, want in zip(angular_gaps(angles), _reference_gaps(angles), strict=True):
                assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("tolerance", [F.JOIN_GAP_TOLERANCE, math.pi, 0.0])
def test_joining_spots_match_the_reference_bitwise(tolerance):
    for pos, _, center in _random_groups(300):
        got = F.joining_spots(pos, center, robot_radius=0.3, tolerance=tolerance)
        want = _reference_spots(pos, center, 0.3, tolerance)
        assert got.shape == want.shape and got.tobytes() == want.tobytes()


def test_describe_group_is_the_three_calls_in_one():
    for pos, yaw, center in _random_groups(300, seed=1):
        spots, kind, radius = F.describe_group(pos, yaw, center, robot_radius=0.2)
        assert spots.tobytes() == F.joining_spots(pos, center, robot_radius=0.2).tobytes()
        assert kind == F.recognise(pos, yaw, center)
        assert radius == F.ring_radius(pos, center)
    with pytest.raises(ValueError, match="at least one member"):
        F.describe_group(np.zeros((0, 2)), np.zeros(0), np.zeros(2))
