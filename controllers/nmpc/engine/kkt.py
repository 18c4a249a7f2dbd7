"""KKT residual ‖Λ‖ of (2.83), extended to infeasible iterates.

:func:`kkt_components` and :func:`kkt_residual` are the reference definitions;
:func:`kkt_test` is the SQP iteration's stopping test -- the working-set update, the
components, ‖Λ‖ and the x(0) part of the ℓ1 merit violation as one float vector (one
kernel call with the compiled path on), the components' dict made once per run
(:func:`components_of`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import compiled
from ..problem import Linearization

__all__ = ["kkt_components", "kkt_residual", "add_violated_and_components", "kkt_test",
           "components_of", "COMPONENTS", "RESIDUAL", "INITIAL_L1"]

#: the names of the components of :func:`kkt_components`, in the order of its dict and
#: of the first entries of a :func:`kkt_test` vector
COMPONENTS = ("stationarity_u", "stationarity_x", "initial", "dynamics", "primal", "dual",
              "complementarity")
#: the entry of a :func:`kkt_test` vector holding ‖Λ‖ (:func:`kkt_residual`)
RESIDUAL = 7
#: the entry of a :func:`kkt_test` vector holding :math:`\|x(0) - x_0\|_1`
INITIAL_L1 = 8
#: length of the kernel's output vector (the entries above, then its ten reductions)
_VECTOR_SIZE = 19
#: below this many states the kernel sums :math:`\|x(0) - x_0\|_1` itself, in NumPy's
#: order (NumPy's pairwise sum is one running sum below 8 terms; ``kkt_reductions``)
_KERNEL_SUM_STATES = 8


def kkt_components(
    lin: Linearization,
    x: np.ndarray,
    x0: np.ndarray,
    mu: np.ndarray,
    mubar: np.ndarray,
) -> dict[str, float]:
    r"""Parts of the first-order conditions (2.8) at an iterate (max-norms).

    Parameters
    ----------
    lin
        Linearisation at the iterate.
    x
        States of the iterate (N+1, nx).
    x0
        Initial state of the problem.
    mu, mubar
        Multipliers of the mixed (N, nc) and state (N+1, ncs) constraints.

    Returns
    -------
    dict
        ``stationarity_u``: max :math:`|H_u(k)|` (the entries of Λ in (2.83));
        ``stationarity_x``: max :math:`|H_x(k) - \lambda(k)|`, k = 1..N, and the terminal
        condition; ``initial``: :math:`|x(0) - x_0|` (the δx0 entry of Λ); ``dynamics``:
        max :math:`|f(x_k,u_k) - x_{k+1}|`; ``primal``: largest constraint violation;
        ``dual``: largest negative multiplier; ``complementarity``: max :math:`|\mu_j C_j|`.

    Notes
    -----
    Cost O(N (n + m + l)) on the arrays of ``lin`` (no evaluation).  With the compiled
    path on, one kernel (:mod:`controllers.nmpc.compiled.kkt_kernels`) takes the ten
    reductions; the values are the same (a maximum does not depend on the order).
    """
    if compiled.enabled():
        return components_of(_compiled_reductions(lin, x, x0, mu, mubar, None, None,
                                                  math.inf))
    return _reference_components(lin, x, x0, mu, mubar)


def add_violated_and_components(
    lin: Linearization,
    x: np.ndarray,
    x0: np.ndarray,
    mu: np.ndarray,
    mubar: np.ndarray,
    Wc: np.ndarray,
    Wb: np.ndarray,
    tol: float,
) -> dict[str, float]:
    r"""The working sets gain the violated constraints; then :func:`kkt_components`.

    Parameters
    ----------
    lin
        Linearisation at the iterate.
    x
        States of the iterate (N+1, nx).
    x0
        Initial state of the problem.
    mu, mubar
        Multipliers of the mixed (N, nc) and state (N+1, ncs) constraints.
    Wc, Wb
        Working sets of the iterate (bool, the shapes of ``mu`` and ``mubar``), updated in
        place: :math:`W_c \leftarrow W_c \cup \{C_j > tol\}` and
        :math:`W_b \leftarrow W_b \cup \{\bar C_j(k) > tol,\ k \ge 1\}` (node 0 is fixed
        by x(0)).
    tol
        Violation threshold of the update.

    Returns
    -------
    dict
        :func:`kkt_components` at the iterate (the reductions do not read the working
        sets, so the update's place before them changes nothing).

    Notes
    -----
    :func:`kkt_test` as a dict (:func:`components_of`).  Cost O(N (n + m + l)); with
    the compiled path on, one kernel call
    (:func:`controllers.nmpc.compiled.kkt_kernels.kkt_reductions`) does both.
    """
    return components_of(kkt_test(lin, x, x0, mu, mubar, Wc, Wb, tol))


def kkt_test(
    lin: Linearization,
    x: np.ndarray,
    x0: np.ndarray,
    mu: np.ndarray,
    mubar: np.ndarray,
    Wc: np.ndarray,
    Wb: np.ndarray,
    tol: float,
    *,
    own_arrays: bool = False,
) -> np.ndarray:
    r"""The stopping test that starts every SQP iteration, as one float vector.

    The working sets gain the violated constraints,
    :math:`W_c \leftarrow W_c \cup \{C_j > tol\}`,
    :math:`W_b \leftarrow W_b \cup \{\bar C_j(k) > tol,\ k \ge 1\}` (in place), and
    the vector holds the components of :func:`kkt_components` at the iterate, the
    residual ‖Λ‖ and :math:`\|x(0) - x_0\|_1` (the x(0) part of the ℓ1 merit
    violation, for the line search that follows).

    Parameters
    ----------
    lin
        Linearisation at the iterate.
    x
        States of the iterate (N+1, nx).
    x0
        Initial state of the problem.
    mu, mubar
        Multipliers of the mixed (N, nc) and state (N+1, ncs) constraints.
    Wc, Wb
        Working sets of the iterate (bool, the shapes of ``mu`` and ``mubar``), updated
        in place.
    tol
        Violation threshold of the update.
    own_arrays
        True from the SQP iteration: ``x``, ``mu``, ``mubar`` are C-contiguous float64
        and ``Wc``, ``Wb`` writeable C-contiguous bool arrays (the solver's own:
        copies, workspace buffers, results of NumPy operations) and ``x0`` is such a
        vector, so a compiled linearisation's test calls the kernel without the layout
        checks (an array of another layout would cost a compile of another kernel
        signature, not a wrong value).  False (default): every array is checked and
        converted where needed.

    Returns
    -------
    numpy.ndarray
        float64, at least 9 entries: ``v[0:7]`` the components in the order of
        :data:`COMPONENTS`, ``v[RESIDUAL]`` = :func:`kkt_residual` of them (their
        maximum, the first of equal ones; a NaN component taken first stays),
        ``v[INITIAL_L1]`` = ``np.abs(x[0] - x0).sum()``; further entries (the compiled
        kernel's reductions) are scratch.  The same values as
        :func:`add_violated_and_components`, :func:`kkt_residual` and that sum, bitwise.

    Notes
    -----
    Cost O(N (n + m + l)); with the compiled path on, one kernel call
    (:func:`controllers.nmpc.compiled.kkt_kernels.kkt_reductions`), and no dict: the
    result's dict is made once per run (:func:`components_of`).
    """
    if compiled.enabled():
        if own_arrays and "merit_sums" in lin.extra and len(x0) < _KERNEL_SUM_STATES:
            # the iteration's hot path: one kernel call on the arrays as they are
            out = np.empty(_VECTOR_SIZE)
            (_KERNEL[0] if _KERNEL else _kernel())(
                lin.Hu, lin.hx, x[0], x0, lin.defect, lin.C, mu, lin.Cb, mubar, Wc, Wb,
                tol, out)
            return out
        if _kernel_bools(Wc) and _kernel_bools(Wb):
            return _compiled_reductions(lin, x, x0, mu, mubar, Wc, Wb, float(tol))
        _reference_add(lin, Wc, Wb, tol)  # (working sets of another dtype or layout)
        return _compiled_reductions(lin, x, x0, mu, mubar, None, None, math.inf)
    _reference_add(lin, Wc, Wb, tol)
    comp = _reference_components(lin, x, x0, mu, mubar)
    return np.array([*comp.values(), kkt_residual(comp),
                     np.abs(np.asarray(x)[0] - x0).sum()], dtype=np.float64)


def components_of(v: np.ndarray) -> dict[str, float]:
    """The components of a :func:`kkt_test` vector as the dict of :func:`kkt_components`.

    Parameters
    ----------
    v
        A :func:`kkt_test` vector.

    Returns
    -------
    dict
        ``{name: v[i]}`` for the names of :data:`COMPONENTS` in order (Python floats);
        O(1).
    """
    c = v.tolist()  # (a literal: a third of the time of dict(zip(...)))
    return {"stationarity_u": c[0], "stationarity_x": c[1], "initial": c[2],
            "dynamics": c[3], "primal": c[4], "dual": c[5], "complementarity": c[6]}


def _reference_add(lin: Linearization, Wc: np.ndarray, Wb: np.ndarray, tol: float) -> None:
    """The working-set update of :func:`add_violated_and_components` in NumPy."""
    if lin.C.size:
        newc = (lin.C > tol) & ~Wc
        if newc.any():
            Wc |= newc
    if lin.Cb.size:
        newb = (lin.Cb > tol) & ~Wb
        newb[0] = False
        if newb.any():
            Wb |= newb


def _reference_components(lin: Linearization, x: np.ndarray, x0: np.ndarray,
                          mu: np.ndarray, mubar: np.ndarray) -> dict[str, float]:
    """:func:`kkt_components` in NumPy (the reference)."""
    comp = {
        "stationarity_u": float(np.abs(lin.Hu).max()) if lin.Hu.size else 0.0,
        "stationarity_x": float(np.abs(lin.hx).max()) if lin.hx.size else 0.0,
        "initial": float(np.abs(x[0] - x0).max()),
        "dynamics": float(np.abs(lin.defect).max()) if lin.defect.size else 0.0,
    }
    primal = 0.0
    dual = 0.0
    compl = 0.0
    if lin.C.size:
        primal = max(primal, float(lin.C.max()))
        dual = max(dual, float((-mu).max()))
        compl = max(compl, float(np.abs(mu * lin.C).max()))
    if lin.Cb.shape[1] and lin.Cb.shape[0] > 1:
        primal = max(primal, float(lin.Cb[1:].max()))
        dual = max(dual, float((-mubar[1:]).max()))
        compl = max(compl, float(np.abs(mubar[1:] * lin.Cb[1:]).max()))
    comp["primal"] = max(primal, 0.0)
    comp["dual"] = max(dual, 0.0)
    comp["complementarity"] = compl
    return comp


_KERNEL: list[Any] = []  # the compiled kernel once imported (a per-call import costs ~1 us)


def _compiled_reductions(lin: Linearization, x: np.ndarray, x0: np.ndarray, mu: np.ndarray,
                         mubar: np.ndarray, Wc: np.ndarray | None, Wb: np.ndarray | None,
                         add_tol: float) -> np.ndarray:
    """The :func:`kkt_test` vector from the compiled kernel (its 19 entries: the
    components, ‖Λ‖, the x(0) sum, the ten max-reductions), after ``Wc |= C > add_tol``,
    ``Wb[1:] |= Cb[1:] > add_tol`` (working sets None: no update, ``add_tol`` is then
    inf)."""
    kkt_reductions = _KERNEL[0] if _KERNEL else _kernel()
    f = _f64
    out = np.empty(_VECTOR_SIZE)
    C, Cb = lin.C, lin.Cb
    if Wc is None or Wb is None:  # (add_tol is inf: the kernel writes no entry of these)
        Wc, Wb = _no_working_sets(C.shape, Cb.shape)
    if "merit_sums" in getattr(lin, "extra", ()):
        # made by the compiled driver: its arrays are C-contiguous float64 (an array of
        # another layout would only cost a compile of another kernel signature)
        kkt_reductions(lin.Hu, lin.hx, f(x[0]), f(x0), lin.defect, C, f(mu), Cb,
                       f(mubar), Wc, Wb, add_tol, out)
    else:
        kkt_reductions(f(lin.Hu), f(lin.hx), f(x[0]), f(x0), f(lin.defect), f(C), f(mu),
                       f(Cb), f(mubar), Wc, Wb, add_tol, out)
    if len(x0) >= _KERNEL_SUM_STATES:  # (the kernel summed it, in NumPy's order)
        out[INITIAL_L1] = np.abs(np.asarray(x)[0] - x0).sum()
    return out


def _kernel() -> Any:
    """The compiled kernel, imported on first use (importing the kernels imports numba)."""
    if not _KERNEL:
        from ..compiled.kkt_kernels import kkt_reductions as kernel

        _KERNEL.append(kernel)
    return _KERNEL[0]


def _kernel_bools(W: Any) -> bool:
    """Whether the kernel can update ``W`` in place: a C-contiguous writeable bool array
    (the solvers' working sets are; a converted copy would drop the update)."""
    # (``flags.carray``: C-contiguous, aligned -- every bool array is -- and writeable)
    return type(W) is np.ndarray and W.dtype.char == "?" and W.flags.carray


_NO_W: dict[tuple[tuple[int, ...], tuple[int, ...]], tuple[np.ndarray, np.ndarray]] = {}


def _no_working_sets(c_shape: tuple[int, ...], cb_shape: tuple[int, ...]
                     ) -> tuple[np.ndarray, np.ndarray]:
    """All-False working sets of the given shapes, kept per shape pair for the calls with
    ``add_tol = inf`` (which write none of their entries; writeable all the same, as a
    read-only array would be another kernel signature to compile)."""
    key = (c_shape, cb_shape)
    got = _NO_W.get(key)
    if got is None:
        got = _NO_W[key] = (np.zeros(c_shape, np.bool_), np.zeros(cb_shape, np.bool_))
    return got


def _f64(a: Any) -> np.ndarray:
    """``a`` itself when it is a C-contiguous float64 array (a compiled linearisation's
    arrays are), else a C-contiguous float64 copy: one compiled signature."""
    if type(a) is np.ndarray and a.dtype.char == "d" and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def kkt_residual(components: dict[str, float]) -> float:
    r""":math:`\|\Lambda\|_\infty`: the largest of the components of :func:`kkt_components`.

    Parameters
    ----------
    components
        The output of :func:`kkt_components`.

    Returns
    -------
    float
        The residual.

    Notes
    -----
    Scaling: none.  The stopping test of every method (ActiveSetSQP, InPASQP, the same
    ``tol``) is this absolute max-norm in the units of the problem: H_u in cost per input
    unit, the state residuals in state units.  (2.83) holds only the H_u and
    :math:`x_0 - x(0)` entries because the thesis keeps λ = H_x and the dynamics exact; an
    infeasible or shifted iterate also carries λ, dynamics and constraint residuals, so
    they are included.  A problem with large cost weights (the ship's Φ = 2000|p|²)
    therefore starts with ‖Λ‖ in the thousands; the same absolute tolerance is still
    reached because the final iterations converge quadratically.
    """
    return max(components.values())
