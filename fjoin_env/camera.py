"""The robot's ego camera: a pinhole camera that renders what the robot sees, fast.

:class:`EgoCamera` renders a :class:`~fjoin_env.scene.Scene` from the robot's camera into an
:class:`~fjoin_env.frames.EgoFrame`: an RGB image (``uint8``, H x W x 3), a depth image
(``float32`` [m] along the optical axis, 0 where nothing was hit), a person-instance image
(``uint8``, 0 = nobody, ``k`` = ``person_ids[k - 1]``), the intrinsics, the camera pose, the
3D keypoints of everyone drawn and which of their keypoints the image shows. The defaults
model the paper's set-up: an Intel RealSense colour stream (640 x 480, about 69 deg
horizontal field of view) on a Double2 robot, mounted about 1.2 m above the floor, looking
at groups 2-5 m away.

How it draws (OpenCV on one core: about 1.5 ms a frame for four or five people 2-5 m away at
640 x 480 on the development machine; ``examples/ego_frame.py --bench`` measures it; call
``cv2.setNumThreads(1)`` first, OpenCV's own threads only slow these small operations down):

- Background: the floor and, in a walled room, the ceiling depend only on the image row for a
  camera without roll, so their RGB is built once per lighting and copied each frame; the
  floor's exact depth is built once per camera. In a walled room the depth of floor, walls and
  ceiling (a continuous surface seen from inside) is ray-cast exactly on a coarse grid
  (``depth_grid`` px) and upsampled bilinearly: exact at the samples, within about 1 cm for
  95 % of the pixels; the walls' RGB is drawn as polygons.
- People (the articulated skeleton of :mod:`fjoin_env.skeleton`) as solid parts: an elliptic
  torso, capsule limbs (one convex polygon each), neck, hands, feet and a cup, a head disc
  with hair at the back and, only on the side turned to the camera, eyes, nose, mouth and
  ears, so that front, profile and back look different. Clutter: tables as boxes, plants as
  a pot and foliage, walls other than the room's as tall boxes. Every part has one depth
  value (its surface nearest the camera along its centre) and is drawn into all three images
  with :func:`cv2.fillConvexPoly` or :func:`cv2.circle` at whole-pixel vertices.
- Occlusion by the painter's algorithm, far to near, per body part and per object face.
  Geometry behind the near plane is clipped in camera coordinates before projecting.
- Lighting (:class:`Lighting`, meant per episode: exposure gain, colour tint, ambient share
  and a light direction for the shading) times a small per-frame exposure jitter, then sensor
  noise from a fixed noise texture shifted by a random offset. Every per-frame draw comes
  from the ``rng`` passed to :meth:`EgoCamera.render` (nine integers per frame).
- What does not change between frames is kept: the scene's clutter as arrays, the
  background per lighting and exposure step, each appearance's body at rest and gesture
  cycle (:mod:`fjoin_env.skeleton`).

Frames: world coordinates as in :mod:`fjoin_env.geometry` (metres, z up). Camera coordinates
(only inside this module and in :mod:`fjoin_env.frames`' conventions): x right, y down, z
forward along the optical axis. Image coordinates: u to the right, v down, origin at the
top-left pixel's corner, so pixel ``(row, col)`` covers ``u in [col, col + 1)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import repeat
from operator import itemgetter
from typing import Any, cast, overload

import cv2
import numpy as np

from fjoin_env.body import Appearance
from fjoin_env.config import merge_config
from fjoin_env.frames import CameraIntrinsics, CameraPose, EgoFrame
from fjoin_env.scene import Obstacle, Scene
from fjoin_env.skeleton import (
    HAIR,
    HAIR_DRAWN,
    HEAD,
    HEAD_DRAWN,
    LEFT_HAND,
    MOUTH_LEFT,
    MOUTH_RIGHT,
    N_KEYPOINTS,
    RIGHT_HAND,
    SEGMENT_INDEX,
    SEGMENTS,
    TORSO_BOTTOM,
    TORSO_TOP,
    BodyGeometry,
    articulate,
)

SHIFT = 0  # fixed-point bits for OpenCV: whole pixels are 6 % faster to fill than 1/16 px
_ONE = float(1 << SHIFT)
_LINE = cv2.LINE_8  # anti-aliasing would blend instance ids and depths at part edges
MAX_INSTANCES = 255  # instance ids are uint8

_CUP_RGB = (235.0, 232.0, 225.0)
_EYE_RGB = (40.0, 30.0, 30.0)
_MOUTH_RGB = (150.0, 70.0, 70.0)
_TABLE_RGB = ((150, 105, 65), (120, 85, 55), (185, 150, 110), (90, 90, 95))
_POT_RGB = (170, 95, 60)
_FOLIAGE_RGB = ((60, 120, 50), (45, 100, 60), (85, 140, 55))
_SKIRTING = 0.10  # [m] height of the darker strip at the bottom of the room's walls
_NOISE_BANDS = 4  # the sensor-noise texture covers a quarter of the image's rows
_JITTER_LEVELS = 2  # per-frame exposure jitter takes 2 * levels + 1 values (cached backgrounds)


def default_camera_config() -> dict[str, Any]:
    """The ego camera's defaults (a fresh copy each call); units in the comments."""
    return {
        "width": 640,  # [px]
        "height": 480,  # [px]
        "hfov_deg": 69.0,  # [deg] horizontal field of view (RealSense colour stream)
        "mount_height": 1.2,  # [m] optical centre above the floor (RealSense on a Double2)
        "mount_forward": 0.0,  # [m] optical centre ahead of the robot's centre
        "pitch_deg": 6.0,  # [deg] downward tilt, so people 2 m away are seen head to foot
        "near": 0.1,  # [m] near clipping plane
        "max_depth": 20.0,  # [m] farther surfaces read as 0 (no return), like a depth sensor
        "exposure": [0.8, 1.2],  # [-] range of the per-episode exposure gain
        "exposure_jitter": 0.03,  # [-] largest per-frame exposure change (auto-exposure)
        "tint": 0.06,  # [-] largest per-channel colour cast of the light (relative)
        "ambient": [0.45, 0.75],  # [-] range of the ambient share of the shading
        "light_elevation_deg": [30.0, 80.0],  # [deg] range of the main light's elevation
        "noise_std": 3.0,  # [grey levels] std of the RGB sensor noise; 0 turns it off
        "depth_noise": 0.0,  # [-] relative std of depth noise (a RealSense: ~0.01 at 2 m)
        "noise_seed": 0,  # seed of the fixed noise texture; per-frame shifts come from rng
        "depth_grid": 8,  # [px] spacing of the exact depth samples of a walled room
        "floor_rgb": [150, 132, 110],  # RGB
        "wall_rgb": [200, 196, 186],  # RGB
        "ceiling_rgb": [228, 228, 222],  # RGB
        "backdrop_rgb": [170, 180, 192],  # RGB above the horizon when there are no walls
    }


def camera_config(override: dict[str, Any] | None = None) -> dict[str, Any]:
    """Merge a partial camera config over the defaults and validate it."""
    return validate_camera_config(merge_config(default_camera_config(), override, "camera"))


def validate_camera_config(config: dict[str, Any]) -> dict[str, Any]:
    """Check a full camera config; raise ``ValueError``/``KeyError`` naming the key."""
    known = default_camera_config()
    for key in config:
        if key not in known:
            raise KeyError(f"unknown config key 'camera.{key}'; known: {', '.join(sorted(known))}")
    for key in known:
        if key not in config:
            raise KeyError(f"config key 'camera.{key}' is missing")

    def number(key: str, lo: float, hi: float, integer: bool = False) -> float:
        value = config[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"config camera.{key} must be a number, got {value!r}")
        if integer and int(value) != value:
            raise ValueError(f"config camera.{key} must be a whole number, got {value!r}")
        if not (lo <= value <= hi) or not math.isfinite(value):
            raise ValueError(f"config camera.{key} must be in [{lo}, {hi}], got {value!r}")
        return float(value)

    def span(key: str, lo: float, hi: float) -> None:
        value = config[key]
        try:
            a, b = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"config camera.{key} must be [min, max], got {value!r}") from None
        if not (lo <= a <= b <= hi):
            raise ValueError(
                f"config camera.{key} must be [min, max] with {lo} <= min <= max <= {hi}, "
                f"got {value!r}"
            )

    def colour(key: str) -> None:
        value = config[key]
        try:
            ok = len(value) == 3 and all(0 <= float(c) <= 255 for c in value)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"config camera.{key} must be 3 values 0-255 (RGB), got {value!r}")

    number("width", 16, 4096, integer=True)
    number("height", 16, 4096, integer=True)
    number("hfov_deg", 10.0, 170.0)
    number("mount_height", 0.05, 5.0)
    number("mount_forward", -2.0, 2.0)
    number("pitch_deg", -80.0, 80.0)
    near = number("near", 1e-3, 10.0)
    if number("max_depth", 0.0, 1e4) <= near:
        raise ValueError("config camera.max_depth must be larger than camera.near")
    span("exposure", 0.05, 10.0)
    number("exposure_jitter", 0.0, 0.5)
    number("tint", 0.0, 0.9)
    span("ambient", 0.0, 1.0)
    span("light_elevation_deg", 0.0, 90.0)
    number("noise_std", 0.0, 128.0)
    number("depth_noise", 0.0, 1.0)
    number("noise_seed", 0, 2**63 - 1, integer=True)
    grid = number("depth_grid", 1, 256, integer=True)
    if grid > min(config["width"], config["height"]):
        raise ValueError("config camera.depth_grid must not exceed the image's width or height")
    for key in ("floor_rgb", "wall_rgb", "ceiling_rgb", "backdrop_rgb"):
        colour(key)
    return config


