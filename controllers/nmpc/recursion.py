"""Backward-forward recursion for the equality-constrained QPs of chapter 2.

One routine serves the neighboring-extremal problem (2.9)-(2.14), the SQP subproblem
(2.75) and the InPA-SQP step (2.79).  It solves

.. math::

    \\min_{\\delta x, \\delta u}\\ \\sum_{k=0}^{N-1}\\Big(\\tfrac12
    \\begin{bmatrix}\\delta x_k\\\\ \\delta u_k\\end{bmatrix}^T
    \\begin{bmatrix}H_{xx} & H_{xu}\\\\ H_{ux} & H_{uu}\\end{bmatrix}
    \\begin{bmatrix}\\delta x_k\\\\ \\delta u_k\\end{bmatrix}
    + h_x(k)^T\\delta x_k + H_u(k)^T\\delta u_k\\Big)
    + \\tfrac12 \\delta x_N^T S(N)\\delta x_N + h_x(N)^T\\delta x_N

subject to :math:`\\delta x_{k+1} = f_x\\delta x_k + f_u\\delta u_k + d_k`,
:math:`\\delta x_0 = \\delta x_0`, :math:`C^a_x\\delta x_k + C^a_u\\delta u_k + c^a_k = 0`
and :math:`\\bar C^a_x\\delta x_k + \\bar c^a_k = 0`.  With :math:`h = 0, d = 0, c = 0`
it is (2.9)-(2.14) and the gains are :math:`K^*(k)` of (2.47); with :math:`\\delta x_0 = 0`
it is (2.75) solved by (2.76)-(2.77); with both it is (2.79).  The affine terms
:math:`h_x, d, c` (zero at the thesis's feasible iterates) make the same recursion
valid at infeasible iterates.

Back-propagation (2.21)-(2.24) uses an SVD of
:math:`C_{aug}(k) = [C^a_u(k); \\hat C_x(k+1) f_u(k); 0]`: with
:math:`C_{aug} = U\\Sigma V^T`, :math:`P(k) = [\\Sigma_r^{-1}U_r^T; U_0^T]`, so that
:math:`\\tilde C_u(k) = V_r^T` has orthonormal rows and
:math:`\\hat C_x(k) = U_0^T[\\ldots]` collects the rows that cannot be met by
:math:`\\delta u(k)` (state constraints at k included, (2.23)); these rows are
re-orthonormalised.  Rank decisions use ``Tolerance.rank`` relative to the row scale.
The stage KKT system (2.27) is solved by the null-space method with a Cholesky factor
of the reduced Hessian :math:`V_0^T Z_{uu} V_0` -- no inverse of :math:`K_0` is formed.

Cost: O(N (n + m)^3) time, O(N (n + m)^2) memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

from robustsets.errors import NumericalError
from robustsets.tolerance import Tolerance

__all__ = ["StageFactor", "Factorization", "StepSolution", "factorize", "EQPData"]


@dataclass
class EQPData:
    """Data of the equality-constrained QP (see module docstring); shapes as Linearization."""

    fx: np.ndarray
    fu: np.ndarray
    Hxx: np.ndarray
    Hxu: np.ndarray
    Huu: np.ndarray
    S_N: np.ndarray
    hx: np.ndarray  # (N+1, nx)
    hu: np.ndarray  # (N, nu)
    d: np.ndarray  # (N, nx)
    Cx: np.ndarray  # (N, nc, nx)
    Cu: np.ndarray  # (N, nc, nu)
    c: np.ndarray  # (N, nc)
    Cbx: np.ndarray  # (N+1, ncs, nx)
    cb: np.ndarray  # (N+1, ncs)
    Wc: np.ndarray  # (N, nc) bool working set
    Wb: np.ndarray  # (N+1, ncs) bool working set (row 0 ignored)


@dataclass
class StageFactor:
    """Per-stage quantities of the backward run (names follow (2.21)-(2.27), (2.47))."""

    K: np.ndarray  # K*(k) (2.47), (nu, nx)
    kff: np.ndarray  # affine part of delta u (2.76)
    Kmu: np.ndarray  # d(mu~)/d(dx), (r, nx)
    kmu: np.ndarray
    S: np.ndarray  # S(k) (2.26)
    s: np.ndarray  # T(k) of (2.77), generalised
    Chat: np.ndarray  # \hat C_x(k), orthonormal rows (q, nx)
    chat: np.ndarray
    Ar: np.ndarray  # (p, r): multipliers of the working rows from mu~
    Bq: np.ndarray  # (p, q_k): ... from mu^(k)
    idx_c: np.ndarray  # working mixed constraints at k
    idx_b: np.ndarray  # working state constraints at k
    p2: int  # rows received from stage k+1
    Ctil_u: np.ndarray  # \tilde C_u(k) = V_r^T
    Ctil_x: np.ndarray
    V0: np.ndarray  # null-space basis of \tilde C_u
    Zuu: np.ndarray  # Z_uu(k) before regularisation
    tau: float  # convexification shift added to Z_uu (0 when none)
    reduced_pd: bool  # V0^T Zuu V0 > 0 without shift


@dataclass
class StepSolution:
    """Primal and dual increments of one QP solve."""

    dx: np.ndarray  # (N+1, nx)
    du: np.ndarray  # (N, nu)
    dlam: np.ndarray  # (N+1, nx)
    dmu: np.ndarray  # (N, nc), zero off the working set
    dmub: np.ndarray  # (N+1, ncs)
    initial_violation: float  # |Chat(0) dx0 + chat(0)| (0 when Chat(0) is empty)


@dataclass
class Factorization:
    """Result of the backward run; :meth:`forward` gives the step for any δx0."""

    stages: list[StageFactor]
    S_N: np.ndarray
    s_N: np.ndarray
    Chat_N: np.ndarray
    chat_N: np.ndarray
    B_N: np.ndarray  # multipliers of working terminal state constraints from mu^(N)
    idx_b_N: np.ndarray
    data: EQPData
    inconsistent: float = 0.0  # largest residual of dropped dependent rows
    regularized: bool = False
    info: dict[str, float] = field(default_factory=dict)

    @property
    def Chat0(self) -> np.ndarray:
        """:math:`\\hat C_x(0)`; empty (0 rows) when the working set is regular (Thm 2.1.1)."""
        return self.stages[0].Chat if self.stages else self.Chat_N

    @property
    def gains(self) -> np.ndarray:
        """Feedback gains K*(k) of (2.47), shape (N, nu, nx)."""
        return np.array([st.K for st in self.stages])

    def forward(self, dx0: np.ndarray, affine: bool = True) -> StepSolution:
        """Forward run: δu(k) = K*(k)δx(k) + k(k), δx(k+1) = f_xδx + f_uδu + d (2.76)/(2.79).

        Parameters
        ----------
        dx0
            Initial-state perturbation δx(0).
        affine
            When False the affine terms are dropped (the pure NE solution (2.46)).

        Returns
        -------
        StepSolution
            Cost: O(N (n + m)^2).
        """
        data = self.data
        N = len(self.stages)
        nx = data.fx.shape[1]
        nu = data.fu.shape[2]
        nc = data.Cx.shape[1]
        ncs = data.Cbx.shape[1]
        dx = np.empty((N + 1, nx))
        du = np.empty((N, nu))
        dlam = np.empty((N + 1, nx))
        dmu = np.zeros((N, nc))
        dmub = np.zeros((N + 1, ncs))
        dx[0] = dx0
        st0 = self.stages[0]
        if st0.Chat.shape[0]:
            r0 = st0.Chat @ dx0 + (st0.chat if affine else 0.0)
            viol = float(np.max(np.abs(r0)))
        else:
            viol = 0.0
        muhat = np.zeros(st0.Chat.shape[0])
        for k, st in enumerate(self.stages):
            xk = dx[k]
            if affine:
                u = st.K @ xk + st.kff
            else:
                u = st.K @ xk
            du[k] = u
            lam = st.S @ xk
            if affine:
                lam = lam + st.s
            if muhat.shape[0]:
                lam = lam + st.Chat.T @ muhat
            dlam[k] = lam
            p1 = st.idx_c.shape[0]
            if st.Ar.shape[0]:
                mut = st.Kmu @ xk + (st.kmu if affine else 0.0)
                om = st.Ar @ mut
                if muhat.shape[0]:
                    om = om + st.Bq @ muhat
                if p1:
                    dmu[k, st.idx_c] = om[:p1]
                muhat_next = om[p1 : p1 + st.p2]
                if st.idx_b.shape[0]:
                    dmub[k, st.idx_b] = om[p1 + st.p2 :]
            else:
                muhat_next = np.zeros(0)
            nxt = data.fx[k] @ xk + data.fu[k] @ u
            if affine:
                nxt = nxt + data.d[k]
            dx[k + 1] = nxt
            muhat = muhat_next
        lamN = self.S_N @ dx[N]
        if affine:
            lamN = lamN + self.s_N
        if muhat.shape[0]:
            lamN = lamN + self.Chat_N.T @ muhat
            if self.idx_b_N.shape[0]:
                dmub[N, self.idx_b_N] = self.B_N @ muhat
        dlam[N] = lamN
        return StepSolution(dx, du, dlam, dmu, dmub, viol)


_EMPTY = np.zeros(0)
_EMPTY_IDX = np.zeros(0, dtype=np.intp)


def _chol(a: np.ndarray) -> np.ndarray | None:
    c, info = dpotrf(a, lower=1, clean=1, overwrite_a=0)
    return c if info == 0 else None


def _cho_solve(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    x, info = dpotrs(c, b, lower=1)
    if info != 0:
        raise NumericalError(f"Cholesky solve failed (LAPACK info {info})")
    return x


def _orthonormal_rows(
    M: np.ndarray, v: np.ndarray, thr: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Rows Y^T spanning the row space of M, the transformed v, the multiplier map, and
    the residual of the dropped (dependent) rows."""
    if M.shape[0] == 0:
        return M, v, np.zeros((0, 0)), 0.0
    W, s, Yt = np.linalg.svd(M, full_matrices=False)
    q = int(np.sum(s > thr))
    Wq = W[:, :q]
    Yq = Yt[:q]
    chat = (Wq.T @ v) / s[:q]
    resid = v - Wq @ (Wq.T @ v)
    B = Wq / s[:q]  # raw multipliers = B @ mu_hat
    return Yq, chat, B, float(np.max(np.abs(resid))) if resid.size else 0.0


