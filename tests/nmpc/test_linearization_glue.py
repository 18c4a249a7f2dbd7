"""The model layer's glue on the compiled path (issue 18, session 8): bitwise the numbers
of the old glue.

The compiled linearisation (``lin_first`` for Runge-Kutta models, ``lin_full`` for
discrete ones) allocates its scratch arrays inside and returns its scalars, its tape is
eight arrays or one block by size; the ``Linearization`` is filled without its
``__init__``; every model-layer entry checks its inputs with one expression.  None of
that may change a number.  The old glue ran the same compiled kernels per quantity (the
per-kernel evaluations of ``OptimalControlProblem._linearize_reference`` with the
compiled kernels on: ``rk_first``/``rk_second`` or ``stage_full``, the stacked
``state_full`` and ``terminal_full`` loops, the compiled H_u/h_x kernel) and summed J and
the merit sums in index order; :func:`_old_glue` recomputes that here, and every array and
number must be *bitwise* equal (hypothesis, random trajectories of RK4, RK4 with
sub-steps, Euler and discrete models, with and without mixed and state constraints).
The NumPy reference (``compiled.disabled()``) agrees to 1e-12; inputs that are not
C-contiguous writeable float64 give bitwise the same results as contiguous copies (and
compile no new kernel signature); bad shapes take the NumPy path and raise as it does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import GENERATED_MODELS, generated_ocp
from nmpc_testlib import LINEARIZATION_FIELDS as FIELDS
from nmpc_testlib import random_point as _point

from controllers.nmpc import OptimalControlProblem, compiled, ops
from controllers.nmpc.model.linearization import Linearization, hamiltonian_gradients
from robustsets.errors import DimensionMismatchError

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)

def _euler_state_rows(N=5):
    """Explicit Euler, 3 sub-steps, mixed and state constraints."""
    return OptimalControlProblem.from_continuous(
        2, 1, N, lambda x, u: np.array([x[1] * ops.cos(x[0]), -x[0] + u[0] * x[1] ** 2]),
        stage_cost=lambda x, u: x @ x + u[0] ** 2, terminal_cost=lambda x: x @ x,
        constraints=lambda x, u: np.array([u[0] - 1.0, -u[0] - 1.0 + x[0]]),
        state_constraints=lambda x: np.array([x[1] - 2.0]),
        dt=0.1, method="euler", substeps=3,
    )


MODELS = {**GENERATED_MODELS, "euler-3substeps-rows": _euler_state_rows}


def _ocp(name: str, N: int) -> OptimalControlProblem:
    return generated_ocp(name, N, MODELS)


def _same(a, b, what):
    """Bitwise equality of two arrays or floats (shape, dtype and every byte)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, what
    assert a.tobytes() == b.tobytes(), f"{what}: not bitwise equal\n{a}\n{b}"


def _seq(values):
    """Index-order float sum from 0.0 (the drivers' loops; not numpy's pairwise sum
    nor Python's compensated ``sum``)."""
    v = 0.0
    for w in values:
        v += w
    return v


def _pos(w):
    return 0.0 if w < 0.0 else w  # max(w, 0) keeping NaN, as the drivers


def _old_glue(ocp, x, u, lam, mu, mub):
    """Every quantity of a compiled linearisation from the separately compiled kernels,
    composed as the reference composes them (see the module docstring)."""
    m, N = ocp.model, ocp.N
    F, Lv, Cv, fx, fu, Lx, Lu, Cx, Cu, hess = m.stage_first(x[:-1], u, lam[1:], mu)
    Cb, Cbx, Gxx = m.state_full(x, mub)
    Phi, Phix, Phixx = m.terminal_full(x[-1:])
    Hxx, Hxu, Huu = hess()
    Hxx = Hxx.copy()
    Hxx[1:] += Gxx[1:N]
    Hu, hx, defect = hamiltonian_gradients(fx, fu, Cx, Cu, Cbx, Lx, Lu, Phix[0], F, x, lam,
                                           mu, mub, compiled_path=True)
    out = dict(F=F, L=Lv, C=Cv, fx=fx, fu=fu, Lx=Lx, Lu=Lu, Cx=Cx, Cu=Cu, Hxx=Hxx,
               Hxu=Hxu, Huu=Huu, Cb=Cb, Cbx=Cbx, Phix=Phix[0], Sxx_N=Phixx[0] + Gxx[N],
               Hu=Hu, hx=hx, defect=defect)
    out["Phi"] = float(Phi[0])
    out["objective"] = _seq(Lv.tolist()) + float(Phi[0])
    out["merit_sums"] = (_seq(abs(v) for v in defect.ravel().tolist()),
                         _seq(_pos(v) for v in Cv.ravel().tolist()),
                         _seq(_pos(v) for v in Cb[1:].ravel().tolist()))
    return out


