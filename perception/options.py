"""The perception wrapper's numeric options, checked without importing the wrapper.

A PPO policy file and its config record the options of
:class:`perception.wrapper.PerceptionObservation` it was trained behind; loading a policy
checks them, and must stay light (the wrapper pulls in the whole of perception).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

from fjoin_env.formations import FACE_TO_FACE_FROM_DEG

# The keyword arguments of PerceptionObservation that are plain numbers: what a policy file
# or a PPO config records of the perception it was trained on. None: may be None.
OPTIONS: dict[str, bool] = {
    "match_gate": False,
    "blend": False,
    "forget_s": False,
    "member_forget_s": False,
    "obstacle_memory_s": False,
    "member_out_of_view_s": True,
    "walker_forget_s": True,
    "settled_blend": False,
    "target_hold_s": True,
    "side_by_side_within_deg": False,
}


def option_number(name: str, value: Any) -> float:
    """``value`` of option ``name`` as a float; a ``ValueError`` naming it unless it is a
    finite number >= 0 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"perception option {name} must be a number, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and number >= 0):
        raise ValueError(f"perception option {name} must be finite and >= 0, got {value!r}")
    return number


def check_options(options: Mapping[str, Any]) -> dict[str, float | None]:
    """``options`` as keyword arguments of :class:`PerceptionObservation`, checked: an
    unknown name, or a value that is not a finite number >= 0 (``blend`` and
    ``settled_blend`` at most 1, ``side_by_side_within_deg`` below 135; ``None`` where
    :data:`OPTIONS` allows it), is a ``ValueError`` naming it."""
    if not isinstance(options, Mapping):
        raise ValueError(f"perception options must be a mapping, got {type(options).__name__}")
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise ValueError(
            f"unknown perception option(s) {', '.join(map(repr, unknown))}; known: "
            f"{', '.join(OPTIONS)}"
        )
    checked: dict[str, float | None] = {}
    for name, value in options.items():
        if value is None and OPTIONS[name]:
            checked[name] = None
            continue
        number = option_number(name, value)
        if name in ("blend", "settled_blend") and number > 1:
            raise ValueError(f"perception option {name} must be in [0, 1], got {value!r}")
        if name == "side_by_side_within_deg" and number >= FACE_TO_FACE_FROM_DEG:
            # Facings that far apart are face to face, whatever this says.
            raise ValueError(
                f"perception option {name} must be below {FACE_TO_FACE_FROM_DEG:g}, got {value!r}"
            )
        checked[name] = number
    return checked
