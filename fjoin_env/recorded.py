"""Recorded conversational groups: read the shared schema and turn one frame into a scene.

The shared schema (``../shared/data/groups/README.md``) holds, per sequence, top-view positions
``x, y`` (in the file's ``units``, centimetres for the released data), head orientations
``theta`` [rad] and hand-annotated groups of real people. :func:`load_recording` reads and
validates such a file; every schema violation raises :class:`RecordingError` naming the file
and the frame. :func:`scene_from_recording` builds a :class:`~fjoin_env.scene.Scene` from one
frame (``config["scene"]["recorded"] = {"path": FILE, "frame": N}``), so a controller can be
tried against arrangements real people chose.

Units are converted explicitly: :func:`metres_per_unit` reads the file's ``units`` text (``cm``,
``mm`` or ``m``) and ``config["scene"]["recorded"]["metres_per_unit"]`` overrides it.
"""

from __future__ import annotations

import copy
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fjoin_env import formations as F
from fjoin_env.body import sample_appearance
from fjoin_env.geometry import wrap_angle

RECORDED_KEYS: tuple[str, ...] = ("path", "frame", "metres_per_unit", "margin")
DEFAULT_ROOM_MARGIN = 2.0  # [m] free floor added around the recorded people and field of view
MIN_ROOM_SIZE = 4.0  # [m] the smallest room validate_config accepts
OSPACE_STRIDE_MIN = 0.3  # [m] smallest stride used to place a recorded group's o-space centre


class RecordingError(ValueError):
    """A file that does not follow the shared recorded-groups schema."""


@dataclass
class RecordedFrame:
    """One annotated frame: people (arrays in the file's units) and ground-truth groups by id."""

    index: int
    timestamp: float
    ids: np.ndarray  # (n,) int person ids
    xy: np.ndarray  # (n, 2) positions in the file's units
    theta: np.ndarray  # (n,) [rad] facing direction (cos theta, sin theta)
    groups: list[list[int]]  # ground-truth groups (ids), each of size >= 2
    singletons: list[int]  # ids in no group
    not_observed: list[int] = field(default_factory=list)  # annotated ids without a position

    @property
    def n_people(self) -> int:
        return len(self.ids)


@dataclass
class Recording:
    """A whole sequence in the shared schema."""

    path: Path
    dataset: str
    sequence: str
    units: str
    orientation: str
    params: dict[str, Any]
    fov: tuple[float, float, float, float] | None
    frames: list[RecordedFrame]

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def frame(self, index: int) -> RecordedFrame:
        """The frame whose ``index`` field is ``index``."""
        for fr in self.frames:
            if fr.index == index:
                return fr
        known = f"{self.frames[0].index}..{self.frames[-1].index}" if self.frames else "none"
        raise RecordingError(f"{self.path}: no frame with index {index} (indices: {known})")


def metres_per_unit(units: str) -> float:
    """Metres per data unit from a schema ``units`` text: ``cm`` 0.01, ``mm`` 0.001, ``m`` 1.

    The released files say e.g. ``"cm (room ~5 x 6 m, ...)"`` or ``"synthetic units (cm-like;
    ...)"``; the first unit word found wins. Raises when no unit can be read, so a file in
    unknown units is never silently taken as metres.
    """
    match = re.search(r"(?<![a-z])(mm|cm|m|metres|meters)(?![a-z])", units.lower())
    if match is None:
        raise RecordingError(f"cannot tell the unit of {units!r}; pass metres_per_unit explicitly")
    return {"mm": 0.001, "cm": 0.01}.get(match.group(1), 1.0)


def _fail(path: Path, where: str, problem: str) -> RecordingError:
    return RecordingError(f"{path}: {where}: {problem}")


def _number(value: Any, path: Path, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(path, where, f"{name} must be a finite number, got {value!r}")
    return float(value)


def _id_list(value: Any, path: Path, where: str, name: str) -> list[int]:
    if not isinstance(value, list) or not all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    ):
        raise _fail(path, where, f"{name} must be a list of integer ids, got {value!r}")
    return list(value)


