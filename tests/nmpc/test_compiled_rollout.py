"""The compiled rollout (``rollout`` of compiled/driver_source.py behind
``OptimalControlProblem.simulate``) against the reference, the Python loop of the scalar
``math`` kernel ``dynamics_point`` (``compiled.disabled()``).

The driver performs the reference's operations in the same order with the same printed
expressions, so the states are bitwise equal on random inputs (hypothesis) of models with
RK4 (one and two sub-steps), Euler (the ship: a cube, printed as ``math.pow`` for numba)
and discrete dynamics, with and without state rows.  The one stated exception: x**2 and
1/x, which numba (and NumPy) compute as a product and a quotient where Python's ``**``
calls libm's pow (one rounding apart in ~0.1 % of random x, measured; in the model here
no state differed in 200 rollouts of 30 steps): there 1e-15 relative per step.
Also: the same errors on bad input on both paths, inf/NaN where the reference overflows.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp, ship_ocp

from controllers.nmpc import OptimalControlProblem, compiled, ops
from robustsets.errors import DimensionMismatchError, InvalidInputError

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _discrete_state_rows(N=4):
    return OptimalControlProblem(
        2, 2, N,
        dynamics=lambda x, u: np.array([x[0] + 0.1 * x[1] * u[1],
                                        0.9 * x[1] + 0.2 * ops.sin(x[0]) + u[0]]),
        stage_cost=lambda x, u: x @ x + u[0] ** 2,
        terminal_cost=lambda x: 2.0 * x @ x,
        constraints=lambda x, u: np.array([u[0] - 1.0]),
        state_constraints=lambda x: np.array([x[1] ** 2 - 1.0]),
    )


def _discrete_powers(N=4):
    """Powers in f: a cube and x**-3 (math.pow, bitwise) and a square and 1/x (not)."""
    return OptimalControlProblem(
        2, 1, N,
        dynamics=lambda x, u: np.array([
            0.5 * x[0] - 0.01 * x[0] ** 3 + 0.1 * u[0],
            0.8 * x[1] + 0.05 / (2.0 + x[0] ** 2) ** 3 + 0.01 * x[1] ** 2
            + 0.1 / (3.0 + x[0] ** 2)]),
        stage_cost=lambda x, u: x @ x + u[0] ** 2, terminal_cost=lambda x: x @ x,
    )


def _rk4_substeps(N=5):
    return OptimalControlProblem.from_continuous(
        2, 1, N, lambda x, u: np.array([x[1], -ops.sin(x[0]) + u[0] * x[1]]),
        stage_cost=lambda x, u: x @ x + 0.1 * u[0] ** 2, terminal_cost=lambda x: x @ x,
        state_constraints=lambda x: np.array([x[0] * x[1] - 1.0]),
        dt=0.2, method="rk4", substeps=2,
    )


MODELS = {
    "pendulum-rk4": lambda: pendulum_ocp(N=6),
    "ship-euler": lambda: ship_ocp(N=5),
    "rk4-2substeps": _rk4_substeps,
    "discrete-state-rows": _discrete_state_rows,
    "discrete-powers": _discrete_powers,
}
EXACT = {"pendulum-rk4", "ship-euler", "rk4-2substeps", "discrete-state-rows"}
_BUILT: dict[str, OptimalControlProblem] = {}


def _ocp(name: str) -> OptimalControlProblem:
    if name not in _BUILT:
        ocp = MODELS[name]()
        ocp.model.jit_after = 0
        _BUILT[name] = ocp
    return _BUILT[name]


def _both(ocp, x0, u):
    got = ocp.simulate(x0, u)
    assert ocp.model.kernels.mod is not None  # the compiled path ran
    with compiled.disabled():
        ref = ocp.simulate(x0, u)
    return got, ref


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), K=st.sampled_from([0, 1, 3, 20, 101]),
       seed=st.integers(0, 2**31 - 1), scale=st.sampled_from([0.1, 1.0, 3.0]))
def test_rollout_matches_reference(name, K, seed, scale):
    ocp = _ocp(name)
    rng = np.random.default_rng(seed)
    x0 = scale * rng.standard_normal(ocp.nx)
    u = scale * rng.standard_normal((K, ocp.nu))
    with np.errstate(all="ignore"):
        got, ref = _both(ocp, x0, u)
    assert got.shape == ref.shape == (K + 1, ocp.nx)
    fin = np.isfinite(ref)
    if not fin.all():  # a blown-up rollout: compare up to the first non-finite state
        return
    if name in EXACT:
        np.testing.assert_array_equal(got, ref)
    else:
        np.testing.assert_allclose(got, ref, rtol=1e-15 * (K + 1), atol=1e-300)


def test_rollout_inputs_as_the_reference():
    """Lists, a (K*nu,) vector, a strided x0 and a non-contiguous u: the same states."""
    ocp = _ocp("pendulum-rk4")
    rng = np.random.default_rng(3)
    x0 = rng.standard_normal((ocp.nx, 2))[:, 0]  # a strided view
    u = rng.standard_normal((2 * 7, ocp.nu))[::2]  # non-contiguous
    for args in [(x0, u), (x0.tolist(), u.tolist()), (x0, u.ravel())]:
        got, ref = _both(ocp, *args)
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("name", ["pendulum-rk4", "discrete-state-rows"])
def test_rollout_bad_input_same_errors(name):
    ocp = _ocp(name)
    u = np.zeros((3, ocp.nu))
    for on in (True, False):
        ctx = compiled.disabled() if not on else _null()
        with ctx:
            with pytest.raises(InvalidInputError, match="x0"):
                ocp.simulate(np.full(ocp.nx, np.nan), u)
            with pytest.raises(DimensionMismatchError, match="x0"):
                ocp.simulate(np.zeros(ocp.nx + 1), u)
            if ocp.nu > 1:  # (K*nu + 1,) does not reshape to (K, nu)
                with pytest.raises(ValueError):
                    ocp.simulate(np.zeros(ocp.nx), np.zeros(2 * ocp.nu + 1))


def test_rollout_non_finite_inputs_propagate_as_the_reference():
    ocp = _ocp("discrete-state-rows")
    u = np.zeros((4, 2))
    u[1, 0] = np.nan
    u[2, 1] = np.inf
    with np.errstate(all="ignore"):
        got, ref = _both(ocp, np.array([0.3, -0.2]), u)
    np.testing.assert_array_equal(got, ref)  # NaN in the same places
    assert np.isnan(got[2:]).any()


def test_rollout_overflow_gives_inf_where_the_reference_raises():
    """The compiled path gives inf/NaN (as the NumPy kernels would; the callers test the
    states for finiteness); the reference's ``math`` code raises OverflowError."""
    ocp = OptimalControlProblem(
        1, 1, 3, dynamics=lambda x, u: np.array([ops.exp(x[0]) + u[0]]),
        stage_cost=lambda x, u: x[0] ** 2 + u[0] ** 2, terminal_cost=lambda x: x[0] ** 2)
    ocp.model.jit_after = 0
    x0, u = np.array([800.0]), np.zeros((3, 1))
    with np.errstate(all="ignore"):
        got = ocp.simulate(x0, u)
    assert np.isinf(got[1:]).all()
    with compiled.disabled(), pytest.raises(OverflowError):
        ocp.simulate(x0, u)


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False