def _old_merit(ocp, x, u, x0):
    """The merit driver's two numbers from the compiled stage, terminal and state loops,
    summed in the driver's order."""
    m = ocp.model
    F, Lv, Cv = m.stage_values(x[:-1], u)
    J = _seq(Lv.tolist()) + float(m.terminal_values(x[-1:])[0])
    w = _seq(abs(v) for v in (F - x[1:]).ravel().tolist())
    viol = _seq(abs(v) for v in (x[0] - x0).tolist()) + w
    if ocp.nc:
        viol += _seq(_pos(v) for v in Cv.ravel().tolist())
    if ocp.ncs:
        viol += _seq(_pos(v) for v in m.state_values(x[1:]).ravel().tolist())
    return J, viol


def _check_against_old(lin, old, tag):
    for name in FIELDS:
        _same(getattr(lin, name), old[name], f"{tag} {name}")
    for name in ("Phi", "objective"):
        assert type(getattr(lin, name)) is float, name
        _same(getattr(lin, name), old[name], f"{tag} {name}")
    assert lin.extra.keys() == {"merit_sums"}
    _same(lin.extra["merit_sums"], old["merit_sums"], f"{tag} merit sums")


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), N=st.sampled_from([1, 2, 7, 20]),
       seed=st.integers(0, 10**6), scale=st.sampled_from([0.1, 1.0, 3.0]))
def test_linearize_bitwise_the_old_glue(name, N, seed, scale):
    ocp = _ocp(name, N)
    data = _point(ocp, seed, scale)
    with np.errstate(all="ignore"):
        eager = ocp.linearize(*data)
        lazy = ocp.linearize(*data, second_order=False)
        assert "_hessians" in lazy.__dict__ and "Hxx" not in lazy.__dict__
        old = _old_glue(ocp, *data)
        _check_against_old(eager, old, f"{name} N={N} eager")
        _check_against_old(lazy, old, f"{name} N={N} lazy")  # (the Hessians on access)
        assert "_hessians" not in lazy.__dict__
        got = ocp.merit_parts(data[0], data[1], data[0][0] + 0.05)
        _same(got, _old_merit(ocp, data[0], data[1], data[0][0] + 0.05), f"{name} merit")
        with compiled.disabled():  # the NumPy reference, to rounding
            ref = ocp.linearize(*data)
    for f in (*FIELDS, "Phi", "objective"):
        a, b = np.asarray(getattr(eager, f)), np.asarray(getattr(ref, f))
        scale_ = max(1.0, float(np.abs(b).max())) if b.size else 1.0
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale_, err_msg=f)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_non_finite_points_bitwise_the_old_glue(name):
    ocp = _ocp(name, 4)
    x, u, lam, mu, mub = _point(ocp, 17)
    x[2, 0] = np.nan
    u[1, 0] = np.inf
    with np.errstate(all="ignore"):
        lin = ocp.linearize(x, u, lam, mu, mub, second_order=False)
        old = _old_glue(ocp, x, u, lam, mu, mub)
        _check_against_old(lin, old, name)
        _same(ocp.merit_parts(x, u, x[0]), (np.inf, np.inf), "merit")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_linearization_is_the_dataclass_init_would_build(name):
    """Filled without ``__init__``: the same class and instance dictionary (keys in
    field order) as ``Linearization(**fields)``, so ``dataclasses`` tools, ``repr`` and
    the lazy Hessians work as before."""
    ocp = _ocp(name, 3)
    data = _point(ocp, 5)
    eager = ocp.linearize(*data)
    lazy = ocp.linearize(*data, second_order=False)
    names = [f.name for f in dataclasses.fields(Linearization)]
    assert type(eager) is Linearization and list(eager.__dict__) == names
    built = Linearization(**{n: getattr(eager, n) for n in names})
    assert list(built.__dict__) == names
    assert repr(built) == repr(eager)
    assert list(lazy.__dict__) == [n for n in names if n not in ("Hxx", "Hxu", "Huu")] + [
        "_hessians"]
    d = dataclasses.asdict(lazy)  # reads every field: computes the Hessians
    assert list(d) == names
    for n in FIELDS:
        _same(d[n], getattr(eager, n), n)
    with pytest.raises(AttributeError):
        _ = lazy.no_such_field


