"""Numba source of the per-model drivers: the Runge-Kutta chain over a horizon and the
evaluations an SQP iteration needs, each one compiled call.

The kernels of :mod:`.model_kernels` evaluate one stage of the generated expressions;
the drivers printed here chain them over a whole horizon:

* ``rk_sweep`` / ``rk_values`` -- stage points and x+ (one RK step from every row of
  a stacked X), plus L and C;
* ``rollout`` -- the sequential rollout x(k+1) = f(x(k), u(k)) of
  ``OptimalControlProblem.simulate`` (the RK variant calls ``pt_ode_values``, the
  discrete one ``pt_dyn_values``, a point kernel of f alone): the operations of the
  scalar ``math`` reference (``CompiledModel.dynamics_point``) in the same order;
* ``rk_first`` -- the same plus the forward-mode Jacobians of x+ (the tape of stage
  Jacobians is kept for the second pass) and the first derivatives of L and C;
* ``rk_second`` -- the reverse (second-order adjoint) sweep giving the Hessian of
  λᵀx+ + L + μᵀC in z = (x, u);
* ``lin_first`` (``lin_full`` for discrete-time dynamics) and
  ``merit`` -- a whole linearisation, and the merit function's two parts
  (:func:`eval_source`);
* ``shift_tail`` -- the model evaluations of an MPC step's shifted start: the new last
  state, the terminal gradient there, the constraint values along the shifted
  trajectory (:func:`eval_source`);
* ``merit_entry``, ``shift_entry``, ``rollout_entry`` -- ``merit``, ``shift_tail`` and
  ``rollout`` as C entry points, which the engine's compiled kernels call by their
  addresses (:mod:`.addresses`; :func:`eval_source`).

The arithmetic follows the NumPy path of ``CompiledModel`` operation by operation (the
same printed expressions, the same order of the Runge-Kutta sums); differences are the
last bits of library functions (``math`` vs NumPy ufuncs) and of BLAS sums, about 1e-16
relative.  (Unrolling the Runge-Kutta stages at generation time was tried: no faster at
run time, ``rk_first`` compiled ~40 % slower.)

Compile cost (measured on the pendulum, issue 18): the point kernels and ``rk_sweep``
are compiled without CPython wrappers (only the drivers call them).  numba-inlining
``rk_first`` and its ``cost_first`` loop into ``lin_first`` (``inline='always'``: not
compiled on their own too) saved ~0.6 s of the model build but made the cache-loaded
``lin_first`` ~1.7 us slower per call at N = 20, so they stay separate functions.

The drivers are generated per model (dimensions and the tableau as constants).  Passing
the kernels to one shared driver module as numba first-class functions was tried: it
compiles the drivers once per machine, but a first-class function built from a
dispatcher is lowered through a process-specific address, so the per-model entry
functions could not be cached (recompiled in every process, ~1.5 s).  The other way
round -- an engine kernel calling the model -- works without that cost through a C entry
point of the model whose address the kernel takes as an integer argument
(:mod:`.addresses`).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["rk_source", "eval_source"]


_RK_TEMPLATE = """
_J = {J}
_S = {s}
_NSUB = {substeps}
_HA = {HA!r}  # h a_ij (tuples: compile-time constants, no global arrays)
_HB = {HB!r}  # h b_i


@_jit_inner
def rk_sweep(X, U, Y, XK):
    K = U.shape[0]  # X may hold one more row (a whole trajectory, as in merit)
    ks = np.zeros((_S, _NX))
    xk = np.empty(_NX)
    for k in range(K):
        for c in range(_NX):
            xk[c] = X[k, c]
        for sub in range(_NSUB):
            for i in range(_S):
                row = (sub * _S + i) * K + k
                # y_i = x + sum_j h a_ij k_j, skipping zero a_ij (runge_kutta._stage_point)
                for c in range(_NX):
                    first = True
                    v = 0.0
                    for j in range(i):
                        hij = _HA[i][j]
                        if hij != 0.0:
                            if first:
                                v = ks[j, c] * hij
                                first = False
                            else:
                                v = v + hij * ks[j, c]
                    Y[row, c] = xk[c] if first else v + xk[c]
                pt_ode_values(Y, row, U, k, ks, i)
            for c in range(_NX):
                v = 0.0
                for i in range(_S):
                    v = v + _HB[i] * ks[i, c] if i else _HB[i] * ks[i, c]
                xk[c] = xk[c] + v
        for c in range(_NX):
            XK[k, c] = xk[c]
    return 0