def _parse_frame(raw: Any, position: int, path: Path) -> RecordedFrame:
    where = f"frame {position}"
    if not isinstance(raw, dict):
        raise _fail(path, where, f"a frame must be an object, got {type(raw).__name__}")
    if "index" in raw:
        where = f"frame {position} (index {raw['index']!r})"
    for key in ("index", "persons", "groups"):
        if key not in raw:
            raise _fail(path, where, f"missing key {key!r}")
    index = raw["index"]
    if not isinstance(index, int) or isinstance(index, bool):
        raise _fail(path, where, f"index must be an integer, got {index!r}")
    persons = raw["persons"]
    if not isinstance(persons, list):
        raise _fail(path, where, "persons must be a list")
    ids, xy, theta = [], [], []
    for k, person in enumerate(persons):
        if not isinstance(person, dict):
            raise _fail(path, where, f"persons[{k}] must be an object")
        for key in ("id", "x", "y", "theta"):
            if key not in person:
                raise _fail(path, where, f"persons[{k}] lacks {key!r}")
        pid = person["id"]
        if not isinstance(pid, int) or isinstance(pid, bool):
            raise _fail(path, where, f"persons[{k}].id must be an integer, got {pid!r}")
        ids.append(pid)
        xy.append(
            (
                _number(person["x"], path, where, f"persons[{k}].x"),
                _number(person["y"], path, where, f"persons[{k}].y"),
            )
        )
        theta.append(_number(person["theta"], path, where, f"persons[{k}].theta"))
    if len(set(ids)) != len(ids):
        raise _fail(path, where, f"duplicate person ids {sorted(ids)}")
    groups_raw = raw["groups"]
    if not isinstance(groups_raw, list):
        raise _fail(path, where, "groups must be a list of lists of ids")
    groups = [_id_list(g, path, where, f"groups[{k}]") for k, g in enumerate(groups_raw)]
    for k, g in enumerate(groups):
        if len(g) < 2:
            raise _fail(path, where, f"groups[{k}] = {g} has fewer than 2 members")
    members = [i for g in groups for i in g]
    if len(set(members)) != len(members):
        raise _fail(path, where, "a person belongs to more than one group")
    singletons = _id_list(raw.get("singletons", []), path, where, "singletons")
    not_observed = _id_list(raw.get("gt_ids_not_observed", []), path, where, "gt_ids_not_observed")
    known = set(ids) | set(not_observed)
    unknown = sorted(set(members) - known)
    if unknown:
        raise _fail(path, where, f"group members {unknown} are neither persons nor not-observed")
    timestamp = raw.get("timestamp", index)
    return RecordedFrame(
        index=index,
        timestamp=_number(timestamp, path, where, "timestamp"),
        ids=np.array(ids, dtype=int),
        xy=np.array(xy, dtype=float).reshape(-1, 2),
        theta=np.array(theta, dtype=float),
        groups=groups,
        singletons=singletons,
        not_observed=not_observed,
    )