@pytest.mark.parametrize("name", ["pendulum-rk4-ncs", "discrete", "rk4-2substeps-nc0"])
def test_odd_layouts_give_the_same_bits_and_no_new_signature(name):
    """Read-only, Fortran-ordered, strided, big-endian and integer inputs take the old
    checks and copies: bitwise the numbers of C-contiguous float64 copies, and no kernel
    compiled for another signature."""
    ocp = _ocp(name, 5)
    data = _point(ocp, 9)
    kern = ocp.model.kernels
    base = ocp.linearize(*data)
    merit = ocp.merit_parts(data[0], data[1], data[0][0])
    mod = kern.module()
    driver = mod.lin_full if ocp.model.integrator is None else mod.lin_first
    n_sig = (len(driver.signatures), len(mod.merit.signatures))

    def readonly(a):
        a = a.copy()
        a.flags.writeable = False
        return a

    layouts = {
        "readonly": readonly,
        "fortran": lambda a: np.asfortranarray(a),
        "strided": lambda a: np.repeat(a, 2, axis=-1)[..., ::2],
        "big-endian": lambda a: a.astype(">f8"),
    }
    for lname, make in layouts.items():
        odd = [make(a) for a in data]
        lin = ocp.linearize(*odd)
        for f in (*FIELDS, "Phi", "objective"):
            _same(getattr(lin, f), getattr(base, f), f"{lname} {f}")
        _same(ocp.merit_parts(odd[0], odd[1], make(data[0][0])), merit, f"{lname} merit")
        _same(ocp.model.stage_constraints(odd[0][:-1], odd[1]),
              ocp.model.stage_constraints(data[0][:-1], data[1]), f"{lname} C")
        _same(ocp.model.state_values(odd[0]), ocp.model.state_values(data[0]),
              f"{lname} C-bar")
        _same(ocp.simulate(make(data[0][0]), odd[1]), ocp.simulate(data[0][0], data[1]),
              f"{lname} simulate")
    assert (len(driver.signatures), len(mod.merit.signatures)) == n_sig
    # integers: float copies (the rollout of an int x0 as the checked float state)
    xi = np.round(data[0]).astype(np.int64)
    ui = np.round(data[1]).astype(np.int64)
    _same(ocp.simulate(xi[0], ui), ocp.simulate(xi[0].astype(float), ui.astype(float)),
          "int simulate")


@pytest.mark.parametrize("name", ["pendulum-rk4-ncs", "discrete"])
def test_bad_shapes_take_the_numpy_path_and_raise_as_it(name):
    ocp = _ocp(name, 4)
    x, u, lam, mu, mub = _point(ocp, 2)
    bad = [(x[:-1], u, lam, mu, mub), (x, u[:-1], lam, mu, mub), (x, u, lam[:-1], mu, mub),
           (x.tolist(), u.tolist(), lam, mu, mub)]  # (lists: no arrays, the NumPy path)
    for args in bad:
        with pytest.raises(Exception) as got:
            ocp.linearize(*args)
        with compiled.disabled(), pytest.raises(Exception) as ref:
            ocp.linearize(*args)
        assert type(got.value) is type(ref.value)
    with pytest.raises(DimensionMismatchError):
        ocp.simulate(x[0][:-1], u)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(MODELS)), K=st.sampled_from([0, 1, 5, 23]),
       seed=st.integers(0, 10**6))
def test_constraint_values_and_rollout_bitwise_the_stacked_loops(name, K, seed):
    """``stage_constraints`` / ``state_values`` on the fast entry equal the generated
    stacked loops called directly (the old glue), and the NumPy kernels to 1e-12."""
    ocp = _ocp(name, 3)
    m = ocp.model
    rng = np.random.default_rng(seed)
    X, U = rng.standard_normal((K, m.nx)), rng.standard_normal((K, m.nu))
    mod = m.kernels.module()
    C = m.stage_constraints(X, U)
    if m.integrator is None:
        old_C = m.kernels.discrete(mod, X, U, None, None)[2]
    else:
        old_C = np.zeros((K, m.nc))
        mod.cost_values(X, U, np.zeros(K), old_C)
    _same(C, old_C, "C")
    Cb = m.state_values(X)
    if m.ncs:
        old_Cb = np.zeros((K, m.ncs))
        mod.state_values(X, old_Cb)
        _same(Cb, old_Cb, "C-bar")
    with compiled.disabled():
        np.testing.assert_allclose(C, m.stage_constraints(X, U), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Cb, m.state_values(X), rtol=1e-12, atol=1e-12)
    x0 = rng.standard_normal(m.nx)
    got = ocp.simulate(x0, U)
    with compiled.disabled():
        ref = ocp.simulate(x0, U)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["pendulum-rk4-ncs", "rk4-2substeps-nc0",
                                  "euler-3substeps-rows"])
def test_tape_as_eight_arrays_or_one_block_gives_the_same_bits(name, monkeypatch):
    """Small tapes are eight arrays, large ones views of one block: the same numbers, the
    same compiled signature (and the Hessians from either tape after the caller's arrays
    changed)."""
    from controllers.nmpc.compiled import model_backend

    ocp = _ocp(name, 7)
    kern = ocp.model.kernels
    data = _point(ocp, 21)
    eight = ocp.linearize(*[d.copy() for d in data], second_order=False)
    mod = kern.module()
    n_sig = len(mod.lin_first.signatures)
    monkeypatch.setattr(model_backend, "_TAPE_BLOCK_BYTES", 0)
    kern._lin_plans.clear()
    mine = [d.copy() for d in data]
    block = ocp.linearize(*mine, second_order=False)
    assert type(kern._lin_plans[7][1][0]) is int  # (the block layout ran)
    for arr in mine:
        arr[...] = 3.0  # the Hessians come from the tape's private copies
    for f in (*FIELDS, "Phi", "objective"):
        _same(getattr(block, f), getattr(eight, f), f)
    assert len(mod.lin_first.signatures) == n_sig
    kern._lin_plans.clear()