@_jit
def rk_values(X, U, Y, XK, have, Lv, Cv):
    if not have:
        rk_sweep(X, U, Y, XK)
    cost_values(X, U, Lv, Cv)
    return 0


@_jit
def rk_first(X, U, Y, XK, have, FX, FU, DY, GX, Lv, Cv, Lx, Lu, Cx, Cu):
    K = X.shape[0]
    if not have:
        rk_sweep(X, U, Y, XK)
    dx = np.empty((_NX, _J))
    dk = np.empty((_S, _NX, _J))
    gu = np.zeros((1, _NX, _NU))
    for k in range(K):
        zr = k * 0  # a non-literal 0: one compiled signature of the point kernels
        for a in range(_NX):
            for c in range(_J):
                dx[a, c] = 1.0 if a == c else 0.0
        for sub in range(_NSUB):
            for i in range(_S):
                row = (sub * _S + i) * K + k
                # D y_i = D x + sum_j h a_ij D k_j (the same order as the values).  Kept
                # apart from the twin loop of rk_sweep on purpose: one shared helper on flat
                # views compiled ~0.1 s slower per model (measured, pendulum RK4)
                for a in range(_NX):
                    for c in range(_J):
                        first = True
                        v = 0.0
                        for j in range(i):
                            hij = _HA[i][j]
                            if hij != 0.0:
                                if first:
                                    v = dk[j, a, c] * hij
                                    first = False
                                else:
                                    v = v + hij * dk[j, a, c]
                        DY[row, a, c] = dx[a, c] if first else v + dx[a, c]
                pt_ode_jac(Y, row, U, k, GX, row, gu, zr)
                # D k_i = g_x D y_i + [0 | g_u]
                for a in range(_NX):
                    for c in range(_J):
                        v = 0.0
                        for b in range(_NX):
                            v += GX[row, a, b] * DY[row, b, c]
                        dk[i, a, c] = v
                    for c in range(_NU):
                        dk[i, a, _NX + c] += gu[0, a, c]
            for a in range(_NX):
                for c in range(_J):
                    v = 0.0
                    for i in range(_S):
                        v = v + _HB[i] * dk[i, a, c] if i else _HB[i] * dk[i, a, c]
                    dx[a, c] = dx[a, c] + v
        for a in range(_NX):
            for c in range(_NX):
                FX[k, a, c] = dx[a, c]
            for c in range(_NU):
                FU[k, a, c] = dx[a, _NX + c]
    cost_first(X, U, Lv, Cv, Lx, Lu, Cx, Cu)
    return 0


