"""The compiled evaluation drivers (compiled/driver_source.py: ``lin_first`` with ``rk_second``,
``lin_full``, ``merit``, ``shift_tail``) against the NumPy reference (``compiled.disabled()``).

``OptimalControlProblem.linearize`` (first and second order), ``merit_parts``, the
merit parts from a linearisation, the KKT components of a compiled linearisation and
``check_state``: every array and number equal to the reference to 1e-12 (relative to
max(1, |value|)), NaN where the reference has NaN, ``(inf, inf)`` merit values where the
reference has them, on random points (hypothesis) of models with Runge-Kutta and
discrete dynamics, with and without mixed and state constraints (nc = 0, ncs = 0), and
horizons down to N = 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import GENERATED_MODELS, generated_ocp
from nmpc_testlib import LINEARIZATION_FIELDS as FIELDS
from nmpc_testlib import random_point as _point

from controllers.nmpc import ActiveSetSQP, OptimalControlProblem, compiled
from controllers.nmpc.engine.iterate import Iterate
from controllers.nmpc.engine.kkt import kkt_components
from robustsets.errors import DimensionMismatchError, InvalidInputError

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)

MODELS = GENERATED_MODELS


def _ocp(name: str, N: int) -> OptimalControlProblem:
    return generated_ocp(name, N)


def _close(a, b, name):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, name
    finite = b[np.isfinite(b)]
    scale = max(1.0, float(np.abs(finite).max())) if finite.size else 1.0
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=name)


def _compare(got, ref, tag):
    for name in FIELDS:
        _close(getattr(got, name), getattr(ref, name), f"{tag} {name}")
    _close(got.objective, ref.objective, f"{tag} objective")
    _close(got.Phi, ref.Phi, f"{tag} Phi")


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), N=st.sampled_from([1, 2, 7]),
       seed=st.integers(0, 10**6), scale=st.sampled_from([0.1, 1.0, 3.0]))
def test_linearize_matches_reference(name, N, seed, scale):
    ocp = _ocp(name, N)
    data = _point(ocp, seed, scale)
    with np.errstate(all="ignore"):
        first = ocp.linearize(*data, second_order=False)
        second = ocp.linearize(*data, second_order=True)
        assert ocp.model.kernels.mod is not None  # the compiled path ran
        with compiled.disabled():
            ref = ocp.linearize(*data)
    _compare(second, ref, f"{name} N={N} second order")
    _compare(first, ref, f"{name} N={N} first order (Hessians on access)")
    assert "merit_sums" in first.extra  # the compiled driver made it


@pytest.mark.parametrize("name", sorted(MODELS))
def test_linearization_arrays_fresh_contiguous_and_private(name):
    """C-contiguous float64 fields, no memory shared between two linearisations, and the
    Hessians of a first-order linearisation from private copies of the inputs."""
    ocp = _ocp(name, 5)
    data = _point(ocp, 3)
    eager = ocp.linearize(*data)
    a = ocp.linearize(*[d.copy() for d in data], second_order=False)
    mine = [d.copy() for d in data]
    b = ocp.linearize(*mine, second_order=False)
    for arr in mine:
        arr[...] = 7.0  # the caller reuses its arrays before the Hessians are asked for
    ocp.linearize(*mine, second_order=False)  # another evaluation in between
    for name_ in ("Hxx", "Hxu", "Huu"):
        np.testing.assert_array_equal(getattr(b, name_), getattr(eager, name_))
    for name_ in FIELDS:
        x, y = getattr(a, name_), getattr(b, name_)
        assert x.dtype == np.float64 and x.flags.c_contiguous, name_
        assert not np.shares_memory(x, y), name_


@pytest.mark.parametrize("name", ["pendulum-rk4-ncs", "discrete", "rk4-2substeps-nc0"])
def test_non_finite_points_as_the_reference(name):
    """NaN and inf in the trajectory: the same NaN/inf pattern and finite values."""
    ocp = _ocp(name, 4)
    x, u, lam, mu, mub = _point(ocp, 11)
    x[2, 0] = np.nan
    u[0, 0] = np.inf
    with np.errstate(all="ignore"):
        got = ocp.linearize(x, u, lam, mu, mub)
        with compiled.disabled():
            ref = ocp.linearize(x, u, lam, mu, mub)
    for name_ in FIELDS:
        g, r = getattr(got, name_), getattr(ref, name_)
        np.testing.assert_array_equal(np.isnan(g), np.isnan(r), err_msg=name_)
        np.testing.assert_array_equal(np.isinf(g), np.isinf(r), err_msg=name_)
        _close(np.where(np.isfinite(r), g, 0.0), np.where(np.isfinite(r), r, 0.0), name_)


def _merit_both(ocp, x, u, x0):
    with np.errstate(all="ignore"):
        got = ocp.merit_parts(x, u, x0)
        with compiled.disabled():
            ref = ocp.merit_parts(x, u, x0)
    return got, ref


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), N=st.sampled_from([1, 3, 8]),
       seed=st.integers(0, 10**6), bad=st.sampled_from([None, np.nan, np.inf, 1e200]))
def test_merit_parts_match_reference(name, N, seed, bad):
    ocp = _ocp(name, N)
    x, u, *_ = _point(ocp, seed)
    x0 = x[0] + 0.1
    if bad is not None:
        rng = np.random.default_rng(seed)
        (x if rng.random() < 0.5 else u).flat[0] = bad
    got, ref = _merit_both(ocp, x, u, x0)
    assert all(isinstance(v, float) for v in got)
    if math.isinf(ref[0]):
        assert got == ref == (np.inf, np.inf)
    else:
        _close(got[0], ref[0], "J")
        _close(got[1], ref[1], "violation")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_merit_parts_from_linearization(name):
    """The merit parts from a compiled linearisation's sums equal the reference's parts
    from the reference linearisation, and the evaluation at the same point."""
    ocp = _ocp(name, 6)
    x, u, lam, mu, mub = _point(ocp, 5)
    x0 = x[0] - 0.2
    solver = ActiveSetSQP(ocp)
    it = Iterate(x, u, lam, mu, mub, np.zeros(mu.shape, bool), np.zeros(mub.shape, bool))
    got = solver._merit_parts_from(ocp.linearize(x, u, lam, mu, mub), it, x0)
    with compiled.disabled():
        lin_ref = ocp.linearize(x, u, lam, mu, mub)
        assert "merit_sums" not in lin_ref.extra
        ref = solver._merit_parts_from(lin_ref, it, x0)
        direct = solver._merit_parts(it, x0)
    for a, b in zip(got, ref, strict=True):
        _close(a, b, "from linearisation")
    for a, b in zip(got, direct, strict=True):
        _close(a, b, "against the evaluation")


@pytest.mark.parametrize("name", ["pendulum-rk4-ncs", "discrete"])
def test_kkt_components_of_compiled_linearization(name):
    ocp = _ocp(name, 5)
    x, u, lam, mu, mub = _point(ocp, 9)
    x0 = x[0] + 0.05
    got = kkt_components(ocp.linearize(x, u, lam, mu, mub, second_order=False), x, x0, mu,
                         mub)
    with compiled.disabled():
        ref = kkt_components(ocp.linearize(x, u, lam, mu, mub), x, x0, mu, mub)
    assert got.keys() == ref.keys()
    for k in ref:
        _close(got[k], ref[k], k)


def _shift_by_calls(model, X, U):
    """What ``CompiledModel.shift_values`` replaces: the one-stage rollout, Φ_x and the
    stacked constraint loops, each its own model call."""
    X = X.copy()
    X[-1] = model.rollout(X[-2], U[-1:])[1]
    return X, (model.terminal_full(X[-1:])[1][0], model.stage_constraints(X[:-1], U),
               model.state_values(X))


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), N=st.sampled_from([1, 2, 7]),
       seed=st.integers(0, 10**6), bad=st.sampled_from([None, np.nan, 1e200]))
def test_shift_values_match_the_model_calls(name, N, seed, bad):
    """The shift driver gives the numbers of the four compiled model calls it replaces
    bitwise (the same point kernels, NaN and inf where they have them), and the NumPy
    reference's to 1e-12; the new last state is written into X."""
    ocp = _ocp(name, N)
    x, u, *_ = _point(ocp, seed)
    if bad is not None:
        x[-2, 0] = bad
    model = ocp.model
    with np.errstate(all="ignore"):
        X = x.copy()
        got = model.shift_values(X, u)
        want_x, want = _shift_by_calls(model, x, u)
    np.testing.assert_array_equal(X, want_x)
    for a, b in zip(got, want, strict=True):
        assert a.flags.c_contiguous and a.dtype == np.float64
        np.testing.assert_array_equal(a, b)
    if bad is not None:  # (the scalar reference may raise OverflowError there)
        return
    with compiled.disabled():
        ref_x, ref = _shift_by_calls(model, x, u)
        X_ref = x.copy()
        ref_fused = model.shift_values(X_ref, u)
    np.testing.assert_array_equal(X_ref, ref_x)
    _close(X, ref_x, f"{name} x(N)")
    for a, r, rf in zip(got, ref, ref_fused, strict=True):
        np.testing.assert_array_equal(rf, r)  # (the NumPy path: the calls themselves)
        _close(a, r, f"{name} shift")


