"""What is missing fails under CI=true and skips (with the reason) elsewhere."""

from __future__ import annotations

import json

import pytest

from tests.conftest import require_optional, require_shared

FAIL, SKIP = pytest.fail.Exception, pytest.skip.Exception


def _outcome(fn, *args):
    """(pytest outcome raised by ``fn`` or None, its message): caught here, so a skip cannot skip this test."""
    try:
        fn(*args)
    except (FAIL, SKIP) as exc:
        return type(exc), str(exc)
    return None, ""


@pytest.mark.parametrize("ci, expected", [("true", FAIL), ("", SKIP)])
def test_missing_shared_data_fails_under_ci_and_skips_elsewhere(monkeypatch, tmp_path, ci, expected):
    monkeypatch.setenv("CI", ci)
    monkeypatch.setenv("FGNLOS_DATA", str(tmp_path))
    kind, msg = _outcome(require_shared, "no-such-drive")
    assert kind is expected and msg.startswith(f"shared data missing: {tmp_path / 'no-such-drive'}")
    (tmp_path / "a-drive").mkdir()
    assert require_shared("a-drive") == tmp_path / "a-drive"


@pytest.mark.parametrize("ci, expected", [("true", FAIL), ("", SKIP)])
def test_missing_optional_package_fails_under_ci_and_skips_elsewhere(monkeypatch, ci, expected):
    monkeypatch.setenv("CI", ci)
    kind, msg = _outcome(require_optional, "no_such_pkg_x", "pip install x")
    assert kind is expected
    assert msg.startswith("optional package no_such_pkg_x does not import") and msg.endswith("install it with: pip install x")
    assert require_optional("json", "-") is json