@_jit
def rk_second(X, U, Y, DY, GX, LAM, MU, HXX, HXU, HUU):
    K = X.shape[0]
    lam = np.empty(_NX)
    om = np.empty((_S, _NX))
    yb = np.empty((_S, _NX))
    hl = np.zeros((_S, _J, _J))
    t = np.empty((_J, _J))
    hs = np.empty((_J, _J))
    hzz = np.empty((_J, _J))
    hc = np.zeros((1, _J, _J))
    for k in range(K):
        zr = k * 0
        for c in range(_NX):
            lam[c] = LAM[k, c]
        for a in range(_J):
            for c in range(_J):
                hzz[a, c] = 0.0
        for sub in range(_NSUB - 1, -1, -1):
            # adjoints: om_i = h b_i lam + sum_(l>i) h a_li yb_l, yb_i = g_x(y_i)^T om_i
            for i in range(_S - 1, -1, -1):
                row = (sub * _S + i) * K + k
                for c in range(_NX):
                    v = lam[c] * _HB[i]
                    for ll in range(i + 1, _S):
                        hli = _HA[ll][i]
                        if hli != 0.0:
                            v = v + hli * yb[ll, c]
                    om[i, c] = v
                for c in range(_NX):
                    v = 0.0
                    for r in range(_NX):
                        v += GX[row, r, c] * om[i, r]
                    yb[i, c] = v
            # sum_i D_i^T Hess(om_i^T g)(y_i, u) D_i
            for i in range(_S):
                row = (sub * _S + i) * K + k
                pt_ode_hess_z(Y, row, U, k, om, i, hl, i)
                # D_i = [[DY], [0 I]]: t = Hl D_i, hs += D_i^T t (upper triangle; the
                # rows of the identity block add single terms, the zero block nothing)
                for a in range(_J):
                    for c in range(_J):
                        v = 0.0
                        for b in range(_NX):
                            v += hl[i, a, b] * DY[row, b, c]
                        if c >= _NX:
                            v += hl[i, a, c]
                        t[a, c] = v
                for a in range(_J):
                    for c in range(a, _J):
                        v = 0.0
                        for b in range(_NX):
                            v += DY[row, b, a] * t[b, c]
                        if a >= _NX:
                            v += t[a, c]
                        hs[a, c] = hs[a, c] + v if i else v
            for a in range(_J):
                for c in range(a, _J):
                    hzz[a, c] = hzz[a, c] + hs[a, c]
                    hzz[c, a] = hzz[a, c]
            for c in range(_NX):
                v = 0.0
                for i in range(_S):
                    v = v + yb[i, c] if i else yb[i, c]
                lam[c] = lam[c] + v
        pt_cost_hess_z(X, k, U, k, MU, k, hc, zr)
        for a in range(_J):
            for c in range(_J):
                t[a, c] = hc[0, a, c] + hzz[a, c]
        for a in range(_NX):
            for c in range(_NX):
                HXX[k, a, c] = (t[a, c] + t[c, a]) * 0.5
            for c in range(_NU):
                HXU[k, a, c] = (t[a, _NX + c] + t[_NX + c, a]) * 0.5
        for a in range(_NU):
            for c in range(_NU):
                HUU[k, a, c] = (t[_NX + a, _NX + c] + t[_NX + c, _NX + a]) * 0.5
    return 0


@_jit
def rollout(x0, U, X):
    # the sequential rollout of CompiledModel._rk_point, the same operations in the same
    # order: y_i = (x + h a_i0 k_0) + h a_i1 k_1 ..., then x += h b_i k_i one i at a time
    K = U.shape[0]
    ks = np.zeros((_S, _NX))  # zero entries of g are never written: they stay zero
    ys = np.empty((_S, _NX))
    xk = np.empty(_NX)
    for c in range(_NX):
        xk[c] = x0[c]
        X[0, c] = xk[c]
    for k in range(K):
        for sub in range(_NSUB):
            for i in range(_S):
                for c in range(_NX):
                    v = xk[c]
                    for j in range(i):
                        hij = _HA[i][j]
                        if hij != 0.0:
                            v = v + hij * ks[j, c]
                    ys[i, c] = v
                pt_ode_values(ys, i, U, k, ks, i)
            for i in range(_S):
                for c in range(_NX):
                    xk[c] = xk[c] + _HB[i] * ks[i, c]
        for c in range(_NX):
            X[k + 1, c] = xk[c]
    return 0

