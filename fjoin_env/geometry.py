"""Geometry in the one world frame fjoin uses everywhere.

World frame: metres, x east, y north, angles in radians counter-clockwise from +x.
Robot frame: origin at the robot centre, x forward, y to the robot's left.
Image coordinates appear only inside the camera (``fjoin_env.camera``).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = math.fmod(angle + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def wrap_angles(angles: np.ndarray) -> np.ndarray:
    """Vectorised :func:`wrap_angle` for arrays [rad]."""
    wrapped = np.mod(np.asarray(angles, dtype=float) + np.pi, TWO_PI)
    wrapped = np.where(wrapped <= 0.0, wrapped + TWO_PI, wrapped)
    return wrapped - np.pi


def unit(angle: float) -> np.ndarray:
    """Unit vector pointing along ``angle`` [rad]."""
    return np.array([math.cos(angle), math.sin(angle)])


def heading_of(vector: np.ndarray) -> float:
    """Direction [rad] of a 2D vector."""
    return math.atan2(float(vector[1]), float(vector[0]))


def world_to_robot(points: np.ndarray, robot_xy: np.ndarray, robot_yaw: float) -> np.ndarray:
    """Express world points (..., 2) in the robot frame (x forward, y left)."""
    c, s = math.cos(robot_yaw), math.sin(robot_yaw)
    d = np.asarray(points, dtype=float) - robot_xy
    x = d[..., 0] * c + d[..., 1] * s
    y = -d[..., 0] * s + d[..., 1] * c
    return np.stack([x, y], axis=-1)


def robot_to_world(points: np.ndarray, robot_xy: np.ndarray, robot_yaw: float) -> np.ndarray:
    """Inverse of :func:`world_to_robot`."""
    c, s = math.cos(robot_yaw), math.sin(robot_yaw)
    p = np.asarray(points, dtype=float)
    x = p[..., 0] * c - p[..., 1] * s + robot_xy[0]
    y = p[..., 0] * s + p[..., 1] * c + robot_xy[1]
    return np.stack([x, y], axis=-1)


def angular_gaps(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gaps between directions on a circle.

    Returns ``(start, width)``: for each gap, the direction [rad] where it starts (a sorted
    member direction) and its angular width [rad] counter-clockwise to the next direction.
    Widths sum to 2*pi. A single direction leaves one gap of 2*pi. ``angles`` is read as a
    flat list of directions.
    """
    ordered = np.sort(np.mod(np.asarray(angles, dtype=float).reshape(-1), TWO_PI))
    if ordered.size == 0:
        raise ValueError("angular_gaps needs at least one direction")
    if ordered.size == 1:
        return ordered, np.array([TWO_PI])
    # Each direction's successor round the circle (np.roll(ordered, -1), whose Python
    # wrapper costs more than the arithmetic on a group's few directions).
    nxt = np.empty_like(ordered)
    nxt[:-1] = ordered[1:]
    nxt[-1] = ordered[0]
    return ordered, np.mod(nxt - ordered, TWO_PI)