def factorize(
    data: EQPData,
    tol: Tolerance,
    *,
    convexify: bool = True,
    regularization: float = 1e-8,
    affine: bool = True,
) -> Factorization:
    """Backward run of the recursion (2.20)-(2.27) / (2.77) for one working set.

    Parameters
    ----------
    data
        QP data along the horizon.
    tol
        Tolerance policy; ``tol.rank`` decides ranks in the back-propagation.
    convexify
        When the reduced Hessian :math:`V_0^T Z_{uu}(k) V_0` is not positive definite,
        replace :math:`H_{uu}(k)` by :math:`H_{uu}(k) + \\tau_k I` with
        :math:`\\tau_k = 1.5\\max(0, -\\lambda_{min}) + \\text{regularization}\\cdot
        \\max(1, \\|Z_{uu}\\|)` (the QP is then strictly convex on its feasible set;
        Lemma 2.1.1).  When False such a stage raises :class:`NumericalError`.
    regularization
        Relative floor of the convexification shift.
    affine
        Include the affine terms h, d, c (False: the homogeneous NE problem).

    Returns
    -------
    Factorization
        Cost: O(N (n + m)^3).
    """
    N = data.fx.shape[0]
    nx = data.fx.shape[1]
    nu = data.fu.shape[2]
    n1 = nx + 1
    # batched stage blocks, columns ordered [x | affine | u]:
    #   G_k = [f_x | d | f_u],  Hk = [[H_xx, h_x, H_xu], [H_ux, H_u, H_uu]]
    G = np.empty((N, nx, n1 + nu))
    G[:, :, :nx] = data.fx
    G[:, :, nx] = data.d if affine else 0.0
    G[:, :, n1:] = data.fu
    Hk = np.empty((N, nx + nu, n1 + nu))
    Hk[:, :nx, :nx] = data.Hxx
    Hk[:, :nx, n1:] = data.Hxu
    Hk[:, nx:, :nx] = np.swapaxes(data.Hxu, 1, 2)
    Hk[:, nx:, n1:] = data.Huu
    if affine:
        Hk[:, :nx, nx] = data.hx[:N]
        Hk[:, nx:, nx] = data.hu
    else:
        Hk[:, :, nx] = 0.0
    GT = np.ascontiguousarray(np.concatenate([np.swapaxes(data.fx, 1, 2),
                                              np.swapaxes(data.fu, 1, 2)], axis=1))
    any_c = data.Wc.any(axis=1) if data.Wc.size else np.zeros(N, bool)
    any_b = data.Wb.any(axis=1) if data.Wb.size else np.zeros(N + 1, bool)
    # terminal (2.20)
    S = data.S_N
    s = data.hx[N] if affine else np.zeros(nx)
    idx_b_N = np.flatnonzero(data.Wb[N]) if any_b[N] else _EMPTY_IDX
    thr_rel = tol.rank
    if idx_b_N.size:
        raw = data.Cbx[N, idx_b_N]
        rv = data.cb[N, idx_b_N] if affine else np.zeros(idx_b_N.size)
        thr = thr_rel * max(1.0, float(np.max(np.abs(raw))))
        Chat, chat, B_N, incons = _orthonormal_rows(raw, rv, thr)
    else:
        Chat = np.zeros((0, nx))
        chat = _EMPTY
        B_N = np.zeros((0, 0))
        incons = 0.0
    S_N, s_N, Chat_N, chat_N = S, s, Chat, chat
    worst_incons = incons
    stages: list[StageFactor] = [None] * N  # type: ignore[list-item]
    regularized = False
    eye_u = np.eye(nu)
    empty_rx = np.zeros((0, nx))
    empty_ru = np.zeros((0, nu))
    empty_00 = np.zeros((0, 0))
    for k in range(N - 1, -1, -1):
        M = S @ G[k]
        M[:, nx] += s
        Z = Hk[k] + GT[k] @ M  # rows [x; u], columns [x | affine | u] (2.25)
        Zuu = Z[nx:, n1:]
        Zuu = 0.5 * (Zuu + Zuu.T)
        has_c = bool(any_c[k])
        has_b = k > 0 and bool(any_b[k])
        p2 = Chat.shape[0]
        tau = 0.0
        if not (has_c or has_b or p2):
            c = _chol(Zuu)
            reduced_pd = c is not None
            if c is None:
                if not convexify:
                    raise NumericalError(f"Z_uu({k}) is not positive definite (Theorem 2.1.1)")
                lmin = float(np.linalg.eigvalsh(Zuu)[0])
                tau = 1.5 * max(0.0, -lmin) + regularization * max(1.0, float(np.abs(Zuu).max()))
                c = _chol(Zuu + tau * eye_u)
                regularized = True
                if c is None:
                    raise NumericalError(f"convexification of Z_uu({k}) failed")
            sol = _cho_solve(c, Z[nx:, :n1])
            Ss = Z[:nx, :n1] - Z[:nx, n1:] @ sol  # [S(k) | T(k)] (2.26), (2.77)
            Snew = Ss[:, :nx]
            st = StageFactor(
                K=-sol[:, :nx], kff=-sol[:, nx], Kmu=empty_rx, kmu=_EMPTY,
                S=0.5 * (Snew + Snew.T), s=Ss[:, nx], Chat=empty_rx, chat=_EMPTY, Ar=empty_00,
                Bq=empty_00, idx_c=_EMPTY_IDX, idx_b=_EMPTY_IDX, p2=0, Ctil_u=empty_ru,
                Ctil_x=empty_rx, V0=eye_u, Zuu=Zuu, tau=tau, reduced_pd=reduced_pd,
            )
            stages[k] = st
            S, s, Chat, chat = st.S, st.s, empty_rx, _EMPTY
            continue
        Zux = Z[nx:, :nx]
        zu = Z[nx:, nx]
        Zxx = Z[:nx, :nx]
        zx = Z[:nx, nx]
        A = data.fx[k]
        Bm = data.fu[k]
        idx_c = np.flatnonzero(data.Wc[k]) if has_c else _EMPTY_IDX
        idx_b = np.flatnonzero(data.Wb[k]) if has_b else _EMPTY_IDX
        p1, p3 = idx_c.size, idx_b.size
        p = p1 + p2 + p3
        # assemble the working rows (2.21), (2.23)
        Eu = np.zeros((p, nu))
        Ex = np.empty((p, nx))
        e = np.zeros(p)
        if p1:
            Eu[:p1] = data.Cu[k, idx_c]
            Ex[:p1] = data.Cx[k, idx_c]
            if affine:
                e[:p1] = data.c[k, idx_c]
        if p2:
            Eu[p1 : p1 + p2] = Chat @ Bm
            Ex[p1 : p1 + p2] = Chat @ A
            if affine:
                e[p1 : p1 + p2] = Chat @ data.d[k] + chat
        if p3:
            Ex[p1 + p2 :] = data.Cbx[k, idx_b]
            if affine:
                e[p1 + p2 :] = data.cb[k, idx_b]
        row_scale = max(1.0, float(np.max(np.abs(Eu))), float(np.max(np.abs(Ex))))
        thr = thr_rel * row_scale
        U, sig, Vt = np.linalg.svd(Eu, full_matrices=True)
        r = int(np.sum(sig > thr))
        Ur, U0 = U[:, :r], U[:, r:]
        Vr = Vt[:r].T
        V0 = Vt[r:].T
        Ar = Ur / sig[:r]
        Ctil_x = Ar.T @ Ex
        ctil = Ar.T @ e
        Chat_raw = U0.T @ Ex
        chat_raw = U0.T @ e
        Chat, chat, Bw, incons = _orthonormal_rows(Chat_raw, chat_raw, thr)
        worst_incons = max(worst_incons, incons)
        Bq = U0 @ Bw if Bw.size else np.zeros((p, 0))
        # null-space solve of (2.27)
        nr = nu - r
        if nr:
            Zr = V0.T @ Zuu @ V0
            c = _chol(Zr)
            reduced_pd = c is not None
            if c is None:
                if not convexify:
                    raise NumericalError(
                        f"reduced Z_uu({k}) is not positive definite (Theorem 2.1.1)"
                    )
                lmin = float(np.linalg.eigvalsh(Zr)[0])
                tau = 1.5 * max(0.0, -lmin) + regularization * max(1.0, float(np.abs(Zuu).max()))
                Zuu_eff = Zuu + tau * eye_u
                c = _chol(Zr + tau * np.eye(nr))
                regularized = True
                if c is None:
                    raise NumericalError(f"convexification of Z_uu({k}) failed")
            else:
                Zuu_eff = Zuu
            # du = Vr ur + V0 w, ur = -(Ctil_x dx + ctil)
            ZV = Zuu_eff @ Vr
            rhs = np.empty((nr, n1))
            rhs[:, :nx] = V0.T @ (Zux - ZV @ Ctil_x)
            rhs[:, nx] = V0.T @ (zu - ZV @ ctil)
            sol = _cho_solve(c, rhs)
            K = -Vr @ Ctil_x - V0 @ sol[:, :nx]
            kff = -Vr @ ctil - V0 @ sol[:, nx]
        else:
            reduced_pd = True
            Zuu_eff = Zuu
            K = -Vr @ Ctil_x
            kff = -Vr @ ctil
        Kmu = -Vr.T @ (Zuu_eff @ K + Zux)
        kmu = -Vr.T @ (Zuu_eff @ kff + zu)
        Snew = Zxx + Zux.T @ K + Ctil_x.T @ Kmu
        snew = zx + Zux.T @ kff + Ctil_x.T @ kmu
        st = StageFactor(
            K=K, kff=kff, Kmu=Kmu, kmu=kmu, S=0.5 * (Snew + Snew.T), s=snew, Chat=Chat,
            chat=chat, Ar=Ar, Bq=Bq, idx_c=idx_c, idx_b=idx_b, p2=p2, Ctil_u=Vr.T,
            Ctil_x=Ctil_x, V0=V0, Zuu=Zuu, tau=tau, reduced_pd=reduced_pd,
        )
        stages[k] = st
        S, s = st.S, st.s
    return Factorization(
        stages=stages, S_N=S_N, s_N=s_N, Chat_N=Chat_N, chat_N=chat_N, B_N=B_N,
        idx_b_N=idx_b_N, data=data, inconsistent=worst_incons, regularized=regularized,
    )