"""


def rk_source(A: Sequence[Sequence[float]], b: Sequence[float], h: float, substeps: int,
              nx: int, nu: int) -> str:
    """numba source of the Runge-Kutta drivers ``rk_sweep``, ``rk_values``, ``rk_first``,
    ``rk_second`` and ``rollout`` for one tableau, step and dimension (see the module
    docstring).

    Parameters
    ----------
    A, b
        Butcher tableau (explicit: rows of ``A`` below the diagonal) and weights.
    h
        Sub-step length.
    substeps
        Sub-steps per sample.
    nx, nu
        Dimensions.

    Returns
    -------
    str
        Python source.

    Notes
    -----
    Layouts: stage points ``Y`` and the tapes are stacked ``((sub*s + i)*K + k, ...)``
    (sub-step, RK stage, horizon stage); ``DY`` holds the Jacobians of the stage points
    with respect to z = (x, u), ``(rows, nx, nx+nu)``, ``GX`` the ODE Jacobians in x at
    the stage points ``(rows, nx, nx)``.
    """
    s = len(b)
    HA = tuple(tuple(h * A[i][j] if j < i else 0.0 for j in range(s)) for i in range(s))
    HB = tuple(h * bi for bi in b)
    return _RK_TEMPLATE.format(J=nx + nu, s=s, substeps=substeps, HA=HA, HB=HB)


_EVAL_CONSTANTS = """
_NX = {nx}
_NU = {nu}
_NC = {nc}
_NCS = {ncs}
"""

# the node and terminal part of a linearisation after its stage part (one text, printed
# into lin_first or lin_full): C-bar, its Jacobian and the Hessian G of mubar^T C-bar at
# k = 0..N, Phi and its derivatives, S_xx(N) = Phi_xx + G(N), H_u, H_x - lambda and the
# defects, then J and the l1 sums of the merit function
_LIN_REST = """
    z = K * 0  # a non-literal 0: one compiled signature of the point kernels
    PX = PHIX.reshape((1, _NX))  # (a view: the point kernel writes rows)
    PXX = np.zeros((1, _NX, _NX))
    phi = np.zeros(1)
    if _NCS:
        for k in range(K + 1):
            pt_state_full(X, k, MUB, k, Cb, k, Cbx, k, G, k)
    pt_terminal_full(X, K, phi, z, PX, z, PXX, z)
    for a in range(_NX):
        for c in range(_NX):
            SXX[a, c] = PXX[0, a, c] + G[K, a, c]
    _gradients(FX, FU, Cx, Cu, Cbx, Lx, Lu, PX[0], F, X, LAM, MU, MUB, Hu, hx, defect)
    v = 0.0
    for k in range(K):
        v += Lv[k]
    objective = v + phi[0]
    v = 0.0
    for k in range(K):
        for c in range(_NX):
            v += abs(defect[k, c])
    s_defect = v
    v = 0.0
    for k in range(K):
        for c in range(_NC):
            w = Cv[k, c]
            v += 0.0 if w < 0.0 else w  # max(w, 0) keeping NaN, as numpy.maximum
    s_c = v
    v = 0.0
    for k in range(1, K + 1):
        for c in range(_NCS):
            w = Cb[k, c]
            v += 0.0 if w < 0.0 else w
    s_cb = v
"""

# out = (J, |x(0) - x0|_1 + w + vc + sum_k>=1 max(C-bar(x_k), 0)) after the stage loop of
# merit has summed J (without Phi), w (the defects' l1 norm) and vc (the violation of C)
_MERIT_REST = """
    p1 = np.zeros(1)
    pt_terminal_values(X, K, p1, z)
    J = J + p1[0]
    v = 0.0
    for c in range(_NX):
        v += abs(X[0, c] - x0[c])
    viol = v + w
    if _NC:
        viol += vc
    if _NCS:
        cb = np.zeros((1, _NCS))
        s = 0.0
        for k in range(1, K + 1):
            pt_state_values(X, k, cb, z)
            for c in range(_NCS):
                v = cb[0, c]
                s += 0.0 if v < 0.0 else v
        viol += s
"""

_EVAL_RK = """

@_jit
def lin_first(X, U, LAM, MU, MUB, F, Lv, Cv, FX, FU, Lx, Lu, Cx, Cu, Cb, Cbx, PHIX, SXX,
              Hu, hx, defect, Y, DY, GX, G, XC, UC, LC, MC):
    # the tape for rk_second: Y, DY, GX of rk_first, G, and private copies of x(k),
    # u(k), lambda(k+1), mu(k)
    K = U.shape[0]
    for k in range(K):
        for c in range(_NX):
            XC[k, c] = X[k, c]
            LC[k, c] = LAM[k + 1, c]
        for c in range(_NU):
            UC[k, c] = U[k, c]
        for c in range(_NC):
            MC[k, c] = MU[k, c]
    rk_first(XC, UC, Y, F, False, FX, FU, DY, GX, Lv, Cv, Lx, Lu, Cx, Cu)
{rest}
    return phi[0], objective, s_defect, s_c, s_cb