@dataclass(frozen=True)
class Lighting:
    """The light of a scene: exposure, colour cast and the main light for the shading."""

    gain: float = 1.0  # [-] exposure gain applied to every colour
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)  # [-] per-channel factors (R, G, B)
    ambient: float = 0.6  # [-] share of the light that does not depend on orientation
    azimuth: float = 0.8  # [rad] world heading the main light comes from
    elevation: float = 0.9  # [rad] height of the main light above the horizon

    def direction(self) -> np.ndarray:
        """Unit vector from a surface toward the main light (world frame)."""
        ce = math.cos(self.elevation)
        return np.array(
            [ce * math.cos(self.azimuth), ce * math.sin(self.azimuth), math.sin(self.elevation)]
        )

    @overload
    def shade(self, cos_to_light: float) -> float: ...
    @overload
    def shade(self, cos_to_light: np.ndarray) -> np.ndarray: ...
    def shade(self, cos_to_light: np.ndarray | float) -> np.ndarray | float:
        """Brightness of a surface whose normal makes this cosine with the light."""
        if isinstance(cos_to_light, float):
            diffuse = 0.3 + 0.7 * max(cos_to_light, 0.0)
        else:
            diffuse = 0.3 + 0.7 * np.maximum(cos_to_light, 0.0)
        return self.ambient + (1.0 - self.ambient) * diffuse


def camera_rotation(pose: CameraPose) -> np.ndarray:
    """World-to-camera rotation (3, 3): rows are the camera's right, down and forward axes."""
    cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
    cp, sp = math.cos(pose.pitch), math.sin(pose.pitch)
    return np.array(
        [[sy, -cy, 0.0], [-sp * cy, -sp * sy, -cp], [cp * cy, cp * sy, -sp]], dtype=float
    )


