"""The human-facing top-down picture of a scene, drawn with OpenCV off the physics path.

People are discs (group colour, grey for outliers) with a line for the body's direction and a
short tick for the head's; each group's o-space is a shaded disc; joining spots are green
arrows pointing at the o-space centre; the robot is a blue disc with its heading, its trail
and, when it has a camera, its field of view.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from fjoin_env.scene import Scene

GROUP_COLOURS = [(230, 120, 40), (60, 160, 60), (170, 80, 200), (200, 60, 60), (40, 150, 200)]
OUTLIER_COLOUR = (140, 140, 140)
ROBOT_COLOUR = (30, 90, 230)
SPOT_COLOUR = (20, 170, 60)


def draw_topdown(
    scene: Scene,
    robot_pose: tuple[float, float, float],
    trail: list[tuple[float, float]] | None = None,
    size: int = 480,
    fov: float | None = None,
    robot_radius: float = 0.25,
    person_radius: float = 0.22,
    labels: list[str] | None = None,
) -> np.ndarray:
    """Draw the scene seen from above as an ``size x size x 3`` uint8 RGB image."""
    w, h = scene.room_size
    margin = 0.4
    scale = (size - 1) / (max(w, h) + 2 * margin)

    def px(x: float, y: float) -> tuple[int, int]:
        # y up in the world, down in the image.
        return int(round((x + margin) * scale)), int(round((h + margin - y) * scale))

    def pr(r: float) -> int:
        return max(1, int(round(r * scale)))

    img = np.full((size, size, 3), 250, dtype=np.uint8)
    cv2.rectangle(img, px(0, h), px(w, 0), (235, 232, 225), -1)
    for o in scene.obstacles:
        colour = (
            (110, 110, 110)
            if o.kind == "wall"
            else ((150, 110, 70) if o.kind == "table" else (60, 140, 60))
        )
        if o.kind == "plant":
            cv2.circle(img, px(*o.center), pr(o.size[0]), colour, -1, cv2.LINE_AA)
            continue
        hl, hw = o.size[0] / 2, o.size[1] / 2
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        pts = np.array(
            [
                px(o.center[0] + dx * c - dy * s, o.center[1] + dx * s + dy * c)
                for dx, dy in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))
            ],
            np.int32,
        )
        cv2.fillConvexPoly(img, pts, colour, cv2.LINE_AA)

    shade = img.copy()
    for gi, g in enumerate(scene.groups):
        colour = GROUP_COLOURS[gi % len(GROUP_COLOURS)]
        cv2.circle(shade, px(*g.center), pr(g.radius), colour, -1, cv2.LINE_AA)
    cv2.addWeighted(shade, 0.18, img, 0.82, 0, dst=img)
    for gi, g in enumerate(scene.groups):
        colour = GROUP_COLOURS[gi % len(GROUP_COLOURS)]
        thick = 2 if gi == scene.target_group else 1
        cv2.circle(img, px(*g.center), pr(g.radius), colour, thick, cv2.LINE_AA)
        cv2.drawMarker(img, px(*g.center), colour, cv2.MARKER_CROSS, 8, 1)
        for sx, sy, sh in g.spots:
            tip = px(sx + 0.3 * math.cos(sh), sy + 0.3 * math.sin(sh))
            cv2.circle(img, px(sx, sy), pr(robot_radius), SPOT_COLOUR, 1, cv2.LINE_AA)
            cv2.arrowedLine(img, px(sx, sy), tip, SPOT_COLOUR, 2, cv2.LINE_AA, tipLength=0.4)

    head = scene.head_yaw
    for i, (x, y) in enumerate(scene.positions):
        gi = int(scene.group_of[i])
        colour = GROUP_COLOURS[gi % len(GROUP_COLOURS)] if gi >= 0 else OUTLIER_COLOUR
        cv2.circle(img, px(x, y), pr(person_radius), colour, -1, cv2.LINE_AA)
        cv2.circle(img, px(x, y), pr(person_radius), (40, 40, 40), 1, cv2.LINE_AA)
        b = scene.body_yaw[i]
        cv2.line(
            img,
            px(x, y),
            px(x + 0.4 * math.cos(b), y + 0.4 * math.sin(b)),
            (30, 30, 30),
            2,
            cv2.LINE_AA,
        )
        hx, hy = x + 0.12 * math.cos(head[i]), y + 0.12 * math.sin(head[i])
        cv2.line(
            img,
            px(hx, hy),
            px(x + 0.32 * math.cos(head[i]), y + 0.32 * math.sin(head[i])),
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )

    if trail is not None and len(trail) > 1:
        pts = np.array([px(x, y) for x, y in trail], np.int32)
        cv2.polylines(img, [pts], False, (120, 160, 240), 1, cv2.LINE_AA)
    rx, ry, ryaw = robot_pose
    if fov is not None:
        reach = 3.0
        for side in (-0.5, 0.5):
            a = ryaw + side * fov
            cv2.line(
                img,
                px(rx, ry),
                px(rx + reach * math.cos(a), ry + reach * math.sin(a)),
                (150, 180, 250),
                1,
                cv2.LINE_AA,
            )
    cv2.circle(img, px(rx, ry), pr(robot_radius), ROBOT_COLOUR, -1, cv2.LINE_AA)
    cv2.line(
        img,
        px(rx, ry),
        px(rx + 0.35 * math.cos(ryaw), ry + 0.35 * math.sin(ryaw)),
        (255, 255, 255),
        2,
        cv2.LINE_AA,
    )
    for row, text in enumerate(labels or []):
        cv2.putText(
            img,
            text,
            (6, 16 + 16 * row),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (20, 20, 20),
            1,
            cv2.LINE_AA,
        )
    return img


def beside(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Put two RGB images side by side, scaling ``right`` to ``left``'s height."""
    h = left.shape[0]
    scale = h / right.shape[0]
    resized = cv2.resize(
        right, (int(round(right.shape[1] * scale)), h), interpolation=cv2.INTER_AREA
    )
    return np.concatenate([left, resized], axis=1)
