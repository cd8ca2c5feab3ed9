"""Where each detected person stands and which way they face, in the robot frame.

From a pose's keypoints and the camera's intrinsics and mounting:

* **Position.** With a depth image, the confident torso keypoints (shoulders, hips, then
  the head) are back-projected at their pixel's depth and pushed ``SURFACE_TO_CENTRE``
  further along the ray (depth sees the body's front surface, not its axis); the ground
  position is their median. Without depth (or where it is missing), the ankles' rays meet
  the floor (z = ``ANKLE_HEIGHT``); failing that the hips' rays meet ``HIP_HEIGHT``.
* **Orientation.** The facing is perpendicular to the line from the right to the left
  shoulder (COCO's left and right are the person's own), measured in 3D where there is
  depth and on the ground plane otherwise, with the hips as a second opinion; in profile,
  where one shoulder is hidden, from the ear to the nose; with no usable line, toward the
  camera when the face is seen and away from it when it is not.

Robot frame: x forward, y left, z up, metres; angles counter-clockwise from x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fjoin_env.frames import CameraIntrinsics, CameraPose
from perception.keypoints import KEYPOINT_INDEX, Pose

SURFACE_TO_CENTRE = 0.10  # [m] from the body's visible surface to its axis
ANKLE_HEIGHT = 0.08  # [m]
HIP_HEIGHT = 0.90  # [m] a typical adult's, used only without depth and ankles
MIN_SCORE = 0.3  # keypoints below this score are not trusted for geometry
MIN_LINE = 0.12  # [m] shortest shoulder or hip line that gives a direction
SHOULDER_WIDTH = 0.38  # [m] a typical adult's, for the foreshortening of the shoulder line
HIP_WIDTH = 0.30  # [m]
DEPTH_STEP = 0.05  # [m] a depth difference across the torso smaller than this says nothing

_NOSE = KEYPOINT_INDEX["nose"]
_EYES = (KEYPOINT_INDEX["left_eye"], KEYPOINT_INDEX["right_eye"])
_EARS = (KEYPOINT_INDEX["left_ear"], KEYPOINT_INDEX["right_ear"])
_SHOULDERS = (KEYPOINT_INDEX["left_shoulder"], KEYPOINT_INDEX["right_shoulder"])
_HIPS = (KEYPOINT_INDEX["left_hip"], KEYPOINT_INDEX["right_hip"])
_ANKLES = (KEYPOINT_INDEX["left_ankle"], KEYPOINT_INDEX["right_ankle"])
_TORSO = _SHOULDERS + _HIPS
_HEAD = (_NOSE,) + _EYES + _EARS
_BODY = np.array(_TORSO + _HEAD)  # what a depth position is read from
# Constants met by arrays every frame, as 0-d float64 arrays: the same numbers (the same loops
# run) without numpy converting a Python scalar at each call.
_MIN_SCORE, _MIN_DEPTH = np.array(MIN_SCORE), np.array(0.05)
_SURFACE_TO_CENTRE, _ZERO, _TWO, _INF = (np.array(v) for v in (SURFACE_TO_CENTRE, 0.0, 2.0, np.inf))


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the robot (its extrinsic calibration)."""

    height: float = 1.2  # [m] above the floor
    forward: float = 0.0  # [m] ahead of the robot's centre
    pitch: float = 0.0  # [rad] positive looks down

    @property
    def pose(self) -> CameraPose:
        """The camera's pose in the robot frame."""
        return CameraPose(position=(self.forward, 0.0, self.height), yaw=0.0, pitch=self.pitch)

    @classmethod
    def from_camera_config(cls, config: dict) -> CameraMount:
        """The mount of an ``fjoin_env.camera`` config (defaults filled in)."""
        from fjoin_env.camera import camera_config

        cfg = camera_config(config)
        return cls(
            float(cfg["mount_height"]),
            float(cfg["mount_forward"]),
            math.radians(float(cfg["pitch_deg"])),
        )


