"""The kept result buffers of the compiled exchange phase (compiled/qp_buffers.py).

A QP's result arrays come from a per-thread set that no earlier result refers to any
more.  What must hold:

- a result (or any part of it: a sub-view, one array, the terminal stage, the
  back-propagation buffers, a memoryview) that a caller keeps never changes when later
  QPs of the same dimensions are solved -- compared against copies taken at once;
- a QP solved on a reused set (stale contents of earlier QPs, of every kind of end:
  optimal, hand-back, ended, not convex) gives bitwise the same outcome as on freshly
  allocated buffers (the previous glue), and to 1e-12 that of the Python loop on the
  compiled stage kernels and that of the NumPy reference (``compiled.disabled()``);
- the sets of dropped results are reused (nothing is allocated once the pool is warm),
  and the pool never holds more than ``KEPT`` sets.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import assert_close
from test_compiled_exchange import _qp, _same_outcome, _solve

from controllers.nmpc import compiled
from controllers.nmpc.compiled import qp as qp_driver
from controllers.nmpc.compiled import qp_buffers

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _arrays(out: Any, raw: bool = True) -> dict[str, np.ndarray]:
    """Copies of an outcome's arrays: the solution, the factorisation's fields and what
    its methods give (the forward run from a fixed δx0, the stage factors of every
    constrained stage, Ĉ_x(0)); with ``raw`` also the compiled run's whole buffers
    (whose entries the kernels do not use are undefined, as in fresh ``np.empty``)."""
    got: dict[str, np.ndarray] = {}
    if out.sol is not None:
        for f in ("dx", "du", "dlam", "dmu", "dmub"):
            got[f] = np.array(getattr(out.sol, f))
        got["viol"] = np.array(out.sol.initial_violation)
    fac = out.fac
    if fac is None:
        return got
    for f in ("K", "kff", "Sa", "Zuu", "tau", "reduced_pd", "kinds"):
        got[f] = np.array(getattr(fac, f))
    got["inconsistent"] = np.array(fac.inconsistent)
    for f in ("S", "s", "Chat", "chat", "B", "idx_b", "inconsistent"):
        got["terminal." + f] = np.array(getattr(fac.terminal, f))
    got["Chat0"] = np.array(fac.Chat0)
    if fac.N:
        v = np.linspace(-1.0, 1.0, fac.K.shape[2])
        fw = fac.forward(v)
        for f in ("dx", "du", "dlam", "dmu", "dmub"):
            got["forward." + f] = np.array(getattr(fw, f))
    for k, stf in fac.constrained.items():
        for f, val in vars(stf).items():
            got[f"stage{k}.{f}"] = np.array(val)
    be = fac.backend
    if raw and be is not None:
        for f in ("SB", "KA", "kind", "R", "rowidx"):
            got["backend." + f] = np.array(getattr(be, f))
        for f in ("Ga", "Ha", "Ca", "Cba"):
            got["blocks." + f] = np.array(getattr(be.blocks, f))
        for f in ("BPF", "BPG", "CH", "BPI", "status", "worst"):
            got["bp." + f] = np.array(getattr(be.bp, f))
    return got


def _bitwise(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k], equal_nan=True), k


def _pool(N: int, nx: int, nu: int, nc: int, ncs: int) -> list[Any]:
    return qp_driver._Scratch.of(N, nx, nu, nc, ncs).pool


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 10), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 4), ncs=st.integers(0, 2))
def test_kept_results_never_change(seed, N, nx, nu, nc, ncs):
    kept = _solve(_qp(seed, N, nx, nu, nc, ncs), True)
    before = _arrays(kept)
    for j in range(1, 2 * qp_buffers.KEPT + 2):  # more QPs than the pool keeps sets
        _solve(_qp(seed + j, N, nx, nu, nc, ncs), True)
    _bitwise(_arrays(kept), before)


def _part(out: Any, part: str) -> Any:
    """One piece of an outcome, by name."""
    fac, sol = out.fac, out.sol
    pieces = {"K[0]": lambda: fac.K[0], "sol.dmu": lambda: sol.dmu,
              "terminal": lambda: fac.terminal, "bp.BPF": lambda: fac.backend.bp.BPF,
              "bp": lambda: fac.backend.bp, "memoryview(dx)": lambda: memoryview(sol.dx),
              "blocks.Ha[1:]": lambda: fac.backend.blocks.Ha[1:],
              "backend": lambda: fac.backend, "Sa": lambda: fac.Sa}
    return pieces[part]()


@pytest.mark.parametrize("part", ["K[0]", "sol.dmu", "terminal", "bp.BPF", "bp",
                                  "memoryview(dx)", "blocks.Ha[1:]", "backend", "Sa"])
def test_a_kept_part_of_a_result_never_changes(part):
    """Only one piece of the result is kept (the rest dropped): that piece must not be
    overwritten by the later QPs that reuse the other sets."""
    N, nx, nu, nc, ncs = 6, 3, 1, 2, 1  # (state rows: real bp buffers)
    for seed in range(50):  # a QP the kernels solved: its result is on a kept set
        out = _solve(_qp(seed, N, nx, nu, nc, ncs), True)
        if out.sol is not None and any(out.fac.K is b.gains[0]
                                       for b in _pool(N, nx, nu, nc, ncs)):
            break
    else:
        raise AssertionError("no QP solved by the kernels")
    piece = _part(out, part)

    def values() -> list[np.ndarray]:
        if part == "terminal":
            return [np.array(piece.S), np.array(piece.s)]
        if part == "bp":
            return [np.array(piece.BPF), np.array(piece.BPI), np.array(piece.CH)]
        if part == "backend":
            return [np.array(piece.SB), np.array(piece.KA), np.array(piece.bp.BPF)]
        return [np.array(piece)]

    before = values()
    del out
    for j in range(1, 2 * qp_buffers.KEPT + 2):
        _solve(_qp(seed + j, N, nx, nu, nc, ncs), True)
    for a, b in zip(values(), before, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 10), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 4), ncs=st.integers(0, 2),
       budget=st.sampled_from([60, 3, 2]))
def test_reused_sets_give_the_outcome_of_fresh_buffers(seed, N, nx, nu, nc, ncs, budget):
    """QP B after QP A (B runs on A's set, with A's contents) equals B on new buffers
    bitwise, and the reference loop to 1e-12."""
    b_args = _qp(seed + 1, N, nx, nu, nc, ncs)
    _pool(N, nx, nu, nc, ncs).clear()
    fresh = _solve(b_args, True, budget)  # (new buffers: the pool was empty)
    fresh_arrays = _arrays(fresh, raw=False)
    status = (fresh.status, fresh.solves, fresh.adds, fresh.drops)
    del fresh
    _solve(_qp(seed, N, nx, nu, nc, ncs), True, budget)  # A: its set is free afterwards
    reused = _solve(b_args, True, budget)
    assert (reused.status, reused.solves, reused.adds, reused.drops) == status
    _bitwise(_arrays(reused, raw=False), fresh_arrays)
    _same_outcome(reused, _solve(b_args, False, budget))
    with compiled.disabled():  # the NumPy reference recursion and loop
        _same_as_reference(reused, _solve(b_args, True, budget))


def _same_as_reference(a: Any, ref: Any) -> None:
    """The outcome against the NumPy reference's: counts and working sets exactly, the
    step, multipliers, gains and S(k), T(k) to 1e-12.  (Sa[k, nx, nx] is left out: the
    compiled run keeps the value function's constant there, the reference 0.)"""
    assert (a.status, a.solves, a.adds, a.drops, a.bland) == (
        ref.status, ref.solves, ref.adds, ref.drops, ref.bland)
    assert np.array_equal(a.work.Wc, ref.work.Wc)
    assert np.array_equal(a.work.Wb, ref.work.Wb)
    if ref.sol is None:
        assert a.sol is None
        return
    for f in ("dx", "du", "dlam", "dmu", "dmub"):
        assert_close(getattr(a.sol, f), getattr(ref.sol, f), f)
    nx = a.fac.K.shape[2]
    assert_close(a.fac.K, ref.fac.K, "K")
    assert_close(a.fac.kff, ref.fac.kff, "kff")
    assert_close(a.fac.Sa[:, :nx, :], ref.fac.Sa[:, :nx, :], "S, T")


def test_every_end_on_reused_sets_matches_fresh_buffers(monkeypatch):
    """The ends of test_compiled_exchange's mix (optimal, hand-back, ended, not convex),
    each solved after another QP of the same dimensions, equal fresh-buffer solves."""
    ends: list[str] = []
    real = qp_driver.compiled_exchange

    def spy(*a: Any, **kw: Any) -> Any:
        end = real(*a, **kw)
        ends.append(end.status)
        return end

    monkeypatch.setattr(qp_driver, "compiled_exchange", spy)
    cases = [(s, 10, 3, 1 + s % 3, 2 * (1 + s % 3), s % 2) for s in range(24)]
    for seed, N, nx, nu, nc, ncs in cases:
        args = _qp(seed, N, nx, nu, nc, ncs, bounds=seed % 4 != 3)
        for budget in (60, 3):
            _pool(N, nx, nu, nc, ncs).clear()
            fresh = _solve(args, True, budget)
            want = (fresh.status, fresh.solves, fresh.adds, fresh.drops,
                    fresh.work.Wc.copy(), fresh.work.Wb.copy(), _arrays(fresh, raw=False))
            del fresh
            _solve(_qp(seed + 100, N, nx, nu, nc, ncs), True, budget)  # stale contents
            again = _solve(args, True, budget)
            assert (again.status, again.solves, again.adds, again.drops) == want[:4]
            assert np.array_equal(again.work.Wc, want[4])
            assert np.array_equal(again.work.Wb, want[5])
            _bitwise(_arrays(again, raw=False), want[6])
    assert {"optimal", "handoff", "ended"} <= set(ends), set(ends)


def test_not_convex_end_on_a_reused_set():
    """A QP whose Z_uu is not positive definite (the kernel's ``"not_convex"`` end, the
    reference then raises under the "none" rule) after a convex QP of the same
    dimensions: the same end and counts as on fresh buffers."""
    args = _qp(5, 6, 2, 1, 2, 0)
    ocp, lin, it, x0, data = args
    data.Huu[...] = -1e4  # every stage's Z_uu negative
    seen: set[bytes] = set()

    def end() -> Any:
        return qp_driver.compiled_exchange(lin, x0 - it.x[0], _copy(data), it.Wc.copy(),
                                           it.Wb.copy(), seen, 0, 0, 0, 59, 1e-9, 1e-9,
                                           1e-10)

    _pool(6, 2, 1, 2, 0).clear()
    first = end()
    _solve(_qp(6, 6, 2, 1, 2, 0), True)
    again = end()
    assert first.status == again.status == "not_convex"
    assert (first.solves, first.adds, first.drops) == (again.solves, again.adds,
                                                       again.drops)


def _copy(data: Any) -> Any:
    return dataclasses.replace(data, Wc=data.Wc.copy(), Wb=data.Wb.copy())


def test_dropped_results_sets_are_reused(monkeypatch):
    made = []
    real = qp_buffers.QPBuffers.allocate.__func__  # type: ignore[attr-defined]

    def count(cls: Any, *a: Any) -> Any:
        made.append(a)
        return real(cls, *a)

    monkeypatch.setattr(qp_buffers.QPBuffers, "allocate", classmethod(count))
    _pool(8, 3, 1, 2, 1).clear()
    kept = []
    for seed in range(12):
        out = _solve(_qp(seed, 8, 3, 1, 2, 1), True)
        if seed < 2:
            kept.append(out)  # two results held for the whole run
        del out
    # the two kept sets and one that all the others reuse, and one more while a QP whose
    # exchange phase hands over to the compiled primal phase holds two (its stage blocks,
    # cached in the QP's data and kept by its factorisation, and the primal solves')
    assert 1 <= len(made) <= 4
    assert len(_pool(8, 3, 1, 2, 1)) <= qp_buffers.KEPT
    for _ in range(3 * qp_buffers.KEPT):  # results kept: new sets, the pool stays bounded
        kept.append(_solve(_qp(1, 8, 3, 1, 2, 1), True))
    assert len(_pool(8, 3, 1, 2, 1)) == qp_buffers.KEPT


def test_terminal_rows_of_an_earlier_qp_do_not_leak_into_a_later_one():
    """QP A holds a working state row at N (the terminal kernel writes row N of the
    back-propagation buffers); QP B of the same dimensions has no terminal rows.  B on
    A's set (zeroed again) has B's fresh-buffer terminal stage: no rows."""
    N, nx, nu, nc, ncs = 6, 3, 2, 4, 1
    b_args = _qp(3, N, nx, nu, nc, ncs, bounds=True)
    b_args[1].Cb[...] = -10.0  # (no state row is ever violated: B never has rows at N)
    b_args[4].cb[...] = -10.0
    _pool(N, nx, nu, nc, ncs).clear()
    fresh = _solve(b_args, True)
    assert fresh.status == "optimal" and fresh.fac.terminal.idx_b.shape == (0,)
    want = _arrays(fresh, raw=False)
    del fresh
    wrote_rows = 0
    for seed in range(12):
        a_args = _qp(seed, N, nx, nu, nc, ncs, bounds=True)
        a_args[2].Wb[N] = True
        pool = _pool(N, nx, nu, nc, ncs)
        pool.clear()  # (A's set becomes the only one: B takes it)
        _solve(a_args, True)
        wrote_rows += int(pool[0].bp.BPI[N, 2] > 0)
        again = _solve(b_args, True)
        _bitwise(_arrays(again, raw=False), want)
        del again
    assert wrote_rows  # (A left terminal rows in the set B reuses)
