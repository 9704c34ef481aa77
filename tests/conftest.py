"""Shared fixtures: where the real data lives, and how to skip without it."""

import os
from pathlib import Path

import pytest

#: Real images by other people: ../shared/data beside the project's clone (see
#: ../shared/data/README.md there), or the folder SKETCHSOUP_SHARED_DATA names.
SHARED_DATA = Path(
    os.environ.get("SKETCHSOUP_SHARED_DATA")
    or Path(__file__).resolve().parents[1].parent / "shared" / "data"
)


def require_shared():
    """True when a missing ../shared/data must fail the run instead of skipping (CI)."""
    return os.environ.get("SKETCHSOUP_REQUIRE_SHARED", "") not in ("", "0")


def shared_path(*parts):
    """Return a path under the real data folder, or skip (fail under CI) when absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        reason = (
            f"needs the real dataset '{'/'.join(parts)}' (images by other people, not shipped "
            "with sketchsoup_nb; the same code is tested on generated data). The developers "
            "keep such data in shared/data beside their clone; to run this test, point "
            "SKETCHSOUP_SHARED_DATA at a folder holding it (README.md, 'Real datasets' and "
            "'Tests and benchmarks')"
        )
        if require_shared():
            pytest.fail(f"{reason}, but SKETCHSOUP_REQUIRE_SHARED=1 requires it ({path})")
        pytest.skip(reason)
    return path


@pytest.fixture
def shared():
    """The shared_path function, as a fixture."""
    return shared_path
