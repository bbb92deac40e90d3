"""Where the tests find the shared test data: beside the checkout, never by a machine path.

The real QTM exports live in ``../shared/testdata/qtm`` relative to the
repository root.  Where they are missing the tests that read them skip, unless
``MASTSWAY_REQUIRE_TESTDATA=1`` (set by ``.ci/run``): then the session fails
before any test runs (see ``conftest.py``), so CI can never pass by skipping
the only checks against real files.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
QTM_DATA = SHARED / "testdata" / "qtm"
REQUIRE_ENV = "MASTSWAY_REQUIRE_TESTDATA"


def testdata_required() -> bool:
    """True when the environment demands the test data (CI)."""
    return os.environ.get(REQUIRE_ENV, "") not in ("", "0")


def missing_testdata() -> str | None:
    """Why the QTM test data cannot be used, or None when it is there."""
    if not (QTM_DATA / "expected.json").is_file():
        return f"QTM test data not found at {QTM_DATA} (../shared/testdata/qtm beside the checkout)"
    return None


#: mark for tests that read the real QTM files: skip without them (a failure under CI, see conftest)
needs_qtm_data = pytest.mark.skipif(missing_testdata() is not None and not testdata_required(),
                                    reason=missing_testdata() or "")