@_jit
def merit(X, U, x0):
    K = U.shape[0]
    z = K * 0
    Y = np.zeros((_NSUB * _S * K, _NX))
    XK = np.zeros((K, _NX))
    rk_sweep(X, U, Y, XK)
    l1 = np.zeros(1)
    c1 = np.zeros((1, _NC))
    J = 0.0
    vc = 0.0
    w = 0.0
    for k in range(K):
        pt_cost_values(X, k, U, k, l1, z, c1, z)
        J += l1[0]
        for c in range(_NC):
            v = c1[0, c]
            vc += 0.0 if v < 0.0 else v
    for k in range(K):
        for c in range(_NX):
            w += abs(XK[k, c] - X[k + 1, c])
{merit_rest}
    return J, viol

"""

_EVAL_DISCRETE = """

@_jit
def lin_full(X, U, LAM, MU, MUB, F, Lv, Cv, FX, FU, Lx, Lu, Cx, Cu, Cb, Cbx, PHIX, SXX,
             Hu, hx, defect, HXX, HXU, HUU):
    K = U.shape[0]
    G = np.zeros((K + 1, _NX, _NX))  # the Hessians of mubar^T C-bar at the nodes
    for k in range(K):
        pt_stage_full(X, k, U, k, LAM, k + 1, MU, k, F, k, Lv, k, Cv, k, FX, k, FU, k, Lx, k,
                      Lu, k, Cx, k, Cu, k, HXX, k, HXU, k, HUU, k)
{rest}
    for k in range(1, K):
        for a in range(_NX):
            for c in range(_NX):
                HXX[k, a, c] += G[k, a, c]
    return phi[0], objective, s_defect, s_c, s_cb


@_jit
def merit(X, U, x0):
    K = U.shape[0]
    z = K * 0
    f1 = np.zeros((1, _NX))
    l1 = np.zeros(1)
    c1 = np.zeros((1, _NC))
    J = 0.0
    vc = 0.0
    w = 0.0
    for k in range(K):
        pt_stage_values(X, k, U, k, f1, z, l1, z, c1, z)
        J += l1[0]
        for c in range(_NC):
            v = c1[0, c]
            vc += 0.0 if v < 0.0 else v
        for c in range(_NX):
            w += abs(f1[0, c] - X[k + 1, c])
{merit_rest}
    return J, viol


@_jit
def rollout(x0, U, X):
    # X zero-filled by the caller: the zero entries of f are never written
    K = U.shape[0]
    for c in range(_NX):
        X[0, c] = x0[c]
    for k in range(K):
        pt_dyn_values(X, k, U, k, X, k + 1)  # reads row k before writing row k + 1
    return 0

"""


# the new last node of a shifted trajectory and the values the NE correction's ratio
# tests read, after the caller has written X[:K] (x(1..N) of the previous solution) and U
# (its u(1..N-1) and the new u(N-1)): X[K] = f(X[K-1], U[K-1]) by the rollout driver on
# copies (the numbers of OptimalControlProblem's one-stage model step), Phi_x(X[K]),
# C(X[k], U[k]) for k < K and C-bar(X[k]) for k <= K (outputs zero-filled by the caller)
_SHIFT = """

@_jit
def shift_tail(X, U, PHIX, Cv, Cb):
    K = U.shape[0]
    z = K * 0
    x1 = np.empty(_NX)
    u1 = np.empty((1, _NU))
    X1 = np.zeros((2, _NX))
    for c in range(_NX):
        x1[c] = X[K - 1, c]
    for c in range(_NU):
        u1[0, c] = U[K - 1, c]
    rollout(x1, u1, X1)
    for c in range(_NX):
        X[K, c] = X1[1, c]
    phi = np.zeros(1)
    PXX = np.zeros((1, _NX, _NX))
    pt_terminal_full(X, K, phi, z, PHIX.reshape((1, _NX)), z, PXX, z)
{stage_c}
    if _NCS:
        for k in range(K + 1):
            pt_state_values(X, k, Cb, k)
    return 0
