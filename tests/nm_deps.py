"""Test dependencies that must be there: a missing Lava, Brian2, brian2-loihi or SANA-FE FAILS
the tests that need it (never a silent skip).

On a developer's machine without them, ``NEUROMAP_ALLOW_MISSING_BACKENDS=1`` turns those failures
into skips. CI never sets it (``make test`` does not either)."""
from __future__ import annotations

import importlib
import os

import pytest

ALLOW_ENV = "NEUROMAP_ALLOW_MISSING_BACKENDS"


def allowed() -> bool:
    return os.environ.get(ALLOW_ENV, "") == "1"


def require(module: str, what: str | None = None):
    """Import ``module`` (e.g. ``"lava"``) or fail the test (skip only with $NEUROMAP_ALLOW_MISSING_BACKENDS=1).

    Called at module level it fails the whole test module at collection."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        msg = f"{what or module} is required but cannot be imported ({type(exc).__name__}: {exc})"
        if allowed():
            pytest.skip(f"{msg}; skipped because {ALLOW_ENV}=1", allow_module_level=True)
        pytest.fail(f"{msg}; install it (make setup) or set {ALLOW_ENV}=1 to skip on a dev machine",
                    pytrace=False)


def require_backend(name: str):
    """``neuromap.snn.get_backend(name)`` or fail (a backend whose package is missing is an error)."""
    from neuromap.errors import UserError
    from neuromap.snn import get_backend

    try:
        return get_backend(name)
    except UserError as exc:
        if allowed():
            pytest.skip(f"backend {name}: {exc}; skipped because {ALLOW_ENV}=1")
        pytest.fail(f"backend {name}: {exc}", pytrace=False)
