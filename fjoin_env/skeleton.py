"""People as articulated 3D bodies: the 17 COCO keypoints and the segments the camera draws.

A parametric skeleton, scaled by the person's standing height ``H`` (1.50-1.95 m) and build
(the width factor of shoulders, hips and limbs), posed by their arm pose, head yaw (separate
from the body's), idle sway over time and, for walkers, a gait. Proportions follow the
usual anthropometric fractions of stature (shoulder 0.818 H, hip 0.52 H, knee 0.28 H; upper
arm 0.186 H, forearm 0.146 H, thigh 0.245 H, shin 0.24 H).

Frames: the world frame of :mod:`fjoin_env.geometry` (metres, z up). A body's local frame has
its origin on the floor between the feet, ``x`` along the body yaw (forward), ``y`` to the
person's left, ``z`` up; the head has its own yaw. COCO's "left" is the person's left.

Everything is batched over people (one numpy pass for ``K`` people) because the ego camera
poses everyone in view every frame; :func:`keypoints_3d` is the one-person view of it.

Points (``BodyGeometry.points``, ``(K, N_POINTS, 3)``): the 17 COCO keypoints in COCO order,
then the extra points used to draw the body (indices below). Segments (:data:`SEGMENTS`) are
capsules between two points with a radius; the torso is an elliptic cylinder between
``TORSO_TOP`` and ``TORSO_BOTTOM``; the head a sphere of radius ``head_radius`` at ``HEAD``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fjoin_env.body import ARM_POSES, Appearance

N_KEYPOINTS = 17
# Extra points after the 17 COCO keypoints.
HEAD = 17  # head (sphere) centre
NECK_BASE = 18
NECK_TOP = 19
TORSO_TOP = 20  # centre of the torso's top (just above the shoulder joints)
TORSO_BOTTOM = 21  # centre of the torso's bottom (just below the hip joints)
LEFT_HAND = 22  # finger tips
RIGHT_HAND = 23
LEFT_HEEL = 24
RIGHT_HEEL = 25
LEFT_TOE = 26
RIGHT_TOE = 27
MOUTH_LEFT = 28  # mouth corners, on the head sphere
MOUTH_RIGHT = 29
CUP_BOTTOM = 30  # the cup held in the dominant hand (only with arm_pose "holding_cup")
CUP_TOP = 31
HAIR = 32  # centre of the hair's disc: behind and above the head centre
N_POINTS = 33

# Capsule segments: (name, start point, end point, radius [x H], scaled by build, material).
# Materials: skin, shirt, sleeve (shirt or skin by Appearance.long_sleeves), trousers, shoe, cup.
# A standing person's straight leg is one tapered capsule, hip to ankle (thigh radius at the
# hip, shin radius at the ankle): the same look as thigh and shin for one part less to draw;
# walkers' bent legs are thigh and shin (see BodyGeometry.segment_present).
SEGMENTS: tuple[tuple[str, int, int, float, bool, str], ...] = (
    ("neck", NECK_BASE, NECK_TOP, 0.030, True, "skin"),
    ("left_upper_arm", 5, 7, 0.024, True, "shirt"),
    ("right_upper_arm", 6, 8, 0.024, True, "shirt"),
    ("left_forearm", 7, 9, 0.019, True, "sleeve"),
    ("right_forearm", 8, 10, 0.019, True, "sleeve"),
    ("left_hand", 9, LEFT_HAND, 0.017, False, "skin"),
    ("right_hand", 10, RIGHT_HAND, 0.017, False, "skin"),
    ("left_thigh", 11, 13, 0.040, True, "trousers"),
    ("right_thigh", 12, 14, 0.040, True, "trousers"),
    ("left_shin", 13, 15, 0.028, True, "trousers"),
    ("right_shin", 14, 16, 0.028, True, "trousers"),
    ("left_foot", LEFT_HEEL, LEFT_TOE, 0.022, False, "shoe"),
    ("right_foot", RIGHT_HEEL, RIGHT_TOE, 0.022, False, "shoe"),
    ("cup", CUP_BOTTOM, CUP_TOP, 0.022, False, "cup"),
    ("left_leg", 11, 15, 0.040, True, "trousers"),
    ("right_leg", 12, 16, 0.040, True, "trousers"),
)
SEGMENT_INDEX: dict[str, int] = {s[0]: i for i, s in enumerate(SEGMENTS)}
_HAND_SEGMENTS = (SEGMENT_INDEX["left_hand"], SEGMENT_INDEX["right_hand"])
_CUP_SEGMENT = SEGMENT_INDEX["cup"]
_LEG_SEGMENTS = [SEGMENT_INDEX["left_leg"], SEGMENT_INDEX["right_leg"]]
_THIGH_SHIN_SEGMENTS = [
    SEGMENT_INDEX[name] for name in ("left_thigh", "right_thigh", "left_shin", "right_shin")
]

# Body proportions [x H].
ANKLE_Z = 0.045
HIP_Z = 0.52
SHOULDER_Z = 0.818
SHOULDER_HALF_WIDTH = 0.105  # joint centres, x build
HIP_HALF_WIDTH = 0.055  # joint centres, x build
UPPER_ARM = 0.186
FOREARM = 0.146
HAND = 0.055
THIGH = 0.245
SHIN = 0.24
FOOT_FORWARD = 0.085  # toe ahead of the ankle
FOOT_BACK = 0.02  # heel behind the ankle
HEAD_RADIUS = 0.052  # the head sphere; the camera draws its disc 12 % larger (hair, ears)
HEAD_DRAWN = 1.12
HAIR_DRAWN = 1.05  # the hair's disc [x head radius], centred behind and above the head's
NECK_LENGTH = 0.055
TORSO_HALF_WIDTH_TOP = 0.118  # x build, lateral semi-axis of the torso at the shoulders
TORSO_HALF_WIDTH_BOTTOM = 0.09  # x build, at the hips
TORSO_HALF_DEPTH = 0.058  # x build, front-to-back semi-axis
TORSO_TOP_ABOVE_SHOULDER = 0.02
TORSO_BOTTOM_BELOW_HIP = 0.03
CUP_HEIGHT = 0.10  # [m]

# Idle sway [Hz] and gait.
SWAY_LATERAL_HZ = 0.23
SWAY_FORWARD_HZ = 0.31
STRIDE_HZ_AT_1MS = 0.9  # [Hz] leg cycles per second at 1 m/s, growing as sqrt(speed)
THIGH_SWING = 0.35  # [rad] at 1 m/s

_POSE_INDEX = {name: i for i, name in enumerate(ARM_POSES)}
_GESTURING = _POSE_INDEX["gesturing"]
_HANGING = _POSE_INDEX["hanging"]
_POCKETS = _POSE_INDEX["hands_in_pockets"]
_CUP = _POSE_INDEX["holding_cup"]

# Arm directions in the body frame as (forward, outward, up); outward is mirrored per side.
# Rows follow ARM_POSES: hanging, gesturing, holding_cup, hands_in_pockets.
_UPPER_DOMINANT = np.array(
    [[0.03, 0.10, -1.0], [0.30, 0.20, -1.0], [0.12, 0.06, -1.0], [-0.10, 0.18, -1.0]]
)
_FORE_DOMINANT = np.array(
    [[0.12, 0.03, -1.0], [1.0, -0.05, 0.15], [1.0, -0.28, 0.32], [0.55, -0.12, -0.85]]
)
_UPPER_OTHER = np.array(
    [[0.03, 0.10, -1.0], [0.15, 0.12, -1.0], [0.03, 0.10, -1.0], [-0.10, 0.18, -1.0]]
)
_FORE_OTHER = np.array(
    [[0.12, 0.03, -1.0], [0.85, -0.10, 0.05], [0.12, 0.03, -1.0], [0.55, -0.12, -0.85]]
)
# Face points on the head sphere, head frame (forward, left, up), unit length before scaling.
_EYE = np.array([0.82, 0.38, 0.12])
_MOUTH = np.array([0.85, 0.25, -0.45])
_NOSE_OUT = 1.08  # the nose tip stands out of the sphere [x head radius]


def _unit(v: ArrayLike) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


_SIDE = np.array([1.0, -1.0])  # left, right: the sign of the body frame's y
_SIDE_PHASE = np.array([0.0, math.pi])  # gait phase of the left and right leg
_TOE_DIR = np.array([[math.cos(0.15), math.sin(0.15), 0.0], [math.cos(0.15), -math.sin(0.15), 0.0]])
# Points that only scale with height [x H]: (point, (forward, left, up)).
_FIXED = (
    (TORSO_TOP, (0.0, 0.0, SHOULDER_Z + TORSO_TOP_ABOVE_SHOULDER)),
    (TORSO_BOTTOM, (0.0, 0.0, HIP_Z - TORSO_BOTTOM_BELOW_HIP)),
    (NECK_BASE, (0.0, 0.0, SHOULDER_Z - 0.01)),
    (NECK_TOP, (0.01, 0.0, SHOULDER_Z - 0.01 + NECK_LENGTH)),
    (HEAD, (0.015, 0.0, 1.0 - HEAD_DRAWN * HEAD_RADIUS)),
)
_FIXED_POINTS = [p for p, _ in _FIXED]
_FIXED_TABLE = np.array([v for _, v in _FIXED])
# Points on (or about) the head [x head radius], head frame (forward, left, up).
_HEAD = (
    (0, _NOSE_OUT * _unit((1.0, 0.0, -0.12))),
    (1, 0.95 * _unit(_EYE)),
    (2, 0.95 * _unit(_EYE * (1, -1, 1))),
    (3, _unit((-0.1, 1.0, -0.05))),
    (4, _unit((-0.1, -1.0, -0.05))),
    (MOUTH_LEFT, 0.97 * _unit(_MOUTH)),
    (MOUTH_RIGHT, 0.97 * _unit(_MOUTH * (1, -1, 1))),
    (HAIR, np.array([-0.40, 0.0, 0.20])),
)
_HEAD_POINTS = [p for p, _ in _HEAD]
_HEAD_TABLE = np.array([v for _, v in _HEAD])
# Outward normals of the five face keypoints, head frame.
_FACE_NORMALS = np.array([_unit(v) for _, v in _HEAD[:5]])
_SEG_RADIUS = np.array([s[3] for s in SEGMENTS])
# Radius at the end point [x H]: the same but for the legs, which taper to the shin's.
_SEG_END_RADIUS = np.array([0.028 if s[0].endswith("_leg") else s[3] for s in SEGMENTS])
_SEG_SCALED = np.array([s[4] for s in SEGMENTS])


@dataclass
class BodyGeometry:
    """Posed bodies of ``K`` people, everything in world coordinates [m]."""

    points: np.ndarray  # (K, N_POINTS, 3): 17 COCO keypoints, then the extra points
    keypoint_normals: np.ndarray  # (K, 17, 3) unit outward surface normal at each keypoint
    body_forward: np.ndarray  # (K, 3) unit, horizontal: where the torso faces
    head_forward: np.ndarray  # (K, 3) unit, horizontal: where the face looks
    head_radius: np.ndarray  # (K,) of the head sphere
    torso_half_width: np.ndarray  # (K, 2) lateral semi-axis at the top and at the bottom
    torso_half_depth: np.ndarray  # (K,) front-to-back semi-axis
    segment_radius: np.ndarray  # (K, len(SEGMENTS)) at the start point
    segment_end_radius: np.ndarray  # (K, len(SEGMENTS)) at the end point
    segment_present: np.ndarray  # (K, len(SEGMENTS)) bool: hands in pockets, cups
    height: np.ndarray  # (K,) standing height
    # (K,) bool: bare forearms and hands are one capsule, elbow to finger tips (the hand
    # segments are then not present): the same look for one part less to draw.
    forearm_to_hand: np.ndarray | None = None

    @property
    def keypoints(self) -> np.ndarray:
        """The (K, 17, 3) COCO keypoints."""
        return self.points[:, :N_KEYPOINTS]


def keypoints_3d(
    position_xy: Sequence[float] | np.ndarray,
    body_yaw: float,
    head_yaw: float,
    appearance: Appearance,
    time_s: float,
    walk_speed: float = 0.0,
) -> np.ndarray:
    """One person's 17 COCO keypoints (17, 3) in world coordinates [m].

    ``position_xy`` [m] is the point on the floor between the feet, ``body_yaw`` and
    ``head_yaw`` [rad] are world headings (the head's is not relative to the body), ``time_s``
    [s] drives the idle sway, gestures and, with ``walk_speed`` [m/s] > 0, the gait.
    """
    xy = np.asarray(position_xy, dtype=float)
    if xy.shape != (2,):
        raise ValueError(f"position_xy must be (x, y), got shape {xy.shape}")
    body = articulate(
        xy[None, :],
        np.array([body_yaw], dtype=float),
        np.array([head_yaw], dtype=float),
        [appearance],
        time_s,
        walk_speed=np.array([walk_speed], dtype=float),
    )
    return body.points[0, :N_KEYPOINTS].copy()


def articulate(
    positions: np.ndarray,
    body_yaw: np.ndarray,
    head_yaw: np.ndarray,
    appearances: Sequence[Appearance],
    time_s: float,
    walk_speed: np.ndarray | None = None,
) -> BodyGeometry:
    """Pose ``K`` people at once: positions (K, 2) [m], body and head yaw (K,) [rad, world],
    their appearances, the time [s] and optionally walking speeds (K,) [m/s].

    The camera calls this every frame, and for a handful of people numpy's per-call
    overhead, not arithmetic, is the cost. So the body pose in the body frame is kept per
    appearance (it only changes with time for people who gesture or walk, who are posed
    afresh), and the rest is a few whole-array steps: head yaw, sway, body frame to world.
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must be (K, 2), got shape {pos.shape}")
    n = pos.shape[0]
    yaw = np.asarray(body_yaw, dtype=float).reshape(-1)
    hyaw = np.asarray(head_yaw, dtype=float).reshape(-1)
    if yaw.shape != (n,) or hyaw.shape != (n,) or len(appearances) != n:
        raise ValueError(
            f"{n} positions need {n} body yaws, head yaws and appearances; got "
            f"{yaw.shape[0]}, {hyaw.shape[0]} and {len(appearances)}"
        )
    if walk_speed is None:
        speed = np.zeros(n)
    else:
        speed = np.asarray(walk_speed, dtype=float).reshape(-1)
        if speed.shape != (n,):
            raise ValueError(f"walk_speed must be (K,) = ({n},), got shape {speed.shape}")
    t = float(time_s)

    templates = _templates(appearances)
    params = np.array([tp.params for tp in templates]).reshape(n, _N_PARAMS)
    local = np.array([tp.local for tp in templates]).reshape(n, N_POINTS, 3)
    walking = speed > 0.0
    if walking.any():  # gait: legs and swinging arms, posed afresh
        idx = np.flatnonzero(walking)
        sub = local[idx]
        _pose_limbs(sub, params[idx], t, speed[idx], legs=True)
        local[idx] = sub
    # Per person, the few scalars of time and heading in plain floats (numpy costs about a
    # microsecond per call whatever the size, Python floats a few tens of nanoseconds).
    walking_l = walking.tolist()
    yaw_l, hyaw_l = yaw.tolist(), hyaw.tolist()
    axes = []  # per person: body forward, left, up; head forward, left, up
    sway = []  # per person: (forward, lateral) lean at the top of the head [m]
    radius = []
    gesturing, cycles = [], []
    w_lat = 2.0 * math.pi * SWAY_LATERAL_HZ * t
    w_fwd = 2.0 * math.pi * SWAY_FORWARD_HZ * t
    for i, tp in enumerate(templates):
        h, _, _, phase, amp, gesture_hz, _ = tp.params
        c, s_, ch, sh = (
            math.cos(yaw_l[i]),
            math.sin(yaw_l[i]),
            math.cos(hyaw_l[i]),
            math.sin(hyaw_l[i]),
        )
        axes.append(((c, s_, 0.0), (-s_, c, 0.0), (0.0, 0.0, 1.0)))
        axes.append(((ch, sh, 0.0), (-sh, ch, 0.0), (0.0, 0.0, 1.0)))
        sway.append(
            (0.6 * amp * math.sin(w_fwd + 1.7 * phase) / h, amp * math.sin(w_lat + phase) / h, 0.0)
        )
        radius.append(HEAD_RADIUS * h)
        if tp.gesture is not None and not walking_l[i]:
            gesturing.append(i)
            cycles.append((gesture_hz * t + phase / (2.0 * math.pi)) % 1.0)
    if gesturing:  # arms from the template's gesture cycle, interpolated
        tables = np.array([templates[i].gesture for i in gesturing])
        step = np.array(cycles) * _GESTURE_STEPS
        i0 = step.astype(int) % _GESTURE_STEPS
        frac = (step - np.floor(step))[:, None, None]
        pick = np.arange(len(gesturing))
        arms = (1.0 - frac) * tables[pick, i0] + frac * tables[pick, (i0 + 1) % _GESTURE_STEPS]
        local[np.array(gesturing)[:, None], _ARM_POINTS] = arms
    r = np.array(radius)

    # Idle sway: the body leans as an inverted pendulum on the ankles.
    local += local[..., 2:3] * np.array(sway)[:, None, :]

    # Body frame -> world: rows of ``frame`` are the body's forward, left and up axes.
    frames = np.array(axes).reshape(n, 2, 3, 3)
    frame, head_frame = frames[:, 0], frames[:, 1]  # the head's: forward, left, up
    world = local @ frame
    world[..., :2] += pos[:, None, :]
    # The face on the head sphere, turned by the head's own yaw.
    world[:, _HEAD_POINTS] = world[:, HEAD : HEAD + 1] + r[:, None, None] * (
        _HEAD_TABLE @ head_frame
    )

    normals = np.empty((n, N_KEYPOINTS, 3))
    normals[:, :5] = _FACE_NORMALS @ head_frame
    normals[:, 5::2] = frame[:, 1:2]  # left shoulder, elbow, wrist, hip, knee, ankle
    normals[:, 6::2] = -frame[:, 1:2]

    shape = np.array([tp.shape for tp in templates]).reshape(n, _N_SHAPE)
    n_seg = len(SEGMENTS)
    present = shape[:, 3 + 2 * n_seg : 3 + 3 * n_seg] > 0.5
    if walking.any():  # bent knees: thigh and shin instead of one straight leg
        present[walking, _LEG_SEGMENTS[0] : _LEG_SEGMENTS[1] + 1] = False
        for i in _THIGH_SHIN_SEGMENTS:
            present[walking, i] = True
    return BodyGeometry(
        points=world,
        keypoint_normals=normals,
        body_forward=frame[:, 0],
        head_forward=head_frame[:, 0],
        head_radius=r,
        torso_half_width=shape[:, 0:2],
        torso_half_depth=shape[:, 2],
        segment_radius=shape[:, 3 : 3 + n_seg],
        segment_end_radius=shape[:, 3 + n_seg : 3 + 2 * n_seg],
        segment_present=present,
        height=params[:, _P_HEIGHT],
        forearm_to_hand=shape[:, -1] > 0.5,
    )


@dataclass(frozen=True)
class _Template:
    """What one appearance fixes: its parameters, its pose at rest, its body's sizes."""

    params: tuple[float, ...]  # see _P_*
    local: np.ndarray  # (N_POINTS, 3) body frame at rest (t = 0, standing)
    shape: np.ndarray  # torso half-widths (2), half-depth, segment radii, segments present
    # Gesturing arms over one cycle: (_GESTURE_STEPS, len(_ARM_POINTS), 3), else None.
    gesture: np.ndarray | None = None


_P_HEIGHT, _P_BUILD, _P_POSE, _P_PHASE, _P_SWAY, _P_GESTURE_HZ, _P_LEFT = range(7)
_N_PARAMS = 7
_N_SHAPE = 4 + 3 * len(SEGMENTS)
_TEMPLATES: dict[Appearance, _Template] = {}
_GESTURE_STEPS = 48  # samples of a gesture cycle (7.5 deg of phase apart, interpolated)
_ARM_POINTS = [5, 6, 7, 8, 9, 10, LEFT_HAND, RIGHT_HAND, CUP_BOTTOM, CUP_TOP]
_MAX_TEMPLATES = 4096


def _templates(appearances: Sequence[Appearance]) -> list[_Template]:
    """The templates of these appearances; the missing ones are built together (one array
    pass for all of them, not one per person: a new scene's first frame stays quick)."""
    missing = [a for a in dict.fromkeys(appearances) if a not in _TEMPLATES]
    if missing:
        if len(_TEMPLATES) + len(missing) > _MAX_TEMPLATES:
            _TEMPLATES.clear()
        for a, template in zip(missing, _build_templates(missing)):
            _TEMPLATES[a] = template
    return [_TEMPLATES[a] for a in appearances]


def _build_templates(apps: list[Appearance]) -> list[_Template]:
    params = np.array(
        [
            (
                a.height, a.build, _POSE_INDEX[a.arm_pose], a.sway_phase, a.sway_amplitude,
                a.gesture_frequency, a.dominant_hand == "left",
            )
            for a in apps
        ],
        dtype=float,
    )  # fmt: skip
    m = len(apps)
    h = params[:, _P_HEIGHT]
    local = np.zeros((m, N_POINTS, 3))  # (forward, left, up) in the body frame
    local[:, _FIXED_POINTS] = _FIXED_TABLE * h[:, None, None]
    _pose_limbs(local, params, 0.0, np.zeros(m), legs=True)

    # Gestures are periodic: pose the arms once at _GESTURE_STEPS phases of a cycle.
    gestures: dict[int, np.ndarray] = {}
    gesturing = [i for i, a in enumerate(apps) if a.arm_pose == "gesturing"]
    if gesturing:
        g = np.array(gesturing)
        cycle = np.repeat(local[g], _GESTURE_STEPS, axis=0)
        rows = np.repeat(params[g], _GESTURE_STEPS, axis=0)
        rows[:, _P_PHASE] = 0.0
        step = np.tile(np.arange(_GESTURE_STEPS), len(g))
        times = step / (_GESTURE_STEPS * rows[:, _P_GESTURE_HZ])
        _pose_limbs(cycle, rows, times, np.zeros(len(rows)), legs=False)
        tables = cycle[:, _ARM_POINTS].reshape(len(g), _GESTURE_STEPS, len(_ARM_POINTS), 3)
        for j, i in enumerate(gesturing):
            gestures[i] = tables[j]

    hb = h * params[:, _P_BUILD]
    size = np.where(_SEG_SCALED, hb[:, None], h[:, None])
    pockets = params[:, _P_POSE] == _POCKETS
    merged = ~pockets & np.array([not a.long_sleeves for a in apps])
    present = np.ones((m, len(SEGMENTS)))
    present[:, _THIGH_SHIN_SEGMENTS] = 0.0  # standing: straight legs (walkers swap them back)
    present[:, list(_HAND_SEGMENTS)] = (~pockets & ~merged)[:, None]
    present[:, _CUP_SEGMENT] = params[:, _P_POSE] == _CUP
    shape = np.concatenate(
        [
            np.column_stack(
                [TORSO_HALF_WIDTH_TOP * hb, TORSO_HALF_WIDTH_BOTTOM * hb, TORSO_HALF_DEPTH * hb]
            ),
            _SEG_RADIUS * size,
            _SEG_END_RADIUS * size,
            present,
            merged[:, None],
        ],
        axis=1,
    )
    templates = []
    for i in range(m):
        local[i].setflags(write=False)
        shape[i].setflags(write=False)
        gesture = gestures.get(i)
        if gesture is not None:
            gesture.setflags(write=False)
        templates.append(
            _Template(
                params=tuple(params[i].tolist()), local=local[i], shape=shape[i], gesture=gesture
            )
        )
    return templates


def _template(a: Appearance) -> _Template:
    """One appearance's template (built if missing)."""
    return _templates([a])[0]


def _pose_limbs(
    local: np.ndarray,
    params: np.ndarray,
    t: float | np.ndarray,
    speed: np.ndarray,
    legs: bool,
) -> None:
    """Write the arms (and with ``legs`` the legs) of people with parameter rows
    (K, _N_PARAMS), at time ``t`` [s] (one or per person) and walking ``speed`` (K,) [m/s],
    into their body-frame points ``local`` (K, N_POINTS, 3)."""
    n = params.shape[0]
    h, build, phase, gesture_hz = params[:, [_P_HEIGHT, _P_BUILD, _P_PHASE, _P_GESTURE_HZ]].T
    pose = params[:, _P_POSE].astype(int)
    left_handed = params[:, _P_LEFT] > 0.5
    hb = h * build
    h1 = h[:, None]
    h2 = h[:, None, None]
    stride_hz = STRIDE_HZ_AT_1MS * np.sqrt(np.maximum(speed, 0.0))
    gait = (2.0 * math.pi * t) * stride_hz + phase
    leg_phase = gait[:, None] + _SIDE_PHASE  # (K, 2): left, right
    swing = THIGH_SWING * np.minimum(speed, 1.4)  # [rad] of the thighs
    if legs:
        _pose_legs(local, h, hb, leg_phase, swing)

    # Arms (left, right at once).
    dominant = np.column_stack([left_handed, ~left_handed])  # (K, 2)
    dom3 = dominant[..., None]
    upper = np.where(dom3, _UPPER_DOMINANT[pose][:, None], _UPPER_OTHER[pose][:, None])
    fore = np.where(dom3, _FORE_DOMINANT[pose][:, None], _FORE_OTHER[pose][:, None])
    gesturing = pose == _GESTURING
    if gesturing.any():
        # The dominant hand circles in front of the chest, the other one bobs.
        omega = (2.0 * math.pi * t) * gesture_hz + phase
        g = gesturing[:, None].astype(float)
        sin_o, cos_o = np.sin(omega)[:, None], np.cos(omega)[:, None]
        bob = np.sin(omega + 1.7)[:, None]
        fore[..., 1] += g * np.where(dominant, 0.30 * cos_o, 0.0)
        fore[..., 2] += g * np.where(dominant, 0.40 * sin_o, 0.20 * bob)
        upper[..., 0] += g * np.where(dominant, 0.10 * sin_o, 0.0)
    if swing.any():
        # Hanging arms swing against the same-side leg when walking.
        alpha = -np.where(pose == _HANGING, 0.6 * swing, 0.0)[:, None] * np.sin(leg_phase)
        upper = _swing(upper, alpha)
        fore = _swing(fore, alpha)
    upper[..., 1] *= _SIDE
    fore[..., 1] *= _SIDE
    upper /= np.sqrt((upper * upper).sum(axis=-1, keepdims=True))
    fore /= np.sqrt((fore * fore).sum(axis=-1, keepdims=True))
    shoulder = np.empty((n, 2, 3))
    shoulder[..., 0] = 0.0
    shoulder[..., 1] = (SHOULDER_HALF_WIDTH * hb)[:, None] * _SIDE
    shoulder[..., 2] = SHOULDER_Z * h1
    elbow = shoulder + UPPER_ARM * h2 * upper
    wrist = elbow + FOREARM * h2 * fore
    local[:, 5:7], local[:, 7:9], local[:, 9:11] = shoulder, elbow, wrist
    local[:, [LEFT_HAND, RIGHT_HAND]] = wrist + HAND * h2 * fore
    # The cup sits upright in the dominant hand.
    cup = wrist + 0.6 * HAND * h2 * fore
    cup_centre = np.where(left_handed[:, None], cup[:, 0], cup[:, 1])
    local[:, CUP_BOTTOM] = cup_centre - (0.0, 0.0, 0.4 * CUP_HEIGHT)
    local[:, CUP_TOP] = cup_centre + (0.0, 0.0, 0.6 * CUP_HEIGHT)


def _pose_legs(
    local: np.ndarray, h: np.ndarray, hb: np.ndarray, leg_phase: np.ndarray, swing: np.ndarray
) -> None:
    """Legs (left, right at once): thigh and shin in the sagittal plane, swinging with the
    gait phase (K, 2) by ``swing`` (K,) [rad]."""
    n = len(h)
    h1 = h[:, None]
    h2 = h[:, None, None]
    theta = swing[:, None] * np.sin(leg_phase)  # [rad] thigh forward of vertical
    # The knee bends while the leg swings forward (theta rising).
    shin_angle = theta - (1.2 * swing)[:, None] * np.maximum(0.0, np.cos(leg_phase))
    hip = np.empty((n, 2, 3))
    hip[..., 0] = 0.0
    hip[..., 1] = (HIP_HALF_WIDTH * hb)[:, None] * _SIDE
    hip[..., 2] = HIP_Z * h1
    thigh = np.empty((n, 2, 3))
    thigh[..., 0] = np.sin(theta)
    thigh[..., 1] = 0.03 * _SIDE
    thigh[..., 2] = -np.cos(theta)
    knee = hip + (THIGH / math.hypot(1.0, 0.03)) * h2 * thigh
    shin = np.empty((n, 2, 3))
    shin[..., 0] = np.sin(shin_angle)
    shin[..., 1] = 0.0
    shin[..., 2] = -np.cos(shin_angle)
    ankle = knee + SHIN * h2 * shin
    # Feet flat on (or, swinging, just above) the floor, toes turned out.
    foot_z = np.maximum(ankle[..., 2] - ANKLE_Z * h1, 0.0) + 0.012 * h1
    heel = ankle - FOOT_BACK * h2 * _TOE_DIR
    toe = ankle + FOOT_FORWARD * h2 * _TOE_DIR
    heel[..., 2] = foot_z
    toe[..., 2] = foot_z
    local[:, 11:13], local[:, 13:15], local[:, 15:17] = hip, knee, ankle
    local[:, [LEFT_HEEL, RIGHT_HEEL]] = heel
    local[:, [LEFT_TOE, RIGHT_TOE]] = toe


def _swing(v: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) (forward, outward, up) vectors forward by ``alpha`` (...) [rad] about
    the lateral axis."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = v.copy()
    out[..., 0] = v[..., 0] * ca - v[..., 2] * sa
    out[..., 2] = v[..., 0] * sa + v[..., 2] * ca
    return out
