"""Configuration as data: the documented defaults of ``fjoin/Join-v0`` and their validation.

Every number carries its unit. A user changes a scene, a robot limit or a reward weight by
passing a (partial, nested) dict as ``config=``; unknown keys are errors, never ignored.
"""

from __future__ import annotations

import copy
import numbers
from typing import Any

import numpy as np

from fjoin_env.formations import FORMATIONS
from fjoin_env.observation import N_PEOPLE

OUTLIER_KINDS: tuple[str, ...] = ("alone", "near_group", "walker")


def default_config() -> dict[str, Any]:
    """The defaults of ``fjoin/Join-v0`` (a fresh copy each call)."""
    return {
        "room": {
            "size": [10.0, 10.0],  # [m] width (x) and depth (y); the room spans 0..size
            "walls": True,  # solid walls on the room's border
        },
        "scene": {
            "n_groups": [1, 1],  # [min, max] conversational groups
            "formations": list(FORMATIONS),  # kinds drawn from, uniformly
            "outliers": [0, 3],  # [min, max] people in no group
            "outlier_kinds": list(OUTLIER_KINDS),  # drawn from, uniformly
            "clutter": [0, 3],  # [min, max] tables and plants
            "target_group": "nearest",  # "nearest" to the robot at the start, or a group index
            "group_separation": 1.5,  # [m] free space between two groups' rings
            "max_placement_tries": 200,  # rejection sampling budget per object
            # A recorded scene instead (fjoin_env.recorded): {"path": FILE, "frame": N} and
            # optionally "metres_per_unit" (else from the file's units) and "margin" [m].
            "recorded": None,
        },
        "people": {
            "radius": 0.22,  # [m] footprint
            "walker_speed": [0.5, 1.1],  # [m/s]
            "head_turn_rate": 1.5,  # [rad/s] how fast heads follow the speaker
            "max_head_offset": 0.785,  # [rad] head yaw relative to the body (45 deg)
            "speaker_change_rate": 0.3,  # [1/s] mean rate at which the speaker changes
        },
        "robot": {
            "radius": 0.25,  # [m]
            "mass": 30.0,  # [kg]
            "max_speed": 0.6,  # [m/s] forward
            "max_reverse_speed": 0.2,  # [m/s]
            "max_turn_rate": 1.2,  # [rad/s]
            "max_accel": 0.8,  # [m/s^2]
            "max_angular_accel": 3.0,  # [rad/s^2]
            "start_distance": [2.0, 5.0],  # [m] from the target group's o-space centre
            "start_heading_noise": 0.35,  # [rad] std around facing the group at the start
        },
        "physics": {
            "dt": 0.1,  # [s] control period, one env step
            "substeps": 2,  # pymunk steps per env step
        },
        "accommodation": {
            "enabled": True,  # members shift to open the circle as the robot takes its place
            "max_shift": 0.15,  # [m]
            "onset_distance": 1.5,  # [m] robot-to-spot distance at which shifting starts
            "speed": 0.2,  # [m/s]
        },
        "success": {
            "position_tolerance": 0.25,  # [m] to a valid joining spot
            "heading_tolerance": 15.0,  # [deg]
            "stop_speed": 0.05,  # [m/s] at most, and at most 0.1 rad/s turning
        },
        "rewards": {  # weights of the named terms reported in info["rewards"]
            "progress": 1.0,  # per metre of progress toward the nearest joining spot
            "success": 10.0,
            "collision": -10.0,
            "ospace_intrusion": -0.5,  # per step with the robot inside an o-space
            "personal_space": -0.1,  # per step per person closer than the personal space
            "time": -0.01,  # per step
        },
        "social": {
            "personal_space": 0.45,  # [m] robot edge to person centre counted as a violation
            "ospace_margin": 0.1,  # [m] inside the ring minus this counts as o-space intrusion
        },
        "observation": {
            "n_people": 5,  # nearest people described in the vector observation (fixed)
            "max_range": 12.0,  # [m] clip of relative positions
        },
        "camera": {},  # the ego camera's settings, see fjoin_env.camera.default_camera_config
        "render": {
            "size": 480,  # [px] side of the top-down view
            "ego": False,  # show the ego view beside the top-down view
        },
    }


