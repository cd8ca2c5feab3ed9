"""What the pinned-output tests share: comparing a fresh run with the recorded one, bitwise."""

from __future__ import annotations

from typing import Any

import pytest


def assert_pinned(pinned: dict[str, Any], now: dict[str, Any], mode: str, what: str) -> None:
    """Every recorded output of ``mode`` equals this run's; ``what`` names an item in messages.

    Different inputs are reported as such, not as output mismatches: the inputs test of each
    module says what changed and how to re-record.
    """
    if now["inputs"] != pinned["inputs"]:
        pytest.fail(f"inputs changed; see the module's test that the pinned {what}s are recorded")
    for k, (want, got) in enumerate(zip(pinned[mode], now[mode], strict=True)):
        assert got == want, f"{mode} {what} {k}"
