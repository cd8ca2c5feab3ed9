"""The vector observation: what a perfect perception would tell the robot, in its own frame.

The layout is fixed and documented here once; ``"oracle"`` fills it from ground truth and the
perception wrapper fills the same slots from estimates, so any policy runs on either.

=========  =================================================  ======  =====  =====
index      meaning                                            min     max    unit
=========  =================================================  ======  =====  =====
0-1        nearest joining spot x, y (robot frame)            -R      R      m
2-3        cos, sin of the spot's heading minus the robot's   -1      1
4-5        o-space centre x, y (robot frame)                  -R      R      m
6          o-space (p-space ring) radius                      0       R      m
7          a joining spot is known (1) or not (0)             0       1
8          confidence in the group estimate                   0       1
9-15       formation one-hot (six kinds, then "other")        0       1
16-22      viewing-angle bin one-hot (-90, -60, ..., 90 deg)  0       1
23         viewing angle / 90 deg                             -1      1
24-25      robot forward speed, turn rate                     -1.5    1.5    m/s, rad/s
26-55      5 nearest people, 6 each: x, y (robot frame),      -R      R      m
           cos, sin of body yaw minus robot yaw, in the
           target group (1/0), present (1/0)
56-64      3 nearest obstacle points, 3 each: x, y, present   -R      R      m
=========  =================================================  ======  =====  =====

``R`` is ``observation.max_range`` (12 m by default); positions are clipped to it. Slots of
absent people and obstacles are zero.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from fjoin_env.formations import ALL_FORMATIONS, VIEW_BINS_DEG

N_PEOPLE = 5
N_OBSTACLES = 3
PERSON_FIELDS = 6
OBSTACLE_FIELDS = 3

SPOT = slice(0, 2)
SPOT_HEADING = slice(2, 4)
CENTER = slice(4, 6)
RADIUS = 6
SPOT_KNOWN = 7
CONFIDENCE = 8
FORMATION = slice(9, 9 + len(ALL_FORMATIONS))
VIEW_BIN = slice(16, 16 + len(VIEW_BINS_DEG))
VIEW_ANGLE = 23
VELOCITY = slice(24, 26)
PEOPLE = slice(26, 26 + N_PEOPLE * PERSON_FIELDS)
OBSTACLES = slice(PEOPLE.stop, PEOPLE.stop + N_OBSTACLES * OBSTACLE_FIELDS)
SIZE = OBSTACLES.stop


def vector_space(max_range: float) -> spaces.Box:
    """The Box of the vector observation."""
    low = np.full(SIZE, -max_range, dtype=np.float32)
    high = np.full(SIZE, max_range, dtype=np.float32)
    for s in (SPOT_HEADING, FORMATION, VIEW_BIN):
        low[s], high[s] = (-1.0 if s is SPOT_HEADING else 0.0), 1.0
    low[RADIUS] = 0.0
    for i in (SPOT_KNOWN, CONFIDENCE):
        low[i], high[i] = 0.0, 1.0
    low[VIEW_ANGLE], high[VIEW_ANGLE] = -1.0, 1.0
    low[VELOCITY], high[VELOCITY] = -1.5, 1.5
    people = np.arange(PEOPLE.start, PEOPLE.stop).reshape(N_PEOPLE, PERSON_FIELDS)
    low[people[:, 2:]] = np.array([-1.0, -1.0, 0.0, 0.0], dtype=np.float32)
    high[people[:, 2:]] = 1.0
    obstacles = np.arange(OBSTACLES.start, OBSTACLES.stop).reshape(N_OBSTACLES, OBSTACLE_FIELDS)
    low[obstacles[:, 2]] = 0.0
    high[obstacles[:, 2]] = 1.0
    return spaces.Box(low, high, dtype=np.float32)


_FORMATION_INDEX = {name: i for i, name in enumerate(ALL_FORMATIONS)}
_BIN_INDEX = {b: i for i, b in enumerate(VIEW_BINS_DEG)}
_EMPTY_PERSON = [0.0] * PERSON_FIELDS
_EMPTY_OBSTACLE = [0.0] * OBSTACLE_FIELDS
_PACK_FLOAT32 = struct.Struct(f"={SIZE}f").pack


@dataclass
class GroupEstimate:
    """What the observation says of the target group, in the robot frame."""

    spot: tuple[float, float] | None  # [m] nearest joining spot
    spot_heading: float  # [rad] spot heading minus robot heading
    center: tuple[float, float] | None  # [m] o-space centre
    radius: float  # [m]
    formation: str | None
    view_bin: int | None  # [deg]
    view_angle: float  # [deg]
    confidence: float  # 0..1


def encode(
    group: GroupEstimate | None,
    speed: tuple[float, float],
    people: list[tuple[float, float, float, float]],
    obstacles: list[tuple[float, float]],
    max_range: float,
) -> np.ndarray:
    """Build the vector observation.

    ``people``: ``(x, y, relative body yaw, in target group)`` in the robot frame, nearest first
    (at most ``N_PEOPLE`` are used); ``obstacles``: nearest points ``(x, y)``, nearest first.
    Pure Python on purpose: with a few dozen numbers, one array conversion (and one clip into
    the space's bounds) at the end costs less than numpy's per-call overhead would.
    """
    return encode_values(group_values(group), speed, people, obstacles, max_range)


def group_values(group: GroupEstimate | None) -> list[float]:
    """The group slots (indices 0-23) of the vector observation, as a new list."""
    values = [0.0] * VELOCITY.start
    if group is not None:
        if group.spot is not None:
            values[0], values[1] = group.spot
            values[2] = math.cos(group.spot_heading)
            values[3] = math.sin(group.spot_heading)
            values[SPOT_KNOWN] = 1.0
        if group.center is not None:
            values[4], values[5] = group.center
            values[RADIUS] = group.radius
        values[CONFIDENCE] = group.confidence
        if group.formation is not None:
            values[FORMATION.start + _FORMATION_INDEX[group.formation]] = 1.0
        if group.view_bin is not None:
            values[VIEW_BIN.start + _BIN_INDEX[group.view_bin]] = 1.0
            values[VIEW_ANGLE] = group.view_angle / 90.0
    return values


class KnownGroup:
    """Group slots for a group known in full whose formation and radius stay fixed.

    The oracle's target group over an episode: the one-hots, radius and confidence are filled
    once, and each step only writes what moves in the robot frame. ``values`` gives what
    :func:`group_values` gives for the same :class:`GroupEstimate` (both spot and centre known).
    """

    def __init__(self, formation: str, radius: float, confidence: float = 1.0) -> None:
        self._template = group_values(
            GroupEstimate((0.0, 0.0), 0.0, (0.0, 0.0), radius, formation, None, 0.0, confidence)
        )

    def values(
        self,
        spot: tuple[float, float],
        spot_heading: float,
        center: tuple[float, float],
        view_bin: int,
        view_angle: float,
    ) -> list[float]:
        """The group slots, as a new list (units as in :class:`GroupEstimate`)."""
        values = self._template.copy()
        values[0], values[1] = spot
        values[2] = math.cos(spot_heading)
        values[3] = math.sin(spot_heading)
        values[4], values[5] = center
        values[VIEW_BIN.start + _BIN_INDEX[view_bin]] = 1.0
        values[VIEW_ANGLE] = view_angle / 90.0
        return values


def encode_values(
    group: list[float],
    speed: tuple[float, float],
    people: list[tuple[float, float, float, float]],
    obstacles: list[tuple[float, float]],
    max_range: float,
) -> np.ndarray:
    """:func:`encode` from the group slots (:func:`group_values`, which this list becomes)."""
    values = group
    forward_speed, turn_rate = speed
    values.append(forward_speed)
    values.append(turn_rate)
    cos, sin = math.cos, math.sin
    for x, y, yaw, member in people[:N_PEOPLE]:
        values += (x, y, cos(yaw), sin(yaw), member, 1.0)
    if len(people) < N_PEOPLE:
        values += _EMPTY_PERSON * (N_PEOPLE - len(people))
    for x, y in obstacles[:N_OBSTACLES]:
        values += (x, y, 1.0)
    if len(obstacles) < N_OBSTACLES:
        values += _EMPTY_OBSTACLE * (N_OBSTACLES - len(obstacles))
    # Packed as float32 by struct (half the cost of np.array on a list of Python floats, and
    # the same rounding); a value beyond float32's range makes pack raise, and np.array then
    # gives what it always gave (inf, clipped below).
    try:
        out = np.frombuffer(bytearray(_PACK_FLOAT32(*values)), dtype=np.float32)
    except OverflowError:
        out = np.array(values, dtype=np.float32)
    # One clip into the space's bounds for all values: cheaper than one per value.
    low, high = _bounds(max_range)
    np.maximum(out, low, out=out)
    return np.minimum(out, high, out=out)


@functools.lru_cache(maxsize=8)
def _bounds(max_range: float) -> tuple[np.ndarray, np.ndarray]:
    space = vector_space(max_range)
    return space.low, space.high