"""

# C(x_k, u_k) into row k of Cv, by the point kernel the stacked stage_constraints loop
# evaluates (L, and f for a discrete model, into scratch rows)
_SHIFT_C_RK = """    l1 = np.zeros(1)
    for k in range(K):
        pt_cost_values(X, k, U, k, l1, z, Cv, k)"""
_SHIFT_C_DISCRETE = """    f1 = np.zeros((1, _NX))
    l1 = np.zeros(1)
    for k in range(K):
        pt_stage_values(X, k, U, k, f1, z, l1, z, Cv, k)"""


# the C entry points of the merit function, the shift's evaluations and the rollout
# (addresses.MERIT_ENTRY_SIGNATURE, SHIFT_ENTRY_SIGNATURE, ROLLOUT_ENTRY_SIGNATURE): the
# engine's compiled kernels call ``merit``, ``shift_tail`` and ``rollout`` through their
# addresses, without being compiled per model (outputs zero-filled by the caller, as the
# drivers')
_MERIT_ENTRY = """

@_nb.cfunc(_MERIT_ENTRY_SIGNATURE, cache=True, error_model='numpy')
def merit_entry(px, pu, px0, N, nx, nu, pout):
    if nx != _NX or nu != _NU or N < 0:
        return -1
    X = _nb.carray(_float_pointer(px), (N + 1, _NX))
    U = _nb.carray(_float_pointer(pu), (N, _NU))
    x0 = _nb.carray(_float_pointer(px0), (_NX,))
    out = _nb.carray(_float_pointer(pout), (2,))
    J, viol = merit(X, U, x0)
    out[0] = J
    out[1] = viol
    return 0


@_nb.cfunc(_SHIFT_ENTRY_SIGNATURE, cache=True, error_model='numpy')
def shift_entry(px, pu, pphix, pcv, pcb, N, nx, nu, nc, ncs):
    if nx != _NX or nu != _NU or nc != _NC or ncs != _NCS or N < 1:
        return -1
    X = _nb.carray(_float_pointer(px), (N + 1, _NX))
    U = _nb.carray(_float_pointer(pu), (N, _NU))
    PHIX = _nb.carray(_float_pointer(pphix), (_NX,))
    Cv = _nb.carray(_float_pointer(pcv), (N, _NC))
    Cb = _nb.carray(_float_pointer(pcb), (N + 1, _NCS))
    shift_tail(X, U, PHIX, Cv, Cb)
    return 0


@_nb.cfunc(_ROLLOUT_ENTRY_SIGNATURE, cache=True, error_model='numpy')
def rollout_entry(px0, pu, px, N, nx, nu):
    if nx != _NX or nu != _NU or N < 0:
        return -1
    x0 = _nb.carray(_float_pointer(px0), (_NX,))
    U = _nb.carray(_float_pointer(pu), (N, _NU))
    X = _nb.carray(_float_pointer(px), (N + 1, _NX))
    rollout(x0, U, X)
    return 0
