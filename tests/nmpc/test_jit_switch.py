"""The switch that picks compiled or NumPy kernels (controllers/nmpc/_jit.py)."""

from __future__ import annotations

import os

import pytest

from controllers.nmpc import _jit


@pytest.mark.parametrize("value", ["0", "false", "OFF", " no "])
def test_environment_turns_kernels_off(monkeypatch, value):
    monkeypatch.setenv("ROBUSTSETS_JIT", value)
    assert not _jit.enabled()


@pytest.mark.parametrize("value", ["1", "yes", ""])
def test_other_values_leave_the_choice_to_availability(monkeypatch, value):
    monkeypatch.setenv("ROBUSTSETS_JIT", value)
    assert _jit.enabled() == _jit.available()
    monkeypatch.delenv("ROBUSTSETS_JIT")
    assert _jit.enabled() == _jit.available()


def test_environment_changes_are_seen_at_once():
    old = os.environ.get("ROBUSTSETS_JIT")
    try:
        os.environ["ROBUSTSETS_JIT"] = "0"
        assert not _jit.enabled()
        os.environ["ROBUSTSETS_JIT"] = "1"
        assert _jit.enabled() == _jit.available()
    finally:
        if old is None:
            os.environ.pop("ROBUSTSETS_JIT", None)
        else:
            os.environ["ROBUSTSETS_JIT"] = old


def test_disabled_blocks_nest(monkeypatch):
    monkeypatch.delenv("ROBUSTSETS_JIT", raising=False)
    with _jit.disabled():
        with _jit.disabled():
            assert not _jit.enabled()
        assert not _jit.enabled()
    assert _jit.enabled() == _jit.available()


def test_module_from_source_is_keyed_by_content(monkeypatch, tmp_path):
    monkeypatch.setenv("ROBUSTSETS_CACHE_DIR", str(tmp_path))
    a = _jit.module_from_source("VALUE = 1\n", "switchtest")
    b = _jit.module_from_source("VALUE = 1\n", "switchtest")
    c = _jit.module_from_source("VALUE = 2\n", "switchtest")
    assert a is b and a.VALUE == 1 and c.VALUE == 2
    files = sorted(p.name for p in (tmp_path / "jit").glob("_rs_switchtest_*.py"))
    assert len(files) == 2
    assert _jit.cache_dir() == tmp_path / "jit"


def test_numba_accessor_matches_availability():
    if _jit.available():
        assert _jit.numba().njit is not None
    else:
        with pytest.raises(ImportError, match="robustsets\\[jit\\]"):
            _jit.numba()