@dataclass
class PersonEstimate:
    """One person as perception sees them, in the robot frame."""

    position: np.ndarray  # (2,) [m]
    yaw: float  # [rad] body facing
    confidence: float  # 0..1, the pose's score scaled by how the estimate was made
    source: str  # "depth", "ankles", "hips": where the position came from
    pose: Pose
    # [rad] the learned facing relative to the line of sight (0: facing the camera), as the
    # orientation regressor gave it; None when the geometric rules decided the facing.
    view_yaw: float | None = None
    # The pose's perception.features.single_pose_encoding (the regressor's input), kept for
    # the classifiers that read the same encoding; None without the learned facing.
    pose_encoding: np.ndarray | None = None
    # The pose's box as perception.features.pose_boxes gives it (the encoding's), likewise.
    pose_box: np.ndarray | None = None


_SOURCE_WEIGHT = {"depth": 1.0, "ankles": 0.8, "hips": 0.5}  # confidence of each position source
_ENCODER: list[Any] = []  # perception.features.single_pose_encoding_and_boxes, once imported


def _single_pose_encoding_and_boxes() -> Any:
    # Imported on first use (perception.features pulls in scikit-learn, which the geometric
    # rules do not need), then kept: the import statement costs a few microseconds a frame.
    if not _ENCODER:
        from perception.features import single_pose_encoding_and_boxes

        _ENCODER.append(single_pose_encoding_and_boxes)
    return _ENCODER[0]