"""


def eval_source(nx: int, nu: int, nc: int, ncs: int, rk: bool, callees_digest: str) -> str:
    r"""numba source of the evaluation drivers of one model: a linearisation and the merit
    values along a whole trajectory, each one compiled call.

    Parameters
    ----------
    nx, nu, nc, ncs
        Dimensions.
    rk
        True for a Runge-Kutta discretisation (the drivers chain ``rk_first`` /
        ``rk_second`` / ``rk_sweep`` of :func:`rk_source`, which must be in the same
        module), False for discrete-time dynamics (``pt_stage_full`` / ``pt_stage_values``).
    callees_digest
        Hash of :mod:`.gradient_kernels` (whose kernel the drivers call) and of
        :mod:`.addresses` (whose intrinsics the merit entry point compiles in): written
        into the source, so that a change there gives a new module file and numba's disk
        cache of the drivers is not reused stale.

    Returns
    -------
    str
        Python source.

    Notes
    -----
    Drivers (arrays C-contiguous float64, outputs zero-filled by the caller):

    * ``lin_first`` (RK) / ``lin_full`` (discrete): from the trajectory ``X`` (N+1, nx),
      ``U``, ``LAM`` (N+1, nx), ``MU``, ``MUB`` (N+1, ncs) every array of
      :class:`~controllers.nmpc.problem.Linearization` except the Hessians (which
      ``lin_full`` writes too, with :math:`\bar\mu^T\bar C_{xx}` added for k >= 1);
      they return ``(Phi, J, sum|f - x_+|, sum max(C, 0), sum_{k>=1} max(C-bar, 0))``
      as floats.  The RK variant also fills the tape (``Y, DY, GX`` of ``rk_first``,
      the Hessians ``G`` of :math:`\bar\mu^T\bar C` at the nodes, copies of x(k), u(k),
      λ(k+1), μ(k)) that ``rk_second`` turns into the Hessians (the reverse sweep; the
      caller adds ``G`` at k >= 1), so the first-order call does not pay for them.
      Scratch arrays (Φ_xx, ``G`` of ``lin_full``) are allocated inside: each array
      argument costs ~0.07 us of numba dispatch, each array returned to Python ~0.5 us
      of boxing (measured), so the caller allocates only what it keeps.  (The tape as
      one flat block sliced inside the drivers, with a ``lin_second`` for the Hessians,
      was measured: ~2 us less per linearisation at N = 20, but the slicing function
      and ``lin_second`` took ~1.1 s more CPU to compile per RK model, against the
      20 s cold-compile budget of issue 18; not adopted);
    * ``merit(X, U, x0)``: ``(J, l1 violation)`` of the merit function as floats (the
      rollout of the dynamics, the costs, the constraints; no derivatives);
    * ``rollout(x0, U, X)`` (discrete; the RK one is in :func:`rk_source`): the states
      X (N+1, nx) of x(0) = x0, x(k+1) = f(x(k), u(k)) by the point kernel
      ``pt_dyn_values`` (X zero-filled by the caller);
    * ``shift_tail(X, U, PHIX, Cv, Cb)``: the model evaluations of an MPC step's shifted
      start in one call -- from a shifted trajectory whose rows X[:N] and U the caller
      wrote, the new last state X[N] = f(X[N-1], U[N-1]) (by ``rollout``, the numbers of
      the one-stage model step), :math:`\Phi_x(x(N))` into ``PHIX`` (nx,), C (N, nc) and
      :math:`\bar C` (N+1, ncs) along the whole trajectory (the point kernels of the
      stacked loops ``stage_constraints`` and ``state_values`` evaluate; outputs
      zero-filled by the caller);
    * ``merit_entry``, ``shift_entry``, ``rollout_entry``: ``merit``, ``shift_tail`` and
      ``rollout`` as C entry points (``numba.cfunc``, signatures
      :data:`.addresses.MERIT_ENTRY_SIGNATURE`, :data:`.addresses.SHIFT_ENTRY_SIGNATURE`,
      :data:`.addresses.ROLLOUT_ENTRY_SIGNATURE`) on the addresses of their arrays (the
      merit's two numbers into a (2,) output), for the engine's kernels
      (:mod:`.addresses`); they return -1 without reading anything when the dimensions
      they are given are not the model's.

    Sums run in index order (the NumPy reference sums pairwise: the values agree to
    rounding, ~1e-16 relative per term).  Cost O(N), one pass.
    """
    consts = _EVAL_CONSTANTS.format(nx=nx, nu=nu, nc=nc, ncs=ncs)
    head = ("from controllers.nmpc.compiled.gradient_kernels import (\n"
            f"    hamiltonian_gradients as _gradients)  # sources {callees_digest}\n"
            "from controllers.nmpc.compiled.addresses import (\n"
            "    MERIT_ENTRY_SIGNATURE as _MERIT_ENTRY_SIGNATURE,\n"
            "    SHIFT_ENTRY_SIGNATURE as _SHIFT_ENTRY_SIGNATURE,\n"
            "    ROLLOUT_ENTRY_SIGNATURE as _ROLLOUT_ENTRY_SIGNATURE,\n"
            "    float_pointer as _float_pointer)\n")
    body = (_EVAL_RK if rk else _EVAL_DISCRETE).replace("{rest}", _LIN_REST.rstrip("\n"))
    body += _SHIFT.replace("{stage_c}", _SHIFT_C_RK if rk else _SHIFT_C_DISCRETE)
    body += _MERIT_ENTRY
    return head + consts + body.replace("{merit_rest}", _MERIT_REST.rstrip("\n"))