def merge_config(base: dict[str, Any], override: dict[str, Any] | None, path: str = "") -> dict:
    """Deep-merge ``override`` into a copy of ``base``; unknown keys raise ``KeyError``."""
    merged = copy.deepcopy(base)
    if not override:
        return merged
    if not isinstance(override, dict):
        raise ValueError(f"config{path} must be a dict, got {type(override).__name__}")
    for key, value in override.items():
        where = f"{path}.{key}" if path else key
        if key not in merged:
            known = ", ".join(sorted(merged))
            raise KeyError(f"unknown config key {where!r}; known here: {known}")
        if isinstance(merged[key], dict) and merged[key] and isinstance(value, dict):
            merged[key] = merge_config(merged[key], value, where)
        elif isinstance(merged[key], dict) and merged[key] and value is not None:
            raise ValueError(f"config key {where!r} takes a dict, got {type(value).__name__}")
        else:
            _check_type(merged[key], value, where)
            merged[key] = copy.deepcopy(value)
    return merged


def _is_number(value: Any) -> bool:
    # numbers.Real takes numpy's scalars too (a seed drawn with rng.integers is an np.int64).
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _check_type(default: Any, value: Any, where: str) -> None:
    """A value of the kind its default is: a number for a number, true/false for a flag, a
    list for a list (a string where a list is due is the mistake this catches)."""
    if isinstance(default, bool):
        ok, kind = isinstance(value, (bool, np.bool_)), "true or false"
    elif _is_number(default):
        ok, kind = _is_number(value), "a number"
    elif isinstance(default, list):
        ok, kind = isinstance(value, (list, tuple)), "a list"
    else:
        return  # a name or None by default: the validation knows what else it may be
    if not ok:
        raise ValueError(f"config key {where!r} takes {kind}, got {value!r}")


def validate_config(config: dict[str, Any]) -> dict[str, Any]:
    """Check values a user can get wrong; return ``config``."""
    scene = config["scene"]
    for kind in scene["formations"]:
        if kind not in FORMATIONS:
            raise ValueError(
                f"unknown formation {kind!r} in config scene.formations; known: "
                + ", ".join(FORMATIONS)
            )
    if not scene["formations"]:
        raise ValueError("config scene.formations is empty")
    for kind in scene["outlier_kinds"]:
        if kind not in OUTLIER_KINDS:
            raise ValueError(
                f"unknown outlier kind {kind!r} in config scene.outlier_kinds; known: "
                + ", ".join(OUTLIER_KINDS)
            )
    for key in ("n_groups", "outliers", "clutter"):
        lo, hi = _range(scene[key], f"scene.{key}")
        if lo < 0 or (key == "n_groups" and lo < 1):
            raise ValueError(f"config scene.{key} must be at least {int(key == 'n_groups')}")
    target = scene["target_group"]
    if target != "nearest" and not (isinstance(target, int) and target >= 0):
        raise ValueError(f"config scene.target_group must be 'nearest' or an index, got {target!r}")
    w, h = config["room"]["size"]
    if min(w, h) < 4.0:
        raise ValueError(f"config room.size must be at least 4 x 4 m, got {w} x {h}")
    phys = config["physics"]
    if not phys["dt"] > 0 or int(phys["substeps"]) < 1:
        raise ValueError("config physics.dt must be > 0 and physics.substeps >= 1")
    for key in ("max_speed", "max_turn_rate", "max_accel", "max_angular_accel", "radius"):
        if not config["robot"][key] > 0:
            raise ValueError(f"config robot.{key} must be > 0")
    if _range(config["robot"]["start_distance"], "robot.start_distance")[0] <= 0:
        raise ValueError("config robot.start_distance must be > 0")
    if _range(config["people"]["walker_speed"], "people.walker_speed")[0] < 0:
        raise ValueError("config people.walker_speed must be >= 0")
    # A tolerance of 0 is allowed: it keeps an episode running to its time limit.
    for section, key in (
        ("success", "position_tolerance"),
        ("success", "heading_tolerance"),
        ("social", "personal_space"),
        ("social", "ospace_margin"),
    ):
        if not config[section][key] >= 0:
            raise ValueError(f"config {section}.{key} must be >= 0")
    _check_observation(config["observation"])
    if config["camera"]:
        from fjoin_env.camera import camera_config

        camera_config(config["camera"])  # unknown or bad camera keys, ego camera or not
    return config


def _check_observation(observation: dict[str, Any]) -> None:
    # The vector's layout is fixed (fjoin_env.observation): the key says what it is.
    if observation["n_people"] != N_PEOPLE:
        raise ValueError(
            f"config observation.n_people is fixed at {N_PEOPLE} (the vector observation's "
            f"layout, fjoin_env.observation), got {observation['n_people']!r}"
        )
    if not observation["max_range"] > 0:
        raise ValueError("config observation.max_range must be > 0")


def _range(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"config {name} must be [min, max], got {value!r}") from None
    if lo > hi:
        raise ValueError(f"config {name} has min > max: {value!r}")
    return lo, hi