def test_other_shapes_take_the_reference_path():
    """Inputs of other dtypes or layouts give the reference's values; shapes the driver
    cannot index go to the NumPy path (which raises or broadcasts as before)."""
    ocp = _ocp("pendulum-rk4-ncs", 4)
    x, u, lam, mu, mub = _point(ocp, 2)
    with compiled.disabled():
        ref = ocp.linearize(x, u, lam, mu, mub)
    xf = np.asfortranarray(x)
    ro = lam.copy()
    ro.flags.writeable = False
    _compare(ocp.linearize(xf, u, ro, mu, mub), ref, "fortran/read-only")
    with pytest.raises(ValueError):
        ocp.linearize(x[:-1], u, lam, mu, mub)  # the reference's own error
    got = ocp.merit_parts(xf, u, list(x[0]))  # a list x0: the reference path
    with compiled.disabled():
        want = ocp.merit_parts(x, u, x[0])
    _close(got[0], want[0], "J")
    _close(got[1], want[1], "violation")


def test_check_state_fast_path_keeps_the_contract():
    ocp = _ocp("pendulum-rk4-ncs", 3)
    x = np.array([0.1, -0.2, 0.3, 0.0])
    assert ocp.check_state(x) is x  # no copy of a valid float vector (as np.asarray)
    big = np.array([1e200, 1e200, 0.0, 0.0])  # x @ x overflows: the full check passes it
    assert ocp.check_state(big) is big
    np.testing.assert_array_equal(ocp.check_state([1, 2, 3, 4]), [1.0, 2.0, 3.0, 4.0])
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[2] = bad
        with pytest.raises(InvalidInputError, match="x_measured contains NaN or inf"):
            ocp.check_state(y, "x_measured")
    with pytest.raises(DimensionMismatchError, match=r"x0 must have shape \(4,\)"):
        ocp.check_state(np.zeros(3))
    with pytest.raises(DimensionMismatchError):
        ocp.check_state(np.zeros((1, 4)))
    with pytest.raises(InvalidInputError, match="numeric"):
        ocp.check_state(["a", "b", "c", "d"])
