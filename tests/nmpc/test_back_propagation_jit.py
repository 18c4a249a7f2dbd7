"""The compiled back-propagated (SVD) stages and terminal rows against the NumPy reference.

controllers/nmpc/compiled/back_propagation_kernels.py takes every stage the other stage
kernels hand back: more working rows than inputs (rows sent to k-1), rows received from
k+1, working state rows at interior stages and at N.  Random working sets that force
those stages (hypothesis) are factorised on the compiled path and inside
``compiled.disabled()``: K, k, [S | T], Z_uu to 1e-12, the forward run's δx, δu, δλ, δμ,
δμ̄ to 1e-11 (they pass through the SVDs), the inconsistency, Ĉ_x(0) and every stage's
multiplier map (singular vectors are compared as spans and products that do not depend
on their signs or basis: the compiled null-space stages use .svd_kernels, not gesdd);
independently, a regular working set's step is the dense KKT solve of the same QP.  The
compiled exchange phase keeps such QPs in its kernels (no hand-back).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import dense_eqp_solve, qp_args_of, random_eqp

from controllers.nmpc import compiled
from controllers.nmpc.compiled import qp as qp_driver
from controllers.nmpc.engine.active_set import QPOptions, solve_qp
from controllers.nmpc.engine.factorization import StageKind
from controllers.nmpc.engine.recursion import factorize
from robustsets.errors import NumericalError
from robustsets.tolerance import DEFAULT

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _close(a, b, name, rel):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, name
    scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=0, atol=rel * scale, err_msg=name)


def _working_sets(rng, N, nu, nc, ncs, dense):
    """Working sets with over-determined stages (more rows than inputs), interior and
    terminal state rows."""
    Wc = rng.random((N, nc)) < dense
    for k in rng.choice(N, max(1, N // 3), replace=False):
        Wc[k, : min(nc, nu + 1)] = True  # more rows than inputs when nc > nu
    Wb = rng.random((N + 1, ncs)) < dense / 2
    return Wc, Wb


def _both(data):
    out = []
    for off in (False, True):
        try:
            if off:
                with compiled.disabled():
                    out.append(factorize(data, DEFAULT, convexify=False))
            else:
                out.append(factorize(data, DEFAULT, convexify=False))
        except NumericalError as exc:
            out.append(str(exc))
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 10), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(1, 4), ncs=st.integers(0, 2),
       dense=st.floats(0.1, 0.6), affine=st.booleans())
def test_back_propagated_stages_match_numpy(seed, N, nx, nu, nc, ncs, dense, affine):
    rng = np.random.default_rng(seed)
    Wc, Wb = _working_sets(rng, N, nu, nc, ncs, dense)
    data = random_eqp(rng, N, nx, nu, nc, ncs, Wc, Wb, affine=affine)
    fac, ref = _both(data)
    if isinstance(ref, str):  # a reduced Hessian that is not positive definite
        assert fac == ref
        return
    # Two backward-stable SVDs (the compiled null-space stages use .svd_kernels) agree to
    # eps times the problem's amplification: the growth of Z_uu along the backward run
    # (up to 1e7 for these random problems) bounds it (measured with .svd_kernels in all
    # compiled stages: difference / growth <= 4.3e-14 over 400 problems).
    amp = max(1.0, float(np.abs(ref.Zuu).max()) / max(1.0, float(np.abs(data.Huu).max())))

    def close(a, b, name, rel):
        _close(a, b, name, max(rel, 2e-13 * amp))

    for name in ("K", "kff", "Zuu", "tau"):
        close(getattr(fac, name), getattr(ref, name), name, 1e-12)
    close(fac.Sa[:, :-1], ref.Sa[:, :-1], "[S | T]", 1e-12)
    # (the residual of dependent rows: O(1) when they are inconsistent, rounding -- up to
    # 1.5e-10 seen, in either path -- when they are consistent; the QPs compare it with
    # tolerances >= 1e-9)
    assert fac.inconsistent == pytest.approx(ref.inconsistent, rel=1e-9, abs=1e-9)
    bp = fac.kinds == StageKind.BACK_PROPAGATED  # (the reference has no DETERMINED or
    assert not (bp & (ref.kinds != StageKind.BACK_PROPAGATED)).any()  # NULL_SPACE kinds)
    assert not fac.solved  # every back-propagated stage was taken by the kernel
    assert fac.Chat0.shape == ref.Chat0.shape
    P, Q = fac.Chat0.T @ fac.Chat0, ref.Chat0.T @ ref.Chat0  # the row space (basis-free)
    close(P, Q, "span of Chat(0)", 1e-10)
    a_st, b_st = fac.constrained, ref.constrained
    assert set(a_st) == set(b_st)
    for k in np.flatnonzero(bp).tolist():
        a, b = a_st[k], b_st[k]
        np.testing.assert_array_equal(a.idx_c, b.idx_c)
        np.testing.assert_array_equal(a.idx_b, b.idx_b)
        assert a.p2 == b.p2 and a.Chat.shape == b.Chat.shape
        # the multipliers of the stage's own rows are basis-free; those of the rows from
        # k+1 are in the basis of Ĉ_x(k+1) (orthonormal rows, sign and basis free):
        # Ĉ_x(k+1)^T ω is the part that is
        own = np.r_[0:len(a.idx_c), len(a.idx_c) + a.p2:a.Om.shape[0]]
        close(a.Om[own], b.Om[own], f"Om({k}) of its rows", 1e-10)
        if a.p2:
            if k + 1 == N:
                up_a, up_b = fac.terminal.Chat, ref.terminal.Chat
            else:
                up_a, up_b = a_st[k + 1].Chat, b_st[k + 1].Chat
            rec = slice(len(a.idx_c), len(a.idx_c) + a.p2)
            close(up_a.T @ a.Om[rec], up_b.T @ b.Om[rec], f"Om({k}) of rows from k+1",
                  1e-10)
        close(a.V0 @ a.V0.T, b.V0 @ b.V0.T, f"null space({k})", 1e-10)
    dx0 = rng.standard_normal(nx)
    for aff in (True, False):
        sa = fac.forward(dx0, affine=aff)
        with compiled.disabled():
            sb = ref.forward(dx0, affine=aff)
        for name in ("dx", "du", "dlam", "dmu", "dmub"):
            close(getattr(sa, name), getattr(sb, name), f"{name} (affine={aff})", 1e-11)
        assert sa.initial_violation == pytest.approx(sb.initial_violation, rel=1e-9,
                                                     abs=1e-12)


def test_back_propagated_step_is_the_dense_kkt_solution():
    """An independent check: regular working sets (Ĉ_x(0) empty) with over-determined
    stages, state rows and terminal rows solve the dense KKT system of the QP."""
    checked = 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        N, nx, nu, nc, ncs = 8, 4, 1 + seed % 2, 3, 2
        Wc = np.zeros((N, nc), bool)
        Wc[5, :] = True  # three rows, one or two inputs: rows sent back to stage 4
        Wc[2, 0] = True
        Wb = np.zeros((N + 1, ncs), bool)
        Wb[3, 0] = True
        Wb[N, 1] = seed % 3 == 0
        data = random_eqp(rng, N, nx, nu, nc, ncs, Wc, Wb)
        fac = factorize(data, DEFAULT, convexify=False)
        assert (fac.kinds == StageKind.BACK_PROPAGATED).any() and not fac.solved
        if fac.Chat0.shape[0] or fac.inconsistent > 1e-9:
            continue
        dx0 = rng.standard_normal(nx)
        sol = fac.forward(dx0)
        dx, du, dlam, dmu, dmub, regular = dense_eqp_solve(data, dx0)
        assert regular
        for name, a, b in (("dx", sol.dx, dx), ("du", sol.du, du), ("dlam", sol.dlam, dlam),
                           ("dmu", sol.dmu, dmu), ("dmub", sol.dmub, dmub)):
            _close(a, b, name, 1e-8)
        checked += 1
    assert checked >= 30, checked


def test_exchange_phase_keeps_back_propagated_stages_compiled(monkeypatch):
    """QPs whose working sets need back-propagated stages (two upper bounds on one input
    active at a stage: one row goes back to k-1) stay in the kernel (no hand-back) and give
    the reference loop's outcome."""
    ends: list[tuple[str, bool]] = []
    real = qp_driver.compiled_exchange

    def spy(*args, **kw):
        end = real(*args, **kw)
        bp = end.fac is not None and bool((end.fac.kinds == StageKind.BACK_PROPAGATED).any())
        ends.append((end.status, bp))
        return end

    monkeypatch.setattr(qp_driver, "compiled_exchange", spy)

    def fz(d, force_project=False):
        return factorize(d, DEFAULT, convexify=False, reuse=True), False

    for seed in range(60):
        rng = np.random.default_rng(seed)
        N, nx, nu, nc, ncs = 10, 3, 1, 3, 0
        data = random_eqp(rng, N, nx, nu, nc, ncs)
        for a in (data.hu, data.hx, data.d):
            a *= 0.25
        data.Cx[:, :2, 2] = 0.0
        data.Cx[:, 2, 2] = 0.3  # rows 0, 1 and 2: C_u = 1, -1, 1
        data.Cu[...] = np.array([[1.0], [-1.0], [1.0]])
        data.c[...] = -rng.uniform(0.05, 0.4, (N, nc))
        data.c[:, 2] = -5.0
        ks = rng.choice(N, 2, replace=False)
        data.c[ks, 2] = data.c[ks, 0] - 0.01  # b2 close to b0 at two stages
        ocp, lin, it, x0, _ = qp_args_of(rng, data, 0.05)
        out = []
        for on in (True, False):
            fresh = dataclasses.replace(data, Wc=data.Wc.copy(), Wb=data.Wb.copy())
            opts = QPOptions(tol=1e-9, tolerance=DEFAULT, compiled_exchange=on)
            out.append(solve_qp(ocp, lin, it, x0, fresh, 60, opts, fz))
        a, b = out
        assert (a.status, a.solves, a.adds, a.drops) == (b.status, b.solves, b.adds, b.drops)
        np.testing.assert_array_equal(a.work.Wc, b.work.Wc)
        np.testing.assert_array_equal(a.work.Wb, b.work.Wb)
        if b.sol is not None:
            for f in ("dx", "du", "dlam", "dmu", "dmub"):
                _close(getattr(a.sol, f), getattr(b.sol, f), f, 1e-11)
    assert all(status != "handoff" for status, _ in ends), ends
    assert ends.count(("optimal", True)) >= 3, ends  # solved in the kernel with such stages


def test_warm_up_runs_the_back_propagation_kernels(monkeypatch):
    """warm_back_propagation calls both kernels (so they are compiled or loaded)."""
    from controllers.nmpc.compiled import back_propagation_kernels as bpk
    from controllers.nmpc.compiled.back_propagation import warm_back_propagation

    calls: list[str] = []
    for name in ("chain", "terminal", "multipliers"):
        real = getattr(bpk, name)

        def spy(*args, _real=real, _name=name):
            calls.append(_name)
            return _real(*args)

        monkeypatch.setattr(bpk, name, spy)
    warm_back_propagation()
    assert {"chain", "terminal", "multipliers"} <= set(calls), calls
