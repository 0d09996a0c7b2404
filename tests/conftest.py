"""Fixtures shared by every test folder."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; tests that need it skip (not fail) where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent")
    return SHARED_DATA


# The tiers (README "Test tiers"): every test that drives chromium is a `browser` test and every
# test of tests/service and tests/browser a `service` test, whether or not its module says so,
# so that `-m "not browser"` never starts chromium and the fast tier needs no running service.
BROWSER_FIXTURES = {"browser", "page"}
SERVICE_FOLDERS = (ROOT / "tests" / "service", ROOT / "tests" / "browser")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if BROWSER_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.browser)
        if any(item.path.is_relative_to(folder) for folder in SERVICE_FOLDERS):
            item.add_marker(pytest.mark.service)
