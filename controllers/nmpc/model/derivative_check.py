"""Finite-difference check of a problem's exact derivatives.

:meth:`controllers.nmpc.OptimalControlProblem.check_derivatives` is the public entry; this
module holds its body (central differences of the stage, state-constraint and terminal
functions against the model's exact first and second derivatives), apart from the
problem's evaluation code because it is a checker, not part of a solve.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .linearization import DerivativeCheck

if TYPE_CHECKING:
    from ..problem import OptimalControlProblem

__all__ = ["finite_difference_check"]


def finite_difference_check(
    ocp: OptimalControlProblem,
    x: Any = None,
    u: Any = None,
    *,
    lam: Any = None,
    mu: Any = None,
    mubar: Any = None,
    step: float = 1e-6,
    threshold: float = 1e-5,
    seed: int = 0,
) -> DerivativeCheck:
    """Relative errors of the exact derivatives against central finite differences.

    Parameters
    ----------
    ocp
        The problem whose model is checked.
    x, u
        Point of one stage, shapes (nx,) and (nu,); random (seeded) when omitted.
    lam, mu, mubar
        Multipliers for the Hessian check; random when omitted.
    step
        Finite-difference step h: :math:`(g(z + h e_i) - g(z - h e_i)) / 2h`.
    threshold
        Pass threshold on the relative error ``max|num - exact| / max(1, max|exact|)``.
    seed
        Seed of the random point.

    Returns
    -------
    DerivativeCheck
        The errors per derivative and whether all pass.  Cost: 2 (nx + nu) evaluations
        of one stage's first derivatives.
    """
    rng = np.random.default_rng(seed)
    nx, nu, nc, ncs = ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    xv = rng.standard_normal(nx) * 0.5 if x is None else ocp.check_state(x, "x")
    uv = rng.standard_normal(nu) * 0.5 if u is None else np.asarray(u, float).reshape(nu)
    lv = rng.standard_normal(nx) if lam is None else np.asarray(lam, float).reshape(nx)
    mv = rng.standard_normal(nc) if mu is None else np.asarray(mu, float).reshape(nc)
    bv = rng.standard_normal(ncs) if mubar is None else np.asarray(mubar, float).reshape(ncs)
    m = ocp.model
    X, U, LA, MU = xv[None], uv[None], lv[None], mv[None]
    F, Lv, Cv, fx, fu, Lx, Lu, Cx, Cu, Hxx, Hxu, Huu = m.stage_full(X, U, LA, MU)
    Cb, Cbx, Gxx = m.state_full(X, bv[None])
    Phi, Phix, Phixx = m.terminal_full(X)

    def grads(xx: np.ndarray, uu: np.ndarray) -> tuple[np.ndarray, ...]:
        r = m.stage_full(xx[None], uu[None], LA, MU)
        s = m.state_full(xx[None], bv[None])
        t = m.terminal_full(xx[None])
        ham_x = r[5][0] + r[3][0].T @ lv + (r[7][0].T @ mv if nc else 0.0)
        ham_u = r[6][0] + r[4][0].T @ lv + (r[8][0].T @ mv if nc else 0.0)
        g_x = s[1][0].T @ bv if ncs else np.zeros(nx)
        return r[0][0], r[1][0], r[2][0], s[0][0], t[0][0], ham_x, ham_u, g_x, t[1][0]

    num: dict[str, list[np.ndarray]] = {k: [] for k in (
        "f_x", "L_x", "C_x", "Cbar_x", "Phi_x", "H_xx", "H_ux", "Cbar_xx", "Phi_xx",
        "f_u", "L_u", "C_u", "H_xu_col", "H_uu")}
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = step
        p, q = grads(xv + e, uv), grads(xv - e, uv)
        d = [(a - b) / (2 * step) for a, b in zip(p, q, strict=True)]
        num["f_x"].append(d[0])
        num["L_x"].append(np.atleast_1d(d[1]))
        num["C_x"].append(d[2])
        num["Cbar_x"].append(d[3])
        num["Phi_x"].append(np.atleast_1d(d[4]))
        num["H_xx"].append(d[5])
        num["H_ux"].append(d[6])
        num["Cbar_xx"].append(d[7])
        num["Phi_xx"].append(d[8])
    for j in range(nu):
        e = np.zeros(nu)
        e[j] = step
        p, q = grads(xv, uv + e), grads(xv, uv - e)
        d = [(a - b) / (2 * step) for a, b in zip(p, q, strict=True)]
        num["f_u"].append(d[0])
        num["L_u"].append(np.atleast_1d(d[1]))
        num["C_u"].append(d[2])
        num["H_xu_col"].append(d[5])
        num["H_uu"].append(d[6])

    def col(name: str) -> np.ndarray:
        return np.array(num[name]).T

    Hxx_stage = Hxx[0]
    exact = {
        "f_x": fx[0], "f_u": fu[0], "L_x": Lx[0][None], "L_u": Lu[0][None],
        "C_x": Cx[0], "C_u": Cu[0], "Cbar_x": Cbx[0], "Phi_x": Phix[0][None],
        "H_xx": Hxx_stage, "H_ux": Hxu[0].T, "H_xu_col": Hxu[0], "H_uu": Huu[0],
        "Cbar_xx": Gxx[0], "Phi_xx": Phixx[0],
    }
    errors: dict[str, float] = {}
    for key, ex in exact.items():
        nm = col(key).reshape(ex.shape) if num[key] else np.zeros(ex.shape)
        if ex.size == 0:
            errors[key] = 0.0
            continue
        scale = max(1.0, float(np.max(np.abs(ex))))
        errors[key] = float(np.max(np.abs(nm - ex)) / scale)
    return DerivativeCheck(errors=errors, threshold=threshold,
                           ok=all(v <= threshold for v in errors.values()))