def load_recording(path: str | Path) -> Recording:
    """Read and validate one sequence file in the shared schema."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except json.JSONDecodeError as err:
        raise RecordingError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(raw, dict):
        raise RecordingError(f"{path}: the top level must be an object")
    for key in ("dataset", "sequence", "units", "frames"):
        if key not in raw:
            raise RecordingError(f"{path}: missing top-level key {key!r}")
    if not isinstance(raw["frames"], list):
        raise RecordingError(f"{path}: frames must be a list")
    fov = raw.get("fov")
    if fov is not None:
        if not isinstance(fov, list) or len(fov) != 4:
            raise RecordingError(f"{path}: fov must be [xmin, ymin, xmax, ymax] or null")
        fov = tuple(_number(v, path, "fov", "fov value") for v in fov)
    frames = [_parse_frame(fr, k, path) for k, fr in enumerate(raw["frames"])]
    return Recording(
        path=path,
        dataset=str(raw["dataset"]),
        sequence=str(raw["sequence"]),
        units=str(raw["units"]),
        orientation=str(raw.get("orientation", "")),
        params=dict(raw.get("params") or {}),
        fov=fov,
        frames=frames,
    )


def load_recorded_frame(path: str | Path, frame: int) -> tuple[Recording, RecordedFrame]:
    """The recording at ``path`` and its frame whose ``index`` is ``frame``."""
    recording = load_recording(path)
    return recording, recording.frame(int(frame))


def ospace_center(positions: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """O-space centre [m] of an annotated group: the mean of the members' votes.

    Each member votes for the point a stride in front of them (GCFF's rule); the stride is the
    members' mean distance to their centroid (at least ``OSPACE_STRIDE_MIN``). For a ring whose
    members face inward the votes average to the centroid; for side-by-side pairs they land in
    front of the pair, where their shared space is.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    centroid = positions.mean(axis=0)
    stride = max(float(np.mean(np.hypot(*(positions - centroid).T))), OSPACE_STRIDE_MIN)
    facing = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    return np.mean(positions + stride * facing, axis=0)


def _recorded_settings(config: dict[str, Any]) -> dict[str, Any]:
    settings = config["scene"]["recorded"]
    if not isinstance(settings, dict):
        raise ValueError(
            'config scene.recorded must be {"path": FILE, "frame": N}, got ' + repr(settings)
        )
    unknown = sorted(set(settings) - set(RECORDED_KEYS))
    if unknown:
        raise KeyError(
            f"unknown config key(s) scene.recorded.{unknown}; known: {', '.join(RECORDED_KEYS)}"
        )
    if "path" not in settings or "frame" not in settings:
        raise ValueError('config scene.recorded needs "path" and "frame"')
    return settings


def scene_from_recording(config: dict[str, Any], rng: np.random.Generator) -> Any:
    """A scene of one recorded frame: ``config["scene"]["recorded"] = {"path", "frame"}``.

    People stand at the recorded positions (converted to metres and shifted so the room spans
    ``0..room_size``) facing their recorded orientation (the data's head orientation becomes
    the body yaw, head offset 0). Each annotated group becomes a :class:`GroupTruth` whose
    o-space centre is :func:`ospace_center`, whose kind is :func:`formations.recognise`'s
    answer (``"other"`` when no known shape fits) and whose joining spots are computed as for
    generated scenes. People in no group are ``"alone"``. The room is the recorded people's
    extent united with the field of view, plus ``margin`` [m] (default
    ``DEFAULT_ROOM_MARGIN``) on every side. The robot start is drawn by the same code as for
    generated scenes. Optional keys: ``metres_per_unit`` (else read from the file's units),
    ``margin``.
    """
    from fjoin_env.scene import ALONE, MEMBER, Scene, _SceneBuilder

    settings = _recorded_settings(config)
    recording, fr = load_recorded_frame(settings["path"], settings["frame"])
    scale = settings.get("metres_per_unit")
    scale = metres_per_unit(recording.units) if scale is None else float(scale)
    if not scale > 0:
        raise ValueError(f"config scene.recorded.metres_per_unit must be > 0, got {scale}")
    margin = float(settings.get("margin", DEFAULT_ROOM_MARGIN))
    where = f"{recording.path}: frame {fr.index}"
    if fr.n_people == 0:
        raise RecordingError(f"{where}: no people to place")
    position_of = {int(pid): k for k, pid in enumerate(fr.ids)}
    groups_seen = [[position_of[i] for i in g if i in position_of] for g in fr.groups]
    groups_seen = [g for g in groups_seen if len(g) >= 2]
    if not groups_seen:
        raise RecordingError(f"{where}: no observed group of two or more people to join")

    xy = fr.xy * scale
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    if recording.fov is not None:
        fov = np.asarray(recording.fov) * scale
        lo, hi = np.minimum(lo, fov[:2]), np.maximum(hi, fov[2:])
    origin = lo - margin
    room = np.maximum(hi - lo + 2.0 * margin, MIN_ROOM_SIZE)
    origin -= (room - (hi - lo + 2.0 * margin)) / 2.0  # centre the people in an enlarged room
    positions = xy - origin
    yaw = np.array([wrap_angle(float(a)) for a in fr.theta])

    room_config = copy.deepcopy(config)
    room_config["room"]["size"] = [float(room[0]), float(room[1])]
    builder = _SceneBuilder(room_config, rng)
    robot_radius = builder.robot_radius
    group_of = np.full(fr.n_people, -1, dtype=int)
    truths: list[F.GroupTruth] = []
    for g_index, members in enumerate(groups_seen):
        idx = np.array(members, dtype=int)
        center = ospace_center(positions[idx], yaw[idx])
        kind = F.recognise(positions[idx], yaw[idx], center)
        spots = F.joining_spots(positions[idx], center, robot_radius=robot_radius)
        join_yaw = math.atan2(spots[0, 1] - center[1], spots[0, 0] - center[0])
        truth = F.make_truth(kind, idx, positions[idx], center, join_yaw, robot_radius)
        truth.extras["recorded_ids"] = [int(fr.ids[k]) for k in idx]
        truths.append(truth)
        group_of[idx] = g_index
        outer = float(np.max(np.hypot(*(positions[idx] - center).T))) + builder.person_radius
        builder.rings.append((center, outer))
    # The robot start is drawn by the generated scenes' own code, fed with this room's people.
    builder.groups = truths
    builder.positions = [p for p in positions]
    target = builder._choose_target_and_start()
    n = fr.n_people
    return Scene(
        positions=positions,
        body_yaw=yaw,
        head_offset=np.zeros(n),
        velocities=np.zeros((n, 2)),
        roles=[MEMBER if group_of[k] >= 0 else ALONE for k in range(n)],
        group_of=group_of,
        appearances=[sample_appearance(rng) for _ in range(n)],
        groups=truths,
        obstacles=builder._walls(),
        room_size=(float(room[0]), float(room[1])),
        robot_start=builder.robot_start,
        target_group=target,
        ids=fr.ids.copy(),
        source={
            "path": str(recording.path),
            "dataset": recording.dataset,
            "sequence": recording.sequence,
            "frame": fr.index,
            "metres_per_unit": scale,
            "origin": [float(origin[0]), float(origin[1])],  # [m] data frame -> room frame
        },
    )
