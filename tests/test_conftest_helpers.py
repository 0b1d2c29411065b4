"""What is missing fails under CI=true and skips (with the reason) elsewhere."""

from __future__ import annotations

import pytest

from tests.conftest import require_optional, require_shared


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception), ("", pytest.skip.Exception)])
def test_missing_shared_data_fails_under_ci_and_skips_elsewhere(monkeypatch, tmp_path, ci, outcome):
    monkeypatch.setenv("CI", ci)
    monkeypatch.setenv("FGNLOS_DATA", str(tmp_path))
    with pytest.raises(outcome, match=f"shared data missing: {tmp_path}/no-such-drive"):
        require_shared("no-such-drive")
    (tmp_path / "a-drive").mkdir()
    assert require_shared("a-drive") == tmp_path / "a-drive"


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception), ("", pytest.skip.Exception)])
def test_missing_optional_package_fails_under_ci_and_skips_elsewhere(monkeypatch, ci, outcome):
    monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="optional package no_such_pkg_x does not import .* install it with: pip install x"):
        require_optional("no_such_pkg_x", "pip install x")
    import json

    assert require_optional("json", "-") is json
