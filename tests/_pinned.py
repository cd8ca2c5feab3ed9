"""What the pinned-output tests share: comparing a fresh run with the recorded one, bitwise."""

from __future__ import annotations

import platform
from importlib import metadata
from typing import Any

import pytest

# What the outputs' last bits depend on besides fjoin: the Python and C library's math
# (math.sin, math.hypot), numpy's kernels, OpenCV's rendering. A machine set up afresh on
# 2026-12-22 (Python 3.11.7) generated other scenes and frames than the one these files were
# first recorded on, under numpy 2.2.6, 2.3.5, 2.4.5 and 2.4.6 alike. constraints.txt pins
# the libraries; the files record all of them, and the bitwise tests run only where they match.
LIBRARIES = ("numpy", "scipy", "scikit-learn", "opencv-python-headless", "pymunk")


def library_versions() -> dict[str, str]:
    versions = {name: metadata.version(name) for name in LIBRARIES}
    versions["python"] = platform.python_version()
    versions["libc"] = " ".join(platform.libc_ver())
    return versions


def skip_unless_recorded_libraries(pinned: dict[str, Any]) -> None:
    """Skip, naming them, unless Python, the C library and the libraries are the versions the
    file was recorded with: bitwise outputs hold only for the same numerics (install with
    ``-c constraints.txt``)."""
    recorded, running = pinned.get("versions", {}), library_versions()
    differ = [
        f"{n} {recorded.get(n)} (running {v})" for n, v in running.items() if recorded.get(n) != v
    ]
    if differ:
        pytest.skip("pinned with other library versions: " + ", ".join(differ))


def assert_pinned(pinned: dict[str, Any], now: dict[str, Any], mode: str, what: str) -> None:
    """Every recorded output of ``mode`` equals this run's; ``what`` names an item in messages.

    Different inputs are reported as such, not as output mismatches: the inputs test of each
    module says what changed and how to re-record.
    """
    skip_unless_recorded_libraries(pinned)
    if now["inputs"] != pinned["inputs"]:
        pytest.fail(f"inputs changed; see the module's test that the pinned {what}s are recorded")
    for k, (want, got) in enumerate(zip(pinned[mode], now[mode], strict=True)):
        assert got == want, f"{mode} {what} {k}"