def _masked_median(values: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Median over axis 1 of ``values (n, k, c)`` where ``mask (n, k)``, NaN where none is,
    and each row's count of masked values. The masked values must be finite.

    The same numbers as ``np.median`` of each row's masked values: the middle of the sorted
    values, the mean of the two middle ones for an even count."""
    ordered = np.where(mask[..., None], values, _INF)  # masked go last once sorted
    ordered.sort(axis=1)  # in place: np.sort's wrapper would copy the fresh array first
    count = np.add.reduce(mask, axis=1)
    rows = np.arange(len(values))
    low = ordered[rows, np.maximum(count - 1, 0) // 2]
    high = ordered[rows, count // 2]
    # A row with nothing masked reads inf twice (inf, no warning) and is NaN below; finite
    # masked values give finite means: no np.errstate needed (it costs more than the sum).
    median = (low + high) / _TWO
    counts = count.tolist()
    if 0 in counts:  # rare: the usual frame has every row masked somewhere
        median[count == 0] = np.nan
    return median, counts


def _rotation(pitch: float) -> np.ndarray:
    # Robot-to-camera rotation for a camera looking along the robot's x axis (see
    # fjoin_env.camera.camera_rotation with yaw 0): rows are camera right, down, forward.
    cp, sp = math.cos(pitch), math.sin(pitch)
    return np.array([[0.0, -1.0, 0.0], [-sp, 0.0, -cp], [cp, 0.0, -sp]])


def _side_score(kp: np.ndarray, right: bool) -> float:
    """How well one side of the head is seen (ear and eye scores)."""
    k = 1 if right else 0
    return float(np.nan_to_num(kp[_EARS[k], 2]) + np.nan_to_num(kp[_EYES[k], 2]))


class GroundProjector:
    """Back-projects keypoints into the robot frame for one camera.

    ``orientation``: a fitted :class:`perception.features.OrientationRegressor` (the facing
    relative to the line of sight, learned from simulated keypoints by ``fjoin train
    perception``); without it the geometric rules above decide.
    """

    def __init__(
        self, intrinsics: CameraIntrinsics, mount: CameraMount, orientation: Any = None
    ) -> None:
        self.intrinsics = intrinsics
        self.mount = mount
        self.orientation = orientation
        self.rot = _rotation(mount.pitch)
        self.origin = np.array([mount.forward, 0.0, mount.height])
        self._origin_xy = self.origin[:2].copy()  # read every frame: sliced once

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    @intrinsics.setter
    def intrinsics(self, intrinsics: CameraIntrinsics) -> None:
        # The principal point and focal lengths as arrays for :meth:`rays`, set with them.
        self._intrinsics = intrinsics
        self._principal = np.array([intrinsics.cx, intrinsics.cy], dtype=float)
        self._focal = np.array([intrinsics.fx, intrinsics.fy], dtype=float)

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Robot-frame directions (n, 3) of pixels (n, 2), scaled so camera depth is 1."""
        cam = np.empty((len(uv), 3))
        cam[:, :2] = (uv - self._principal) / self._focal  # (u - cx) / fx, (v - cy) / fy
        cam[:, 2] = 1.0
        return cam @ self.rot

    def with_depth(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Robot-frame points (n, 3) of pixels at their camera depths [m]."""
        return self.origin + self.rays(uv) * depth[:, None]

    def on_plane(self, uv: np.ndarray, height: float) -> np.ndarray:
        """Where the pixels' rays meet the horizontal plane ``z = height``; NaN if never."""
        rays = self.rays(uv)
        drop = rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (height - self.origin[2]) / drop
        t = np.where((t > 0) & np.isfinite(t), t, np.nan)
        return self.origin + rays * t[:, None]

    def estimate_all(
        self, poses: list[Pose], depth: np.ndarray | None = None
    ) -> list[PersonEstimate]:
        """:meth:`estimate` for every pose (those with nothing usable are left out).

        With the learned facing, the positions of all poses are found at once
        (:meth:`positions`, the same rules as :meth:`estimate`) and the regressor is called
        once for everyone; without it, pose by pose.
        """
        if self.orientation is None:
            return [e for e in (self.estimate(p, depth, learned=False) for p in poses) if e]
        if not poses:
            return []
        allkp = np.array([p.keypoints for p in poses])  # np.stack, without its wrapper
        centres, sources = self.positions(allkp, depth)
        keep = [i for i, src in enumerate(sources) if src]
        if not keep:
            return []
        kept = allkp if len(keep) == len(poses) else allkp[keep]
        encoding = boxes = None
        if hasattr(self.orientation, "predict_encoded"):
            encoding, boxes = _single_pose_encoding_and_boxes()(kept)
            relative = self.orientation.predict_encoded(encoding)
        else:
            relative = self.orientation.predict(kept)
        people = []
        # Python floats for the per-person scalars (the same numbers as numpy's scalars).
        origin_x, origin_y = float(self.origin[0]), float(self.origin[1])
        xy = centres.tolist()
        for k, (i, rel) in enumerate(zip(keep, relative.tolist(), strict=True)):
            x, y = xy[i]
            to_camera = math.atan2(origin_y - y, origin_x - x)
            people.append(
                PersonEstimate(
                    centres[i],
                    math.remainder(to_camera + rel, 2 * math.pi),
                    _SOURCE_WEIGHT[sources[i]] * float(poses[i].score),
                    sources[i],
                    poses[i],
                    rel,
                    None if encoding is None else encoding[k],
                    None if boxes is None else boxes[k],
                )
            )
        return people

    def positions(
        self, keypoints: np.ndarray, depth: np.ndarray | None = None
    ) -> tuple[np.ndarray, list[str]]:
        """Ground positions ``(n, 2)`` [m] of poses ``(n, 17, 3)`` and where each came from
        (``"depth"``, ``"ankles"``, ``"hips"``, or ``""`` with a NaN position: nothing usable),
        as :meth:`estimate` finds them, vectorised over the poses."""
        kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, 17, 3)
        n = len(kp)
        if depth is not None and n:
            h, w = depth.shape
            # Only the body keypoints a depth position reads; the whole pose's usable
            # keypoints only for a pose without depth (the same test either way).
            body = kp[:, _BODY]  # (n, 9, 3)
            body_ok = np.logical_and.reduce(np.isfinite(body), axis=2) & (
                body[:, :, 2] >= _MIN_SCORE
            )
            uv = np.where(body_ok[..., None], body[:, :, :2], _ZERO)  # (n, 9, 2)
            # Pixel columns and rows at once, clipped to the image (np.clip's Python wrapper
            # costs more than the two ufuncs it calls).
            pixel = np.minimum(np.maximum(uv.astype(int), 0), (w - 1, h - 1))
            d = depth[pixel[..., 1], pixel[..., 0]].astype(float)
            good = body_ok & np.isfinite(d) & (d > _MIN_DEPTH)
            rays = self.rays(uv.reshape(-1, 2)).reshape(n, len(_BODY), 3)[..., :2]
            # Depth sees the surface: the axis lies a little further along each ray.
            length = np.sqrt(np.add.reduce(rays * rays, axis=2, keepdims=True))
            axis = (self._origin_xy + rays * d[..., None]) + _SURFACE_TO_CENTRE * (rays / length)
            centres, counts = _masked_median(axis, good)  # NaN where no depth
            sources = ["depth" if c else "" for c in counts]
            if "" not in sources:  # the usual frame: every pose placed from depth
                return centres, sources
        else:
            centres = np.full((n, 2), np.nan)
            sources = [""] * n
        ok = np.logical_and.reduce(np.isfinite(kp), axis=2) & (kp[:, :, 2] >= MIN_SCORE)
        seen = np.logical_or.reduce(ok, axis=1).tolist()
        for i in range(n):
            if not sources[i] and seen[i]:
                centre, source = self._plane_position(kp[i], ok[i])
                if centre is not None:
                    centres[i], sources[i] = centre, source
        return centres, sources

    def estimate(
        self, pose: Pose, depth: np.ndarray | None = None, learned: bool = True, facing: bool = True
    ) -> PersonEstimate | None:
        """Ground position and facing of one pose; ``None`` when nothing usable is seen.

        ``facing=False`` leaves the facing at 0 for the caller to fill in.
        """
        if learned and self.orientation is not None:
            found = self.estimate_all([pose], depth)
            return found[0] if found else None
        kp = pose.keypoints
        ok = np.isfinite(kp).all(axis=1) & (kp[:, 2] >= MIN_SCORE)
        if not ok.any():
            return None
        points = np.full((17, 3), np.nan)
        source = ""
        if depth is not None:
            points = self._depth_points(kp, ok, depth)
            body = [j for j in _TORSO + _HEAD if np.isfinite(points[j]).all()]
            if body:
                # Depth sees the surface: the axis lies a little further along each ray.
                rays = self.rays(kp[body, :2])
                flat = rays[:, :2] / np.linalg.norm(rays[:, :2], axis=1, keepdims=True)
                centre = np.median(points[body, :2] + SURFACE_TO_CENTRE * flat, axis=0)
                source = "depth"
        if not source:
            on_plane, source = self._plane_position(kp, ok)
            if on_plane is None:
                return None
            centre = on_plane
        yaw = self._facing(kp, ok, depth, centre) if facing else 0.0
        return PersonEstimate(
            np.asarray(centre, dtype=float),
            yaw,
            _SOURCE_WEIGHT[source] * float(pose.score),
            source,
            pose,
        )

    def _depth_points(self, kp: np.ndarray, ok: np.ndarray, depth: np.ndarray) -> np.ndarray:
        h, w = depth.shape
        points = np.full((17, 3), np.nan)
        idx = np.flatnonzero(ok)
        cols = np.clip(kp[idx, 0].astype(int), 0, w - 1)
        rows = np.clip(kp[idx, 1].astype(int), 0, h - 1)
        d = depth[rows, cols].astype(float)
        good = np.isfinite(d) & (d > 0.05)
        if good.any():
            points[idx[good]] = self.with_depth(kp[idx[good], :2], d[good])
        return points

    def _plane_position(self, kp: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray | None, str]:
        planes = ((_ANKLES, ANKLE_HEIGHT, "ankles"), (_HIPS, HIP_HEIGHT, "hips"))
        for joints, height, name in planes:
            use = [j for j in joints if ok[j]]
            if use:
                hits = self.on_plane(kp[use, :2], height)
                hits = hits[np.isfinite(hits).all(axis=1)]
                if len(hits):
                    return hits[:, :2].mean(axis=0), name
        return None, ""

    def _facing(
        self, kp: np.ndarray, ok: np.ndarray, depth: np.ndarray | None, centre: np.ndarray
    ) -> float:
        to_camera = math.atan2(self.origin[1] - centre[1], self.origin[0] - centre[0])
        away = math.remainder(to_camera + math.pi, 2 * math.pi)
        face_seen = bool(ok[_NOSE] or ok[_EYES[0]] or ok[_EYES[1]])
        range_m = math.hypot(centre[0] - self.origin[0], centre[1] - self.origin[1])
        directions = []
        for (left, right), hip_side in ((_SHOULDERS, _HIPS), (_HIPS, _SHOULDERS)):
            if not (ok[left] and ok[right]):
                continue
            lateral = (kp[left, 0] - kp[right, 0]) * range_m / self.intrinsics.fx
            dz = None
            if depth is not None:
                zl = self._inner_depth(kp, left, hip_side[0], right, depth, range_m)
                zr = self._inner_depth(kp, right, hip_side[1], left, depth, range_m)
                if zl is not None and zr is not None and abs(zl - zr) > DEPTH_STEP:
                    dz = zl - zr
            if dz is None:
                # No usable depth difference: the line's turn out of the image plane follows
                # from its foreshortening, and which way it turns from which side of the head
                # is seen better (the side turned toward the camera).
                width = SHOULDER_WIDTH if left in _SHOULDERS else HIP_WIDTH
                turned = math.sqrt(max(0.0, width**2 - lateral**2))
                right_turned_in = _side_score(kp, right=True) > _side_score(kp, right=False)
                dz = turned if right_turned_in else -turned
            if math.hypot(lateral, dz) >= MIN_LINE / 2:
                # Camera x (right) is the robot's -y, camera z (ahead) its x; the person's
                # left lies 90 deg counter-clockwise of their facing.
                bearing = math.atan2(centre[1] - self.origin[1], centre[0] - self.origin[0])
                local = math.atan2(-dz, -lateral)
                directions.append(local + bearing)
        if directions:
            return math.atan2(
                sum(math.sin(a) for a in directions), sum(math.cos(a) for a in directions)
            )
        left_seen = ok[_SHOULDERS[0]] or ok[_HIPS[0]] or ok[_EARS[0]]
        right_seen = ok[_SHOULDERS[1]] or ok[_HIPS[1]] or ok[_EARS[1]]
        if left_seen != right_seen:
            # In profile the side that is seen is the side turned to the camera.
            side = -math.pi / 2 if left_seen else math.pi / 2
            return math.remainder(to_camera + side, 2 * math.pi)
        return to_camera if face_seen else away

    def _inner_depth(
        self, kp: np.ndarray, joint: int, below: int, across: int, depth: np.ndarray, range_m: float
    ) -> float | None:
        """Depth [m] of the torso just inside a shoulder or hip (the joint itself lies on the
        body's outline, where the depth may be the background's)."""
        u, v = kp[joint, 0], kp[joint, 1]
        du = 0.2 * (kp[across, 0] - u)
        dv = 0.2 * (kp[below, 1] - v) if np.isfinite(kp[below, 1]) else 0.0
        h, w = depth.shape
        c = int(min(max(u + du, 0), w - 1))
        r = int(min(max(v + dv, 0), h - 1))
        patch = depth[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2].astype(float).ravel()
        body = patch[(patch > 0.05) & (np.abs(patch - range_m) < 0.6)]
        return float(np.median(body)) if body.size else None
