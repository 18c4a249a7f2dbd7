"""The online step of the optimization-free controller, (4.11)–(4.13), as a function.

:class:`~controllers.robust.optimization_free.OptimizationFreeController` builds its
``step(x) -> u`` here, once per design: :func:`numpy_step` on preallocated NumPy buffers
(any size) and :func:`python_step`, straight-line float arithmetic generated for a small
system (a few µs a call).  Both implement ``u(k) = K x(k) + c_k`` with the predicted
successor ``A_K x + B c_k`` and the check of the measured disturbance against W's rows;
``tests/robust`` compares them with each other and with the plan they shift.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robustsets.errors import DimensionMismatchError

__all__ = ["numpy_step", "python_step"]

# step(x) -> u, state() -> (steps taken, started, last state)
_StepPair = tuple[Callable[[Any], np.ndarray], Callable[[], tuple[int, bool, np.ndarray]]]


def numpy_step(K: np.ndarray, AK: np.ndarray, Hw: np.ndarray, hw: np.ndarray,
                off: np.ndarray, N: int, wtol: float, check: bool,
                report: Callable[[int, Any, float], None]) -> _StepPair:
    """Online step on preallocated NumPy buffers (any n, m): one fused matrix product.

    With the disturbance rows H_w of W, ``z = [K; H_w A_K; H_w] x`` gives in one product
    the input ``K x`` (plus c_k), the next step's threshold ``q = H_w (A_K x + B c_k) + h_w``
    (H_w times the predicted successor) and ``H_w x``, so the check of the measured
    disturbance, ``max(H_w (x − x_pred) − h_w) = max(H_w x − q)``, costs one subtraction;
    the disturbance vector itself is formed only when the check fails.
    """
    m, n = K.shape
    r = Hw.shape[0] if check else 0
    M = np.vstack([K, Hw @ AK, Hw]) if check else K.copy()
    uoff = np.ascontiguousarray(off[:, :m])                     # c_k
    xoff = np.ascontiguousarray(off[:, m:])                     # B c_k
    qoff = xoff @ Hw.T + hw[None, :] if check else np.zeros((off.shape[0], 0))
    z = np.empty(M.shape[0])
    q = np.zeros(r)
    buf = np.empty(r)
    last = np.zeros(n)
    st = [0, 0]                            # [steps taken, started (0/1)]

    def step(x: Any) -> np.ndarray:
        xa = np.asarray(x, dtype=float)
        if xa.shape != (n,):
            raise DimensionMismatchError(f"x must have shape ({n},); got {xa.shape}")
        k = st[0]
        np.dot(M, xa, out=z)
        if st[1] and check:
            np.subtract(z[m + r:], q, out=buf)
            ex = buf.max()
            if not ex <= wtol:
                kp = k - 1 if k - 1 < N else N
                report(k, xa - (AK @ last + xoff[kp]), float(ex))
        i = k if k < N else N
        if check:
            np.add(z[m:m + r], qoff[i], out=q)
        last[:] = xa
        st[0] = k + 1
        st[1] = 1
        return z[:m] + uoff[i]

    def state() -> tuple[int, bool, np.ndarray]:
        return st[0], bool(st[1]), last.copy()

    return step, state


def python_step(K: np.ndarray, AK: np.ndarray, Hw: np.ndarray, hw: np.ndarray,
                 off: np.ndarray, N: int, wtol: float, check: bool,
                 report: Callable[[int, Any, float], None]) -> _StepPair:
    """Online step as unrolled float arithmetic generated for this (small) system.

    The generated function holds the matrices as literal constants and the plan state
    (step counter, predicted successor, last state) in closure variables; one call does
    (m + n) n multiply-adds for the input and the predicted successor and r_W n for the
    disturbance check, then builds the returned array.
    """
    m, n = K.shape
    xs = [f"x{j}" for j in range(n)]
    ps = [f"p{j}" for j in range(n)]
    ls = [f"l{j}" for j in range(n)]

    def dot(row: np.ndarray, names: list[str]) -> str:
        return " + ".join(f"({float(a)!r})*{v}" for a, v in zip(row, names, strict=True)) or "0.0"

    src: list[str] = []
    src.append("def _factory(_off, _N, _report, _array, _err, _tuple, _empty):")
    src.append("    _k = 0")
    src.append("    _started = False")
    for j in range(n):
        src.append(f"    {ps[j]} = 0.0")
        src.append(f"    {ls[j]} = 0.0")
    nl = ", ".join(["_k", "_started"] + ps + ls)
    src.append("    def step(x):")
    src.append(f"        nonlocal {nl}")
    src.append("        try:")
    src.append(f"            {', '.join(xs)}, = x.tolist() if type(x) is _array_t else x")
    src.append("        except (TypeError, ValueError, AttributeError):")
    src.append(f"            raise _err('x must be a vector of length {n}') from None")
    if check:
        src.append("        if _started:")
        for j in range(n):
            src.append(f"            w{j} = {xs[j]} - {ps[j]}")
        ws = [f"w{j}" for j in range(n)]
        # opposite row pairs (the two halves of an equality of a flat W) become one
        # |a·w − c| term; the common path is a chain of comparisons, max() only on a miss
        terms: list[str] = []
        used: set[int] = set()
        for i in range(Hw.shape[0]):
            if i in used:
                continue
            pair = next((j for j in range(i + 1, Hw.shape[0]) if j not in used
                         and np.array_equal(Hw[j], -Hw[i]) and hw[j] == -hw[i]), None)
            if pair is None:
                terms.append(f"{dot(Hw[i], ws)} - ({float(hw[i])!r})")
            else:
                used.add(pair)
                terms.append(f"abs({dot(Hw[i], ws)} - ({float(hw[i])!r}))")
        es = [f"_e{i}" for i in range(len(terms))]
        for e, term in zip(es, terms, strict=True):
            src.append(f"            {e} = {term}")
        tol_lit = repr(float(wtol))
        miss = " or ".join(f"not {e} <= {tol_lit}" for e in es)
        src.append(f"            if {miss}:")
        ex = es[0] if len(es) == 1 else f"max({', '.join(es)})"
        src.append(f"                _report(_k, _tuple(({', '.join(ws)},)), {ex})")
    src.append("        _o = _off[_k if _k < _N else _N]")
    us = []
    for i in range(m):
        src.append(f"        u{i} = {dot(K[i], xs)} + _o[{i}]")
        us.append(f"u{i}")
    for j in range(n):
        src.append(f"        {ps[j]} = {dot(AK[j], xs)} + _o[{m + j}]")
    for j in range(n):
        src.append(f"        {ls[j]} = {xs[j]}")
    src.append("        _k += 1")
    src.append("        _started = True")
    src.append("        _u = _empty(" + str(m) + ")")
    for i in range(m):
        src.append(f"        _u[{i}] = u{i}")
    src.append("        return _u")
    src.append("    def state():")
    src.append(f"        return _k, _started, _array(({', '.join(ls)},))")
    src.append("    return step, state")
    namespace: dict[str, Any] = {"_array_t": np.ndarray}
    exec("\n".join(src), namespace)
    offs = [tuple(float(v) for v in row) for row in off]
    return namespace["_factory"](offs, N, report, np.array, DimensionMismatchError, tuple,
                                 np.empty)