class EgoCamera:
    """A pinhole camera on the robot that renders scenes into :class:`EgoFrame` s.

    ``config``: a partial dict over :func:`default_camera_config` (unknown keys raise
    ``KeyError``). ``lighting`` is used when :meth:`render` gets none; set it once per
    episode, e.g. ``camera.lighting = camera.sample_lighting(rng)``.

    Attributes: ``config`` (the full config), ``intrinsics``, ``horizontal_fov`` and
    ``vertical_fov`` [rad], ``mount_height`` [m], ``pitch`` [rad], ``near`` [m], ``lighting``.
    """

    def __init__(self, config: dict[str, Any] | None = None) -> None:
        self.config = camera_config(config)
        cfg = self.config
        self.width = int(cfg["width"])
        self.height = int(cfg["height"])
        hfov = math.radians(float(cfg["hfov_deg"]))
        fx = 0.5 * self.width / math.tan(0.5 * hfov)
        self.intrinsics = CameraIntrinsics(
            fx=fx, fy=fx, cx=0.5 * self.width, cy=0.5 * self.height,
            width=self.width, height=self.height,
        )  # fmt: skip
        self.horizontal_fov = hfov  # [rad]
        self.vertical_fov = 2.0 * math.atan(0.5 * self.height / fx)  # [rad]
        self.mount_height = float(cfg["mount_height"])
        self.mount_forward = float(cfg["mount_forward"])
        self.pitch = math.radians(float(cfg["pitch_deg"]))
        self.near = float(cfg["near"])
        self.max_depth = float(cfg["max_depth"])
        self.lighting = Lighting()

        intr = self.intrinsics
        # Side planes of the view frustum (camera frame, unit normals pointing inside).
        planes = np.array(
            [
                [1.0, 0.0, intr.cx / intr.fx],
                [-1.0, 0.0, (self.width - intr.cx) / intr.fx],
                [0.0, 1.0, intr.cy / intr.fy],
                [0.0, -1.0, (self.height - intr.cy) / intr.fy],
            ]
        )
        self._frustum_t = (planes / np.linalg.norm(planes, axis=1, keepdims=True)).T  # (3, 4)

        # Exact floor depth: for a camera without roll it depends on the row only.
        rows = (np.arange(self.height) + 0.5 - intr.cy) / intr.fy
        drop = math.cos(self.pitch) * rows + math.sin(self.pitch)  # metres down per metre ahead
        floor = np.where(drop > 1e-9, self.mount_height / np.maximum(drop, 1e-9), 0.0)
        self._floor_row_distance = floor.copy()  # [m] unclipped, for the floor's shading
        floor[floor > self.max_depth] = 0.0
        self._floor_depth = np.ascontiguousarray(
            np.broadcast_to(floor[:, None], (self.height, self.width)), dtype=np.float32
        )
        self._row_is_floor = drop > 1e-9

        # Rays of the coarse depth grid (camera frame, z = 1) for walled rooms.
        grid = int(cfg["depth_grid"])
        self._grid_shape = (max(1, round(self.height / grid)), max(1, round(self.width / grid)))
        gh, gw = self._grid_shape
        gu = (np.arange(gw) + 0.5) * (self.width / gw)
        gv = (np.arange(gh) + 0.5) * (self.height / gh)
        uu, vv = np.meshgrid(gu, gv)
        ray_x = ((uu - intr.cx) / intr.fx).astype(np.float32)
        ray_y = (vv - intr.cy) / intr.fy
        self._grid_xr = ray_x  # the rays' sideways component (camera x, unit depth)
        # Per unit depth: forward in the horizontal plane, and the height gained.
        self._grid_w = (math.cos(self.pitch) - math.sin(self.pitch) * ray_y).astype(np.float32)
        self._grid_rise = (-math.cos(self.pitch) * ray_y - math.sin(self.pitch)).astype(np.float32)
        self._grid_exit_z: dict[float, np.ndarray] = {}
        # Output pixel (col, row) -> grid sample coordinates; sample i is at (i + 0.5) * step.
        step_x, step_y = self.width / gw, self.height / gh
        self._grid_upsample = np.array(
            [[1.0 / step_x, 0.0, 0.5 / step_x - 0.5], [0.0, 1.0 / step_y, 0.5 / step_y - 0.5]]
        )

        # Sensor noise: a fixed texture of N(0, std) raised by ``noise_bias`` so that one
        # saturating uint8 addition applies it; every colour is drawn ``noise_bias`` darker
        # to make up for it. The texture covers a band of a quarter of the image, laid on
        # each band at its own random offset: a texture four times smaller stays in the
        # cache (a full one measurably slows everything after it).
        std = float(cfg["noise_std"])
        self._noise_pad = 64
        self._bands = [
            (self.height * i // _NOISE_BANDS, self.height * (i + 1) // _NOISE_BANDS)
            for i in range(_NOISE_BANDS)
        ]
        band = max(b - a for a, b in self._bands)
        self._noise: np.ndarray | None = None
        self.noise_bias = 0  # [grey levels]
        tex_rng = np.random.default_rng(int(cfg["noise_seed"]))
        shape = (band + self._noise_pad, self.width + self._noise_pad)
        if std > 0.0:
            self.noise_bias = min(127, math.ceil(3.0 * std))
            noise = np.rint(tex_rng.normal(0.0, std, shape + (3,))) + self.noise_bias
            self._noise = np.clip(noise, 0, 2 * self.noise_bias).astype(np.uint8)
        self._depth_noise = float(cfg["depth_noise"])
        self._depth_noise_tex: np.ndarray | None = None
        if self._depth_noise > 0.0:
            self._depth_noise_tex = tex_rng.standard_normal(
                (self.height + self._noise_pad, self.width + self._noise_pad)
            ).astype(np.float32)

        self._backgrounds: dict[tuple, np.ndarray] = {}
        # Fixed-point scale and offset: OpenCV puts pixel centres at integer coordinates.
        self._fixed_scale = np.array([intr.fx, intr.fy]) * _ONE
        self._fixed_offset = np.array([intr.cx - 0.5, intr.cy - 0.5]) * _ONE
        self._fixed_size = np.array([self.width, self.height]) * _ONE
        self._fixed_scale_l = self._fixed_scale.tolist()
        self._fixed_offset_l = self._fixed_offset.tolist()
        self._face_rgb = (_darker(_EYE_RGB, self.noise_bias), _darker(_MOUTH_RGB, self.noise_bias))
        self._heights: dict[int, tuple[tuple, np.ndarray]] = {}
        self._statics: dict[int, _StaticScene] = {}

    # ------------------------------------------------------------------ geometry

    def pose_for(self, robot_x: float, robot_y: float, robot_yaw: float) -> CameraPose:
        """The camera's pose for a robot at ``(robot_x, robot_y)`` [m] heading ``robot_yaw``."""
        x, y, yaw = float(robot_x), float(robot_y), float(robot_yaw)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            raise ValueError(f"robot pose must be finite, got {(x, y, yaw)}")
        return CameraPose(
            position=(
                x + self.mount_forward * math.cos(yaw),
                y + self.mount_forward * math.sin(yaw),
                self.mount_height,
            ),
            yaw=yaw,
            pitch=self.pitch,
        )

    @staticmethod
    def to_camera(points_world: np.ndarray, pose: CameraPose) -> np.ndarray:
        """World points (..., 3) [m] in camera coordinates (x right, y down, z forward)."""
        pts = _points(points_world, "points_world")
        return (pts - np.asarray(pose.position, dtype=float)) @ camera_rotation(pose).T

    def project(
        self, points_world: np.ndarray, pose: CameraPose
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project world points (..., 3) [m]: ``(u, v, depth)``, each shaped (...).

        ``u``, ``v`` [px] are image coordinates (origin at the top-left pixel's corner, so
        the pixel is ``(int(v), int(u))``), ``depth`` [m] the distance along the optical
        axis; ``u`` and ``v`` are NaN for points not in front of the camera (depth <= 0).
        Points may project outside the image.
        """
        cam = self.to_camera(points_world, pose)
        z = cam[..., 2]
        front = z > 1e-9
        safe = np.where(front, z, 1.0)
        u = np.where(front, self.intrinsics.fx * cam[..., 0] / safe + self.intrinsics.cx, np.nan)
        v = np.where(front, self.intrinsics.fy * cam[..., 1] / safe + self.intrinsics.cy, np.nan)
        return u, v, z

    # ------------------------------------------------------------------ lighting

    def sample_lighting(self, rng: np.random.Generator) -> Lighting:
        """Draw a scene's lighting from the configured ranges."""
        cfg = self.config
        tint = float(cfg["tint"])
        factors = 1.0 + rng.uniform(-tint, tint, 3)
        return Lighting(
            gain=float(rng.uniform(*cfg["exposure"])),
            tint=(float(factors[0]), float(factors[1]), float(factors[2])),
            ambient=float(rng.uniform(*cfg["ambient"])),
            azimuth=float(rng.uniform(-math.pi, math.pi)),
            elevation=math.radians(float(rng.uniform(*cfg["light_elevation_deg"]))),
        )

    # ------------------------------------------------------------------ rendering

    def render(
        self,
        scene: Scene,
        robot_pose: Sequence[float] | np.ndarray,
        time_s: float,
        rng: np.random.Generator,
        lighting: Lighting | None = None,
    ) -> EgoFrame:
        """Render ``scene`` from a robot at ``robot_pose`` = (x [m], y [m], yaw [rad]).

        ``time_s`` [s] drives the people's idle motion; ``rng`` the per-frame exposure jitter
        and the sensor noise (nine integers per frame); ``lighting`` defaults to
        :attr:`lighting`. The returned arrays are new: a later render does not touch them.
        """
        robot = np.asarray(robot_pose, dtype=float)
        if robot.shape != (3,):
            raise ValueError(f"robot_pose must be (x, y, yaw), got shape {robot.shape}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        _check_scene(scene)
        pose = self.pose_for(robot[0], robot[1], robot[2])
        light = self.lighting if lighting is None else lighting
        draws = rng.integers(0, 1 << 30, size=1 + 2 * _NOISE_BANDS).tolist()
        level = draws[0] % (2 * _JITTER_LEVELS + 1) - _JITTER_LEVELS
        shifts = [d % self._noise_pad for d in draws[1:]]  # noise texture offsets
        oy, ox = shifts[0], shifts[1]
        gain = light.gain * (1.0 + level * float(self.config["exposure_jitter"]) / _JITTER_LEVELS)
        colour_scale = gain * np.asarray(light.tint, dtype=float)  # RGB factors

        static = self._static_scene(scene)
        view = _View(self, pose, light, colour_scale)
        room = static.room
        x, y, z = pose.position
        inside = room is not None and (
            0.0 < x < room[0] and 0.0 < y < room[1] and 0.0 < z < room[2]
        )
        # All geometry first, then the images: a megabyte-sized image pass evicts the caches
        # the many small array steps live in.
        parts: list[tuple] = []
        walls = view.clutter_faces(static, inside, parts)
        people = view.people(scene, float(time_s))
        view.capsule_parts(people, static, parts)
        if people is not None:
            view.person_parts(people, parts)
        parts.sort(key=itemgetter(0), reverse=True)  # far to near; stable on ties

        rgb = self._background(light, level, inside, colour_scale).copy()
        if inside:
            assert room is not None  # inside is inside a room
            depth = self._room_depth(view, room)
        else:
            depth = self._floor_depth.copy()
        instances = np.zeros((self.height, self.width), dtype=np.uint8)
        for pts, colour in walls:  # the room's walls: RGB only, behind everything
            cv2.fillConvexPoly(rgb, pts, colour, _LINE, SHIFT)
        _paint(parts, rgb, depth, instances)

        if people is not None:
            visible = _keypoint_visibility(people, self.intrinsics, depth, instances)
            keypoints = people.body.points[:, :N_KEYPOINTS].copy()
            person_ids = people.ids.copy()
        else:
            visible = np.zeros((0, N_KEYPOINTS), dtype=bool)
            keypoints = np.zeros((0, N_KEYPOINTS, 3))
            person_ids = np.zeros(0, dtype=int)

        if self._noise is not None:
            for i, (top, bottom) in enumerate(self._bands):
                y0, x0 = shifts[2 * i], shifts[2 * i + 1]
                band = rgb[top:bottom]
                texture = self._noise[y0 : y0 + bottom - top, x0 : x0 + self.width]
                cv2.add(band, texture, dst=band)
        if self._depth_noise_tex is not None:
            tex = self._depth_noise_tex[oy : oy + self.height, ox : ox + self.width]
            depth += cv2.multiply(depth, tex, scale=self._depth_noise)

        return EgoFrame(
            rgb=rgb,
            depth=depth,
            instances=instances,
            person_ids=person_ids,
            keypoints_world=keypoints,
            intrinsics=self.intrinsics,
            pose=pose,
            keypoint_visible=visible,
        )

    # ------------------------------------------------------------------ background

    def _background(
        self, light: Lighting, level: int, ceiling: bool, colour_scale: np.ndarray
    ) -> np.ndarray:
        """Floor and ceiling (or backdrop) RGB for this lighting, cached."""
        key = (light, level, ceiling)
        cached = self._backgrounds.get(key)
        if cached is not None:
            return cached
        if len(self._backgrounds) >= 4 * (2 * _JITTER_LEVELS + 1):
            self._backgrounds.pop(next(iter(self._backgrounds)))
        cfg = self.config
        floor_shade = float(light.shade(light.direction()[2]))
        # Farther floor is a little darker (the light falls off from the ceiling's lamps).
        falloff = 1.0 - 0.25 * np.minimum(self._floor_row_distance / 12.0, 1.0)
        floor = np.asarray(cfg["floor_rgb"], float) * floor_shade * falloff[:, None]
        top_key = "ceiling_rgb" if ceiling else "backdrop_rgb"
        top_shade = light.ambient if ceiling else 1.0
        top = np.asarray(cfg[top_key], float) * top_shade
        rows = np.where(self._row_is_floor[:, None], floor, top) * colour_scale
        rows = np.clip(np.rint(rows) - self.noise_bias, 0, 255).astype(np.uint8)
        img = np.empty((self.height, self.width, 3), dtype=np.uint8)
        # Runs of equal rows as rectangles: quick, and the colour changes slowly.
        start = 0
        for r in range(1, self.height + 1):
            if r == self.height or not np.array_equal(rows[r], rows[start]):
                colour = (int(rows[start, 0]), int(rows[start, 1]), int(rows[start, 2]))
                cv2.rectangle(img, (0, start), (self.width - 1, r - 1), colour, -1)
                start = r
        self._backgrounds[key] = img
        return img

    def _room_depth(self, view: _View, room: tuple[float, float, float]) -> np.ndarray:
        """Depth of the room's inside (floor, walls, ceiling): exact on a grid, upsampled.

        From inside a box every ray leaves through one face; per axis the exit distance is
        the larger of the distances to its two planes, and the ray's is the smallest of those.
        The rays have unit depth, so the distance along a ray is its depth.
        """
        # Without roll a ray's height change per unit depth depends on its row only, so the
        # floor's and ceiling's exit distances are fixed per camera height; the horizontal
        # part is the row's forward component w and the column's x turned by the yaw.
        exit_z = self._grid_exit_z.get(room[2])
        if exit_z is None:
            with np.errstate(divide="ignore"):
                inv = 1.0 / self._grid_rise
            up = (room[2] - self.mount_height) * inv
            exit_z = np.maximum(-self.mount_height * inv, up).astype(np.float32)
            self._grid_exit_z[room[2]] = exit_z
        c, s = math.cos(view.yaw), math.sin(view.yaw)
        xr, w = self._grid_xr, self._grid_w
        dx = s * xr + c * w
        dy = s * w - c * xr
        with np.errstate(divide="ignore"):
            inv_x, inv_y = 1.0 / dx, 1.0 / dy
        x, y = float(view.cam_pos[0]), float(view.cam_pos[1])
        exit_x = np.maximum(-x * inv_x, (room[0] - x) * inv_x)
        exit_y = np.maximum(-y * inv_y, (room[1] - y) * inv_y)
        # The camera is strictly inside, so no 0 * inf: every ray exits at a finite distance.
        grid = np.minimum(np.minimum(exit_x, exit_y), exit_z)
        # Bilinear upsampling; warpAffine does it in half the time cv2.resize takes.
        depth = cv2.warpAffine(
            grid.reshape(self._grid_shape), self._grid_upsample, (self.width, self.height),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip
        if float(grid.max()) > self.max_depth:
            cv2.threshold(depth, self.max_depth, 0.0, cv2.THRESH_TOZERO_INV, dst=depth)
        return depth

    def _people_heights(self, scene: Scene) -> np.ndarray:
        """(N,) standing heights [m] of the scene's people, kept per list of appearances."""
        apps = tuple(scene.appearances)
        cached = self._heights.get(id(scene.appearances))
        if cached is not None and cached[0] == apps:
            return cached[1]
        if len(self._heights) >= _STATIC_CACHE:
            self._heights.pop(next(iter(self._heights)))
        heights = np.array([a.height for a in apps], dtype=float)
        self._heights[id(scene.appearances)] = (apps, heights)
        return heights

    def _static_scene(self, scene: Scene) -> _StaticScene:
        """The scene's clutter and room as arrays, built once per set of obstacles.

        Kept for the last few scenes (keyed by their obstacle list, checked element by
        element, which is quick for the same objects), so cycling through scenes is cheap.
        """
        obstacles = tuple(scene.obstacles)
        room_size = (float(scene.room_size[0]), float(scene.room_size[1]))
        key = id(scene.obstacles)
        cached = self._statics.get(key)
        if cached is not None and cached.room_size == room_size and cached.obstacles == obstacles:
            return cached
        if len(self._statics) >= _STATIC_CACHE:
            self._statics.pop(next(iter(self._statics)))
        built = _StaticScene.build(obstacles, room_size, self.config)
        self._statics[key] = built
        return built


_STATIC_CACHE = 64  # scenes whose static geometry a camera keeps


@dataclass
class _Faces:
    """Planar convex quads of the clutter: corners (F, 4, 3), normals, base colours."""

    corners: np.ndarray
    normals: np.ndarray
    colours: np.ndarray  # (F, 3) RGB before shading
    offsets: np.ndarray | None = None  # (F,) normal . centre: in front when normal . p > it

    def __post_init__(self) -> None:
        if self.offsets is None:
            self.offsets = (self.corners.mean(axis=1) * self.normals).sum(axis=1)

    @staticmethod
    def concat(parts: list[_Faces]) -> _Faces:
        if not parts:
            return _Faces(np.zeros((0, 4, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
        return _Faces(
            np.concatenate([p.corners for p in parts]),
            np.concatenate([p.normals for p in parts]),
            np.concatenate([p.colours for p in parts]),
            np.concatenate([p.offsets for p in parts]),
        )


@dataclass
class _StaticScene:
    """What does not move in a scene, in the arrays the renderer needs every frame."""

    obstacles: tuple[Obstacle, ...]
    room_size: tuple[float, float]
    room: tuple[float, float, float] | None  # (width, depth, ceiling) of a walled room
    room_faces: _Faces  # its four inner walls and their skirting (RGB only)
    boxes: _Faces  # tables and walls that are not the room's border
    border: list[Obstacle]  # the room's walls
    plants: np.ndarray  # (P, 4): x, y, radius, height [m]
    plant_colours: np.ndarray  # (P, 3) foliage RGB
    wall_rgb: np.ndarray
    inside_faces: _Faces = field(init=False)  # room faces first, then boxes
    _outside: _Faces | None = None

    def __post_init__(self) -> None:
        self.inside_faces = _Faces.concat([self.room_faces, self.boxes])

    @property
    def outside_faces(self) -> _Faces:
        """The boxes and the room's walls as boxes, for a camera outside the room (rare, so
        built when first needed: a long wall is many faces)."""
        if self._outside is None:
            walls = [_box_faces(o, self.wall_rgb) for o in self.border]
            self._outside = _Faces.concat([self.boxes, *walls])
        return self._outside

    @staticmethod
    def build(
        obstacles: tuple[Obstacle, ...], room_size: tuple[float, float], config: dict[str, Any]
    ) -> _StaticScene:
        wall_rgb = np.asarray(config["wall_rgb"], float)
        border = [o for o in obstacles if o.kind == "wall" and _border_side(o, room_size)]
        sides = {_border_side(o, room_size) for o in border}
        room = None
        room_faces = _Faces.concat([])
        if sides == {"x0", "x1", "y0", "y1"}:
            w, h = room_size
            ceiling = min(float(o.height) for o in border)
            room = (w, h, ceiling)
            room_faces = _room_faces(w, h, ceiling, wall_rgb)
        boxes: list[_Faces] = []
        plants, plant_colours = [], []
        for o in obstacles:
            # A plain colour per object, picked from its position so it stays put.
            pick = int(abs(o.center[0] * 73.0 + o.center[1] * 37.0))
            if o.kind == "plant":
                plants.append((o.center[0], o.center[1], o.size[0], o.height))
                plant_colours.append(_FOLIAGE_RGB[pick % len(_FOLIAGE_RGB)])
                continue
            if room is not None and any(o is b for b in border):
                continue  # drawn as the room's inside, or as boxes from outside
            rgb = wall_rgb if o.kind == "wall" else np.asarray(_TABLE_RGB[pick % len(_TABLE_RGB)])
            boxes.append(_box_faces(o, rgb))
        return _StaticScene(
            obstacles=obstacles,
            room_size=room_size,
            room=room,
            room_faces=room_faces,
            boxes=_Faces.concat(boxes),
            border=border if room is not None else [],
            wall_rgb=wall_rgb,
            plants=np.array(plants, dtype=float).reshape(-1, 4),
            plant_colours=np.array(plant_colours, dtype=float).reshape(-1, 3),
        )


def _room_faces(w: float, h: float, ceiling: float, wall_rgb: np.ndarray) -> _Faces:
    """The inner faces of a w x h room's walls, then a darker skirting strip on each."""
    walls = (
        ((0.0, 0.0), (0.0, h), (1.0, 0.0)),
        ((w, h), (w, 0.0), (-1.0, 0.0)),
        ((w, 0.0), (0.0, 0.0), (0.0, 1.0)),
        ((0.0, h), (w, h), (0.0, -1.0)),
    )
    corners, normals, colours = [], [], []
    for z1, rgb in ((ceiling, wall_rgb), (_SKIRTING, 0.55 * wall_rgb)):
        for a, b, n in walls:
            corners.append([[*a, 0.0], [*b, 0.0], [*b, z1], [*a, z1]])
            normals.append([n[0], n[1], 0.0])
            colours.append(rgb)
    return _Faces(np.array(corners), np.array(normals), np.array(colours))


def _box_faces(o: Obstacle, rgb: np.ndarray) -> _Faces:
    """A box's four sides (long ones cut into pieces of at most a metre, for their depth)
    and its top."""
    length, thick = o.size
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    ax, ay = np.array([c, s]), np.array([-s, c])  # along the length, across it
    centre = np.asarray(o.center, float)
    top = float(o.height)
    pieces = max(1, math.ceil(length / 1.0))
    corners, normals = [], []
    for normal, half_n, along, half_a, n_pieces in (
        (ax, 0.5 * length, ay, 0.5 * thick, 1),
        (-ax, 0.5 * length, -ay, 0.5 * thick, 1),
        (ay, 0.5 * thick, -ax, 0.5 * length, pieces),
        (-ay, 0.5 * thick, ax, 0.5 * length, pieces),
    ):
        face_centre = centre + half_n * normal
        edges = np.linspace(-half_a, half_a, n_pieces + 1)
        for e0, e1 in zip(edges[:-1], edges[1:]):
            p0, p1 = face_centre + e0 * along, face_centre + e1 * along
            corners.append([[*p0, 0.0], [*p1, 0.0], [*p1, top], [*p0, top]])
            normals.append([normal[0], normal[1], 0.0])
    corners.append(
        [
            [*(centre + sx * 0.5 * length * ax + sy * 0.5 * thick * ay), top]
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
        ]
    )
    normals.append([0.0, 0.0, 1.0])
    n = len(corners)
    return _Faces(np.array(corners), np.array(normals), np.repeat(rgb[None, :], n, axis=0))


@dataclass
class _People:
    """The people drawn this frame: scene indices, posed bodies, camera-frame points."""

    ids: np.ndarray  # (K,) scene indices; instance id k + 1 is row k
    appearances: list[Appearance]
    body: BodyGeometry
    cam: np.ndarray  # (K, N_POINTS, 3) camera coordinates
    pix: np.ndarray  # (K, N_POINTS, 2) fixed-point image coordinates (valid where z >= near)
    near: float  # [m] the near plane they were cut at
    pix_l: list  # the same, rounded, as nested lists of ints (for OpenCV's points)
    owner_depth: np.ndarray  # (K, 17, 3) float32 depths of the parts each keypoint lies on
    part_depth: np.ndarray | None = None  # (K, parts) float32, NaN for parts not drawn
    colours: list[list[list[float]]] | None = None  # [person][material] shaded RGB


# Which keypoints each segment covers (for the visibility ground truth).
_SEGMENT_KEYPOINTS: tuple[tuple[int, ...], ...] = tuple(
    tuple(i for i in (s[1], s[2]) if i < N_KEYPOINTS)
    + {"cup": (9, 10), "left_hand": (9,), "right_hand": (10,)}.get(s[0], ())
    + {"left_foot": (15,), "right_foot": (16,)}.get(s[0], ())
    + {"left_leg": (13,), "right_leg": (14,)}.get(s[0], ())  # the knee, inside the leg
    for s in SEGMENTS
)
_SEG_START = np.array([s[1] for s in SEGMENTS])
_FOREARMS = [SEGMENT_INDEX["left_forearm"], SEGMENT_INDEX["right_forearm"]]
_HANDS = [LEFT_HAND, RIGHT_HAND]
_SEG_END = np.array([s[2] for s in SEGMENTS])
# Colours per person; "arm" and "arm_sleeve" are the shirt and sleeve a shade darker than the
# torso, so an arm in front of the body stays visible; nose and ear are darker skin.
_MATERIALS = (
    "skin", "hair", "shirt", "sleeve", "trousers", "shoe", "cup", "nose", "ear", "arm",
    "arm_sleeve",
)  # fmt: skip
_SEG_MATERIAL = np.array(
    [
        _MATERIALS.index(
            {"shirt": "arm", "sleeve": "arm_sleeve"}.get(s[5], s[5]) if "arm" in s[0] else s[5]
        )
        for s in SEGMENTS
    ]
)
# A capsule's outline: half-octagon caps round the end points (angles from the direction
# a -> b, towards the normal), first round b, then round a.
_CAP_ANGLES = np.radians([90.0, 45.0, 0.0, -45.0, -90.0, -90.0, -135.0, 180.0, 135.0, 90.0])
_CAP_COS, _CAP_SIN = np.cos(_CAP_ANGLES)[:, None], np.sin(_CAP_ANGLES)[:, None]
_CAP_AT_B = (np.arange(10) < 5)[:, None]
# For each keypoint, up to three parts it lies on (columns of the per-person part depths:
# the segments, then the torso, the head and an always-empty one as padding).
_TORSO_PART, _HEAD_PART, _NO_PART = len(SEGMENTS), len(SEGMENTS) + 1, len(SEGMENTS) + 2


def _owner_table() -> np.ndarray:
    owners: list[list[int]] = [[] for _ in range(N_KEYPOINTS)]
    for s, kps in enumerate(_SEGMENT_KEYPOINTS):
        for j in kps:
            owners[j].append(s)
    for j in (5, 6, 11, 12):
        owners[j].append(_TORSO_PART)
    for j in range(5):
        owners[j].append(_HEAD_PART)
    width = max(len(o) for o in owners)
    return np.array([o + [_NO_PART] * (width - len(o)) for o in owners])


_OWNER_TABLE = _owner_table()

_POLY, _HEAD, _DISC, _SEG = 0, 1, 2, 3


class _View:
    """One frame's camera and lighting, and the conversion of the world into drawing parts.

    A part is a tuple whose first item is its sort key (camera depth, far first), the second
    its kind: ``(key, _POLY, int32 points, rgb, depth, instance)`` or a head (see
    :meth:`person_parts`).
    """

    def __init__(
        self, camera: EgoCamera, pose: CameraPose, light: Lighting, colour_scale: np.ndarray
    ) -> None:
        self.camera = camera
        self.rot = camera_rotation(pose)
        self.yaw = pose.yaw
        self.rot_t = self.rot.T.copy()
        self.cam_pos = np.asarray(pose.position, dtype=float)
        self.light = light
        self.light_dir = light.direction()
        self.colour_scale = colour_scale
        self.bias = float(camera.noise_bias)  # subtracted from every colour, see EgoCamera
        self.eye_rgb, self.mouth_rgb = camera._face_rgb
        self.fx = camera.intrinsics.fx
        self.scale, self.offset = camera._fixed_scale, camera._fixed_offset
        self._scale_l, self._offset_l = camera._fixed_scale_l, camera._fixed_offset_l
        self.near = camera.near
        self.frustum_t = camera._frustum_t

    # -- helpers -------------------------------------------------------------------------------

    def to_cam(self, world: np.ndarray) -> np.ndarray:
        return (world - self.cam_pos) @ self.rot_t

    def fixed(self, cam: np.ndarray) -> np.ndarray:
        """Camera points (..., 3) with z > 0 to int32 fixed-point pixel coordinates (..., 2)."""
        uv = cam[..., :2] / cam[..., 2:3]
        uv *= self.scale
        uv += self.offset
        return np.rint(uv, out=uv).astype(np.int32)

    def fixed_list(self, cam: Sequence[Sequence[float]]) -> np.ndarray:
        """:meth:`fixed` for a few camera points given as Python sequences."""
        sx, sy = self._scale_l
        ox, oy = self._offset_l
        return np.array(
            [(round(p[0] / p[2] * sx + ox), round(p[1] / p[2] * sy + oy)) for p in cam],
            dtype=np.int32,
        )

    def faces(self, faces: _Faces) -> tuple[list[np.ndarray], list[float], list[tuple], list[int]]:
        """Front-facing quads in view, clipped to the near plane: fixed-point outlines, mean
        camera depths, shaded colours and the indices of the faces they are."""
        if len(faces.corners) == 0:
            return [], [], [], []
        front = faces.normals @ self.cam_pos > faces.offsets
        cam = self.to_cam(faces.corners)  # (F, 4, 3)
        z = cam[..., 2]
        # Outside a side plane of the frustum with all four corners: not seen.
        seen = ((cam @ self.frustum_t).max(axis=1) >= 0.0).all(axis=1)
        seen &= front & (z >= self.near).any(axis=1)
        if not seen.any():
            return [], [], [], []
        index = np.flatnonzero(seen)
        cam, z = cam[index], z[index]
        shade = self.light.shade(faces.normals[index] @ self.light_dir)
        rgb = np.clip(faces.colours[index] * shade[:, None] * self.colour_scale - self.bias, 0, 255)
        # (F,), not the scalar numpy's stubs allow for a reduction along an axis.
        all_front = cast(np.ndarray, (z >= self.near).all(axis=1))
        pix = self.fixed(np.where(all_front[:, None, None], cam, (0.0, 0.0, 1.0)))
        outlines: list[np.ndarray] = []
        depths: list[float] = []
        colours = [tuple(c) for c in rgb.tolist()]
        kept_colours: list[tuple] = []
        kept: list[int] = []
        mean_z = z.mean(axis=1).tolist()
        for f, (whole, i) in enumerate(zip(all_front.tolist(), index.tolist())):
            if whole:
                outlines.append(pix[f])
                depths.append(mean_z[f])
            else:
                clipped = _clip_near(cam[f].tolist(), self.near)
                if len(clipped) < 3:
                    continue
                outlines.append(self.fixed_list(clipped))
                depths.append(sum(q[2] for q in clipped) / len(clipped))
            kept_colours.append(colours[f])
            kept.append(i)
        return outlines, depths, kept_colours, kept

    def capsules(
        self,
        a: np.ndarray,
        b: np.ndarray,
        radius: np.ndarray,
        present: np.ndarray,
        projected: tuple[np.ndarray, np.ndarray] | None = None,
        end_radius: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsules between camera points a, b (..., 3) of ``radius`` (...) [m] (tapering to
        ``end_radius`` at b if given), clipped to the near plane: int32 outlines
        (..., 10, 2), mid depths (...) and which are drawn (...). ``projected``: the end
        points' fixed-point image coordinates, if already known.

        Each is one convex polygon with half-octagon caps: a third cheaper to fill than a
        thick ``cv2.line``, whose round caps are two more filled circles.
        """
        near = self.near
        za, zb = a[..., 2], b[..., 2]
        keep = present & ((za >= near) | (zb >= near))
        if (keep & ((za < near) | (zb < near))).any():
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = np.where(za < near, (near - za) / (zb - za), 0.0)
                tb = np.where(zb < near, (near - zb) / (za - zb), 0.0)
            a, b = a + ta[..., None] * (b - a), b + tb[..., None] * (a - b)
            za, zb = a[..., 2], b[..., 2]
            projected = None
        if projected is None:
            za_safe = np.where(keep, za, 1.0)[..., None]
            zb_safe = np.where(keep, zb, 1.0)[..., None]
            ua = a[..., :2] / za_safe * self.scale + self.offset  # fixed-point units
            ub = b[..., :2] / zb_safe * self.scale + self.offset
        else:
            ua, ub = projected
        zmid = np.where(keep, 0.5 * (za + zb), 1.0)
        along = ub - ua
        length = np.sqrt((along * along).sum(axis=-1, keepdims=True))
        along = np.where(length > 1e-3, along / np.maximum(length, 1e-3), (1.0, 0.0))
        normal = np.stack([-along[..., 1], along[..., 0]], axis=-1)
        r = np.maximum(self.fx * radius / zmid, 0.5)[..., None, None] * _ONE
        if end_radius is not None:
            r_end = np.maximum(self.fx * end_radius / zmid, 0.5)[..., None, None] * _ONE
            r = np.where(_CAP_AT_B, r_end, r)
        ends = np.where(_CAP_AT_B, ub[..., None, :], ua[..., None, :])  # (..., 10, 2)
        outline = ends + r * (_CAP_COS * along[..., None, :] + _CAP_SIN * normal[..., None, :])
        return np.rint(outline, out=outline).astype(np.int32), zmid, keep

    # -- the room and clutter --------------------------------------------------------------------

    def clutter_faces(
        self, static: _StaticScene, inside: bool, parts: list[tuple]
    ) -> list[tuple[np.ndarray, tuple]]:
        """The boxes and the plants' pots as parts; returns the room's inner walls as
        (outline, colour) to draw first, in RGB only (their depth is ray-cast, and they are
        behind everything)."""
        faces = static.inside_faces if inside else static.outside_faces
        n_room = len(static.room_faces.corners) if inside else 0
        if len(static.plants):
            faces = _Faces.concat([faces, self._pots(static)])
        outlines, depths, colours, index = self.faces(faces)
        walls = []
        for pts, d, colour, i in zip(outlines, depths, colours, index):
            if i < n_room:
                walls.append((pts, colour))
            else:
                parts.append((d, _POLY, pts, colour, float(np.float32(d)), 0))
        return walls

    def _pots(self, static: _StaticScene) -> _Faces:
        """Plants' pots: quads across the view (their width tapers to the top)."""
        x, y, r, h = static.plants.T
        foot = np.zeros((len(x), 3))
        foot[:, 0], foot[:, 1] = x, y
        to_cam = self.cam_pos[:2] - foot[:, :2]
        to_cam /= np.maximum(np.sqrt((to_cam**2).sum(axis=1, keepdims=True)), 1e-6)
        across = np.zeros_like(foot)
        across[:, 0], across[:, 1] = -to_cam[:, 1], to_cam[:, 0]
        pot_r = (0.8 * r)[:, None, None] * _POT_SHAPE[None, :, :1]
        corners = (
            foot[:, None]
            + pot_r * across[:, None]
            + (0.3 * h)[:, None, None] * (_POT_SHAPE[None, :, 1:] * _UP)
        )
        normals = np.zeros_like(foot)
        normals[:, :2] = to_cam
        return _Faces(corners, normals, np.broadcast_to(_POT_RGB_ARRAY, (len(x), 3)))

    def capsule_parts(
        self, people: _People | None, static: _StaticScene, parts: list[tuple]
    ) -> None:
        """The people's limbs and the plants' foliage: capsules, all in one batch."""
        n_plants = len(static.plants)
        if people is None and n_plants == 0:
            return
        a_list, b_list, r_list, r_end_list, on_list = [], [], [], [], []
        if people is not None:
            body, cam = people.body, people.cam
            a_list.append(cam[:, _SEG_START].reshape(-1, 3))
            ends = cam[:, _SEG_END]
            ends_px = people.pix[:, _SEG_END]
            merged = body.forearm_to_hand
            if merged is not None and merged.any():
                rows = np.flatnonzero(merged)[:, None]  # broadcasts against the two columns
                ends[rows, _FOREARMS] = cam[rows, _HANDS]
                ends_px[rows, _FOREARMS] = people.pix[rows, _HANDS]
            b_list.append(ends.reshape(-1, 3))
            r_list.append(body.segment_radius.ravel())
            r_end_list.append(body.segment_end_radius.ravel())
            on_list.append(body.segment_present.ravel())
        if n_plants:
            x, y, r, h = static.plants.T
            foot = np.zeros((n_plants, 3))
            foot[:, 0], foot[:, 1] = x, y
            z0 = 0.3 * h + 0.6 * r
            a_list.append(self.to_cam(foot + z0[:, None] * _UP))
            b_list.append(self.to_cam(foot + np.maximum(h - r, z0)[:, None] * _UP))
            r_list.append(r)
            r_end_list.append(r)
            on_list.append(np.ones(n_plants, dtype=bool))
        if len(a_list) > 1:
            a, b = np.concatenate(a_list), np.concatenate(b_list)
            radius, present = np.concatenate(r_list), np.concatenate(on_list)
            end_radius = np.concatenate(r_end_list)
        else:
            a, b, radius, present = a_list[0], b_list[0], r_list[0], on_list[0]
            end_radius = r_end_list[0]
        projected = None
        if people is not None and n_plants == 0:
            projected = (people.pix[:, _SEG_START].reshape(-1, 2), ends_px.reshape(-1, 2))
        caps, zmid, keep = self.capsules(a, b, radius, present, projected, end_radius)
        depth = (zmid - 0.5 * (radius + end_radius)).astype(np.float32)
        n_limbs = 0
        append = parts.append
        if people is not None:
            k, n_seg = people.body.segment_radius.shape
            n_limbs = k * n_seg
            seg_depth = depth[:n_limbs].reshape(k, n_seg)
            people.part_depth = np.full((k, n_seg + 3), np.nan, dtype=np.float32)
            people.part_depth[:, :n_seg] = np.where(
                keep[:n_limbs].reshape(k, n_seg), seg_depth, np.nan
            )
            colours = self._materials(people)  # [person][material] RGB
            people.colours = colours
            drawn = np.flatnonzero(keep[:n_limbs])
            person, segment = np.divmod(drawn, n_seg)
            material = _SEG_MATERIAL[segment].tolist()
            parts.extend(
                zip(
                    (zmid[drawn] - 0.02).tolist(),  # limbs before the torso at equal depth
                    repeat(_POLY),
                    list(caps[drawn]),
                    [colours[p][m] for p, m in zip(person.tolist(), material)],
                    depth[drawn].tolist(),
                    (person + 1).tolist(),
                )
            )
        if n_plants:
            shade = self.light.shade(self._plant_view(static) @ self.light_dir[:2])
            leaf = static.plant_colours * (shade[:, None] * self.colour_scale) - self.bias
            leaf = np.clip(leaf, 0, 255)
            leaf_l = leaf.tolist()
            for j in range(n_plants):
                i = n_limbs + j
                if keep[i]:
                    append((float(zmid[i]), _POLY, caps[i], tuple(leaf_l[j]), float(depth[i]), 0))

    def _plant_view(self, static: _StaticScene) -> np.ndarray:
        """(P, 2) unit horizontal directions from the plants to the camera."""
        to_cam = self.cam_pos[:2] - static.plants[:, :2]
        return to_cam / np.maximum(np.sqrt((to_cam**2).sum(axis=1, keepdims=True)), 1e-6)

    # -- people --------------------------------------------------------------------------------

    def people(self, scene: Scene, time_s: float) -> _People | None:
        """Pose the people that may be in view and keep those the camera draws."""
        n = scene.n_people
        if n == 0:
            return None
        heights = self.camera._people_heights(scene)
        mid = np.empty((n, 3))
        mid[:, :2] = scene.positions
        mid[:, 2] = 0.5 * heights
        centre_cam = self.to_cam(mid)
        reach = 0.5 * heights + 0.8  # arms and a cup stick out
        inside = (centre_cam @ self.frustum_t >= -reach[:, None]).all(axis=1)
        inside &= centre_cam[:, 2] + reach > self.near
        candidates = np.flatnonzero(inside)
        if candidates.size == 0:
            return None
        vel = scene.velocities[candidates]
        apps = [scene.appearances[i] for i in candidates.tolist()]
        body = articulate(
            scene.positions[candidates],
            scene.body_yaw[candidates],
            scene.body_yaw[candidates] + scene.head_offset[candidates],
            apps,
            time_s,
            walk_speed=np.sqrt((vel * vel).sum(axis=1)),
        )
        cam = self.to_cam(body.points)
        # Drawn: some point in front of the near plane projects, grown by a margin for the
        # parts' thickness, into the image.
        z = cam[..., 2:3]
        front = z >= self.near
        z_safe = np.where(front, z, 1.0)
        uv = cam[..., :2] / z_safe * self.scale + self.offset
        pad = (self.fx * _ONE * 0.15) / z_safe
        hit = front & (uv + pad >= 0.0) & (uv - pad < self.camera._fixed_size)
        drawn = cast(np.ndarray, hit.all(axis=2)).any(axis=1)  # (K, P) before any(), not a scalar
        if not drawn.any():
            return None
        if int(drawn.sum()) > MAX_INSTANCES:
            raise ValueError(
                f"{int(drawn.sum())} people in view; the uint8 instance image holds at most "
                f"{MAX_INSTANCES}"
            )
        if not drawn.all():
            keep = np.flatnonzero(drawn)
            body = BodyGeometry(**{f: getattr(body, f)[keep] for f in body.__dataclass_fields__})
            cam = cam[keep]
            uv = uv[keep]
            candidates = candidates[keep]
            apps = [apps[i] for i in keep.tolist()]
        return _People(
            ids=candidates,
            appearances=apps,
            body=body,
            cam=cam,
            pix=uv,
            near=self.near,
            pix_l=np.rint(uv).astype(np.int32).tolist(),
            owner_depth=np.empty((len(candidates), N_KEYPOINTS, 3), dtype=np.float32),
        )

    def person_parts(self, people: _People, parts: list[tuple]) -> None:
        """Append every drawn person's torso and head (after :meth:`capsule_parts` added the
        limbs); fill ``people.owner_depth``.

        Per person in plain Python floats: with a handful of people a numpy call on arrays
        of five costs twenty times the scalar arithmetic it does. A head part is ``(key,
        _HEAD, centre, radius, hair centre, hair radius, hair first, skin rgb, hair rgb,
        depth, instance, features)``, the features ``(_DISC, centre, radius, rgb)`` or
        ``(_SEG, a, b, thickness, rgb)``, drawn in RGB only.
        """
        body = people.body
        colours, part_depth = people.colours, people.part_depth
        assert colours is not None and part_depth is not None, "capsule_parts comes first"
        append = parts.append
        near, fx = self.near, self.fx
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.rot.tolist()
        cx, cy, cz = self.cam_pos.tolist()
        sx, sy = self.scale.tolist()
        ox, oy = self.offset.tolist()

        def to_cam(x: float, y: float, z: float) -> tuple[float, float, float]:
            x, y, z = x - cx, y - cy, z - cz
            return (
                r00 * x + r01 * y + r02 * z,
                r10 * x + r11 * y + r12 * z,
                r20 * x + r21 * y + r22 * z,
            )

        def fixed(p: Sequence[float]) -> list[int]:
            return [round(p[0] / p[2] * sx + ox), round(p[1] / p[2] * sy + oy)]

        world_l = body.points[:, : HAIR + 1].tolist()
        cam_l = people.cam[:, : HAIR + 1].tolist()
        normals_l = body.keypoint_normals[:, :5].tolist()
        forward_l = body.body_forward.tolist()
        head_fwd_l = body.head_forward.tolist()
        half_w_l = body.torso_half_width.tolist()
        half_d_l = body.torso_half_depth.tolist()
        radius_l = body.head_radius.tolist()
        torso_depth = [math.nan] * len(world_l)
        head_depth = [math.nan] * len(world_l)
        for p, (world, cam, pix) in enumerate(zip(world_l, cam_l, people.pix_l)):
            col = colours[p]
            # Torso: an elliptic cylinder, drawn as the quad of its apparent width.
            top, bottom = world[TORSO_TOP], world[TORSO_BOTTOM]
            dx = cx - 0.5 * (top[0] + bottom[0])
            dy = cy - 0.5 * (top[1] + bottom[1])
            dist = math.hypot(dx, dy) or 1e-9
            dx, dy = dx / dist, dy / dist  # toward the camera
            fwd_x, fwd_y = forward_l[p][0], forward_l[p][1]
            v_left = fwd_x * dy - fwd_y * dx  # the view direction in the body frame
            v_fwd = fwd_x * dx + fwd_y * dy
            (a_top, a_bottom), b = half_w_l[p], half_d_l[p]
            # Across the view, (-dy, dx), has body components (v_fwd, -v_left).
            w_top = math.hypot(a_top * v_fwd, b * v_left)
            w_bottom = math.hypot(a_bottom * v_fwd, b * v_left)
            a = 0.5 * (a_top + a_bottom)
            surface = 1.0 / math.hypot(v_left / a, v_fwd / b)  # centre to the seen surface
            quad = [
                to_cam(top[0] - w_top * dy, top[1] + w_top * dx, top[2]),
                to_cam(top[0] + w_top * dy, top[1] - w_top * dx, top[2]),
                to_cam(bottom[0] + w_bottom * dy, bottom[1] - w_bottom * dx, bottom[2]),
                to_cam(bottom[0] - w_bottom * dy, bottom[1] + w_bottom * dx, bottom[2]),
            ]
            centre_z = 0.5 * (cam[TORSO_TOP][2] + cam[TORSO_BOTTOM][2])
            pts = None
            if min(q[2] for q in quad) >= near:
                pts = np.array([fixed(q) for q in quad], dtype=np.int32)
            elif max(q[2] for q in quad) >= near:
                clipped = _clip_near(quad, near)
                if len(clipped) >= 3:
                    pts = self.fixed_list(clipped)
            if pts is not None:
                d = float(np.float32(centre_z - surface))
                torso_depth[p] = d
                append((centre_z, _POLY, pts, col[2], d, p + 1))

            # Head: skin and hair discs, and the face on the side turned to the camera.
            r = radius_l[p]
            zc, zh = cam[HEAD][2], cam[HAIR][2]
            if zc - r < near or zh < near:
                continue
            radius_px = fx * HEAD_DRAWN * r / zc
            hair_px = fx * HAIR_DRAWN * r / zh
            head = world[HEAD]
            hx, hy, hz = cx - head[0], cy - head[1], cz - head[2]
            hf = head_fwd_l[p]
            facing = (hf[0] * hx + hf[1] * hy) / (math.hypot(hx, hy) or 1e-9)
            features: list[tuple] = []
            if radius_px >= 3.0:  # smaller faces are a few pixels: no features
                dot = max(1, round(0.13 * radius_px)) * _ONE_INT
                cos = []
                for j in range(5):  # nose, eyes, ears: normal vs the direction to the camera
                    q, n = world[j], normals_l[p][j]
                    ex, ey, ez = cx - q[0], cy - q[1], cz - q[2]
                    cos.append((n[0] * ex + n[1] * ey + n[2] * ez) / math.sqrt(
                        ex * ex + ey * ey + ez * ez))  # fmt: skip
                if cos[1] > 0.25:
                    features.append((_DISC, pix[1], dot, self.eye_rgb))
                if cos[2] > 0.25:
                    features.append((_DISC, pix[2], dot, self.eye_rgb))
                if cos[0] > 0.1:
                    features.append((_DISC, pix[0], dot, col[7]))
                ml, mr = world[MOUTH_LEFT], world[MOUTH_RIGHT]
                mx = 0.5 * (ml[0] + mr[0]) - head[0]
                my = 0.5 * (ml[1] + mr[1]) - head[1]
                mz = 0.5 * (ml[2] + mr[2]) - head[2]
                mouth_cos = (mx * hx + my * hy + mz * hz) / math.sqrt(
                    (mx * mx + my * my + mz * mz) * (hx * hx + hy * hy + hz * hz)
                )
                if mouth_cos > 0.2:
                    features.append(
                        (_SEG, pix[MOUTH_LEFT], pix[MOUTH_RIGHT],
                         max(1, round(0.08 * radius_px)), self.mouth_rgb)
                    )  # fmt: skip
                ear = max(1, round(0.2 * radius_px)) * _ONE_INT
                if cos[3] > 0.35:
                    features.append((_DISC, pix[3], ear, col[8]))
                if cos[4] > 0.35:
                    features.append((_DISC, pix[4], ear, col[8]))
            d = float(np.float32(zc - r))
            head_depth[p] = d
            append(
                (zc - 0.03, _HEAD, pix[HEAD], round(radius_px * _ONE), pix[HAIR],
                 round(hair_px * _ONE), facing > -0.2, col[0], col[1], d, p + 1, features)
            )  # fmt: skip
            # (the key puts the head in front of the neck and torso at equal depth; the hair
            # is drawn first unless the person faces away)
        part_depth[:, _TORSO_PART] = torso_depth
        part_depth[:, _HEAD_PART] = head_depth
        people.owner_depth = part_depth[:, _OWNER_TABLE]

    def _materials(self, people: _People) -> list[list[list[float]]]:
        """Per person and material (see ``_MATERIALS``), the shaded RGB (OpenCV saturates
        values outside 0-255 itself)."""
        cx, cy = float(self.cam_pos[0]), float(self.cam_pos[1])
        lx, ly = float(self.light_dir[0]), float(self.light_dir[1])
        light = self.light
        shades = []
        for top in people.body.points[:, TORSO_TOP].tolist():
            dx, dy = cx - top[0], cy - top[1]
            dist = math.hypot(dx, dy) or 1e-9
            shades.append(light.shade((dx * lx + dy * ly) / dist))
        base = np.array([_base_colours(a) for a in people.appearances])
        scale = np.array(shades)[:, None, None] * self.colour_scale
        return (base * scale - self.bias).tolist()


_BASE_COLOURS: dict[Appearance, np.ndarray] = {}


def _base_colours(a: Appearance) -> np.ndarray:
    """(len(_MATERIALS), 3) RGB of one appearance's materials before the light."""
    cached = _BASE_COLOURS.get(a)
    if cached is None:
        if len(_BASE_COLOURS) >= 4096:
            _BASE_COLOURS.clear()
        sleeve = a.shirt_rgb if a.long_sleeves else a.skin_rgb
        skin = np.asarray(a.skin_rgb, float)
        cached = np.array(
            [a.skin_rgb, a.hair_rgb, a.shirt_rgb, sleeve, a.trousers_rgb, a.shoe_rgb, _CUP_RGB,
             0.8 * skin, 0.88 * skin, 0.85 * np.asarray(a.shirt_rgb, float),
             0.85 * np.asarray(sleeve, float)],
            dtype=float,
        )  # fmt: skip
        _BASE_COLOURS[a] = cached
    return cached


_ONE_INT = 1 << SHIFT
_UP = np.array([0.0, 0.0, 1.0])
# A pot's outline: (across the view [x its radius], up [x its height]).
_POT_SHAPE = np.array([[1.0, 0.0], [-1.0, 0.0], [-0.85, 1.0], [0.85, 1.0]])
_POT_RGB_ARRAY = np.asarray(_POT_RGB, dtype=float)


def _darker(rgb: Sequence[float], bias: float) -> tuple[float, float, float]:
    return (max(0.0, rgb[0] - bias), max(0.0, rgb[1] - bias), max(0.0, rgb[2] - bias))


def _paint(parts: list[tuple], rgb: np.ndarray, depth: np.ndarray, inst: np.ndarray) -> None:
    """Draw sorted parts into the three images: the one hot loop of the renderer."""
    fill, circle, line = cv2.fillConvexPoly, cv2.circle, cv2.line
    for part in parts:
        if part[1] == _POLY:
            _, _, pts, colour, d, k = part
            fill(rgb, pts, colour, _LINE, SHIFT)
            fill(depth, pts, d, _LINE, SHIFT)
            fill(inst, pts, k, _LINE, SHIFT)  # also k = 0: clutter hides people behind it
        else:  # a head
            _, _, c, rad, hc, hrad, hair_first, skin, hair, d, k, features = part
            if hair_first:
                circle(rgb, hc, hrad, hair, -1, _LINE, SHIFT)
                circle(rgb, c, rad, skin, -1, _LINE, SHIFT)
            else:
                circle(rgb, c, rad, skin, -1, _LINE, SHIFT)
                circle(rgb, hc, hrad, hair, -1, _LINE, SHIFT)
            circle(depth, c, rad, d, -1, _LINE, SHIFT)
            circle(depth, hc, hrad, d, -1, _LINE, SHIFT)
            circle(inst, c, rad, k, -1, _LINE, SHIFT)
            circle(inst, hc, hrad, k, -1, _LINE, SHIFT)
            for f in features:
                if f[0] == _DISC:
                    circle(rgb, f[1], f[2], f[3], -1, _LINE, SHIFT)
                else:
                    line(rgb, f[1], f[2], f[4], f[3], _LINE, SHIFT)


def _keypoint_visibility(
    people: _People, intr: CameraIntrinsics, depth: np.ndarray, inst: np.ndarray
) -> np.ndarray:
    """(K, 17) bool: the keypoint's pixel shows one of the parts it lies on.

    Every part is drawn with one float32 depth, so a pixel whose instance is the person's and
    whose depth equals that of one of the keypoint's own parts shows that part.
    """
    # The projections people() made (fixed point, pixel centres at integers), back to
    # pixel indices; points behind the near plane are not drawn, so not visible.
    front = people.cam[:, :N_KEYPOINTS, 2] >= people.near
    pix = np.floor(people.pix[:, :N_KEYPOINTS] * (1.0 / _ONE) + 0.5)
    col, row = pix[..., 0], pix[..., 1]
    inside = front & (col >= 0) & (col < intr.width) & (row >= 0) & (row < intr.height)
    col = np.clip(col, 0, intr.width - 1).astype(np.intp)
    row = np.clip(row, 0, intr.height - 1).astype(np.intp)
    same_person = inst[row, col] == np.arange(1, len(people.ids) + 1)[:, None]
    on_own_part = (depth[row, col][..., None] == people.owner_depth).any(axis=2)
    return inside & same_person & on_own_part


def _clip_near(poly: Sequence[Sequence[float]], near: float) -> list[Sequence[float]]:
    """Sutherland-Hodgman clip of a convex polygon (camera points) to z >= near; a few
    points, so plain Python."""
    out: list[Sequence[float]] = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        p_in, q_in = p[2] >= near, q[2] >= near
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (near - p[2]) / (q[2] - p[2])
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), near))
    return out


def _border_side(o: Obstacle, room_size: tuple[float, float]) -> str | None:
    """Which side of the room's border a wall covers completely, if any."""
    if o.kind != "wall":
        return None
    w, h = room_size
    length, thick = o.size
    yaw = o.yaw % math.pi
    cx, cy = o.center
    tol = 1e-6
    if min(yaw, math.pi - yaw) < tol:  # along x
        if length + tol >= w and abs(cx - w / 2) <= 0.5 * (length - w) + tol:
            if abs(cy + thick / 2) < tol:
                return "y0"
            if abs(cy - h - thick / 2) < tol:
                return "y1"
    elif abs(yaw - math.pi / 2) < tol:  # along y
        if length + tol >= h and abs(cy - h / 2) <= 0.5 * (length - h) + tol:
            if abs(cx + thick / 2) < tol:
                return "x0"
            if abs(cx - w - thick / 2) < tol:
                return "x1"
    return None


def _points(points: np.ndarray, name: str) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim < 1 or pts.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {pts.shape}")
    return pts


def _check_scene(scene: Scene) -> None:
    n = len(scene.positions)
    for name, want in (
        ("positions", (n, 2)),
        ("body_yaw", (n,)),
        ("head_offset", (n,)),
        ("velocities", (n, 2)),
    ):
        got = np.shape(getattr(scene, name))
        if n and tuple(got) != want:
            raise ValueError(f"scene.{name} has shape {tuple(got)}, expected {want} for {n} people")
    if len(scene.appearances) != n:
        raise ValueError(f"scene has {n} people but {len(scene.appearances)} appearances")
