"""What a simulated person looks like: build, colours, arm pose and idle motion.

The physics only sees a footprint circle; the ego camera (``fjoin_env.camera``) draws the
person from these parameters through the articulated skeleton in ``fjoin_env.skeleton``.
Every draw comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARM_POSES: tuple[str, ...] = ("hanging", "gesturing", "holding_cup", "hands_in_pockets")
HANDS: tuple[str, ...] = ("right", "left")
FOOTPRINT_RADIUS = 0.22  # [m] shoulder half-width plus a margin, as seen from above

SKIN_TONES = np.array(
    [[255, 224, 196], [234, 192, 160], [198, 148, 110], [160, 110, 75], [110, 72, 48]],
    dtype=np.uint8,
)
HAIR_COLOURS = np.array(
    [[30, 25, 20], [70, 50, 30], [120, 90, 50], [200, 170, 110], [150, 150, 150]],
    dtype=np.uint8,
)
SHOE_COLOURS = np.array(
    [[35, 35, 40], [80, 55, 35], [200, 200, 200], [60, 60, 90]],
    dtype=np.uint8,
)


@dataclass(frozen=True)
class Appearance:
    """Parameters of one person's body and clothing (RGB colours)."""

    height: float  # [m] standing height, 1.50-1.95
    build: float  # shoulder and hip width factor, 0.85-1.2 (1 = average)
    skin_rgb: tuple[int, int, int]
    hair_rgb: tuple[int, int, int]
    shirt_rgb: tuple[int, int, int]
    trousers_rgb: tuple[int, int, int]
    arm_pose: str  # one of ARM_POSES
    sway_phase: float  # [rad] phase of the idle sway (and of gestures and gait)
    sway_amplitude: float  # [m] amplitude of the idle sway of the upper body
    dominant_hand: str = "right"  # the hand that gestures or holds the cup, one of HANDS
    long_sleeves: bool = True  # forearms in the shirt's colour, else bare skin
    gesture_frequency: float = 0.5  # [Hz] of the gesturing hand's oscillation
    shoe_rgb: tuple[int, int, int] = (35, 35, 40)

    def __post_init__(self) -> None:
        if self.arm_pose not in ARM_POSES:
            raise ValueError(f"unknown arm_pose {self.arm_pose!r}; known: " + ", ".join(ARM_POSES))
        if self.dominant_hand not in HANDS:
            raise ValueError(f"dominant_hand must be 'right' or 'left', got {self.dominant_hand!r}")
        if not 0.5 <= self.height <= 2.5:
            raise ValueError(f"height must be a person's height in metres, got {self.height}")
        if not 0.5 <= self.build <= 2.0:
            raise ValueError(f"build must be a width factor near 1, got {self.build}")


def sample_appearance(
    rng: np.random.Generator,
    height_range: tuple[float, float] = (1.50, 1.95),
    build_range: tuple[float, float] = (0.85, 1.2),
) -> Appearance:
    """Draw a person's appearance."""

    def colour() -> tuple[int, int, int]:
        r, g, b = (int(v) for v in rng.integers(20, 236, size=3))
        return r, g, b

    def pick(table: np.ndarray) -> tuple[int, int, int]:
        r, g, b = (int(v) for v in table[rng.integers(len(table))])
        return r, g, b

    # The first nine draws keep their order of the original model, so scenes stay comparable.
    return Appearance(
        height=float(rng.uniform(*height_range)),
        build=float(rng.uniform(*build_range)),
        skin_rgb=pick(SKIN_TONES),
        hair_rgb=pick(HAIR_COLOURS),
        shirt_rgb=colour(),
        trousers_rgb=colour(),
        arm_pose=str(ARM_POSES[rng.integers(len(ARM_POSES))]),
        sway_phase=float(rng.uniform(0.0, 2.0 * np.pi)),
        sway_amplitude=float(rng.uniform(0.0, 0.02)),
        dominant_hand="left" if rng.random() < 0.1 else "right",  # about 10 % left-handed
        long_sleeves=bool(rng.random() < 0.6),
        gesture_frequency=float(rng.uniform(0.3, 0.9)),
        shoe_rgb=pick(SHOE_COLOURS),
    )
