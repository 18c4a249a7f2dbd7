"""Shared helpers of the NMPC tests: random QP data, dense KKT reference, small models."""

from __future__ import annotations

import numpy as np

from controllers.nmpc import ops
from controllers.nmpc.recursion import EQPData


def random_eqp(
    rng: np.random.Generator,
    N: int,
    nx: int,
    nu: int,
    nc: int,
    ncs: int,
    Wc: np.ndarray | None = None,
    Wb: np.ndarray | None = None,
    affine: bool = True,
) -> EQPData:
    """Random convex EQP data with the given working sets (Z_uu > 0 by construction)."""

    def spd(n: int, shift: float = 0.5) -> np.ndarray:
        A = rng.standard_normal((n, n))
        return A @ A.T / n + shift * np.eye(n)

    fx = rng.standard_normal((N, nx, nx)) / np.sqrt(nx)
    fu = rng.standard_normal((N, nx, nu))
    Hxx = np.empty((N, nx, nx))
    Hxu = np.empty((N, nx, nu))
    Huu = np.empty((N, nu, nu))
    for k in range(N):
        M = spd(nx + nu)
        Hxx[k], Hxu[k], Huu[k] = M[:nx, :nx], M[:nx, nx:], M[nx:, nx:]
    scale = 1.0 if affine else 0.0
    return EQPData(
        fx=fx, fu=fu, Hxx=Hxx, Hxu=Hxu, Huu=Huu, S_N=spd(nx),
        hx=scale * rng.standard_normal((N + 1, nx)) * np.r_[0.0, np.ones(N)][:, None],
        hu=scale * rng.standard_normal((N, nu)),
        d=scale * rng.standard_normal((N, nx)),
        Cx=rng.standard_normal((N, nc, nx)), Cu=rng.standard_normal((N, nc, nu)),
        c=scale * rng.standard_normal((N, nc)),
        Cbx=rng.standard_normal((N + 1, ncs, nx)), cb=scale * rng.standard_normal((N + 1, ncs)),
        Wc=np.zeros((N, nc), bool) if Wc is None else Wc,
        Wb=np.zeros((N + 1, ncs), bool) if Wb is None else Wb,
    )


def dense_eqp_solve(data: EQPData, dx0: np.ndarray):
    """Solve the EQP as one dense KKT system; returns (dx, du, dlam, dmu, dmub)."""
    N, nx, _ = data.fx.shape
    nu = data.fu.shape[2]
    nz = (N + 1) * nx + N * nu

    def ix(k: int) -> slice:
        return slice(k * nx, (k + 1) * nx)

    def iu(k: int) -> slice:
        o = (N + 1) * nx
        return slice(o + k * nu, o + (k + 1) * nu)

    H = np.zeros((nz, nz))
    g = np.zeros(nz)
    for k in range(N):
        H[ix(k), ix(k)] = data.Hxx[k]
        H[ix(k), iu(k)] = data.Hxu[k]
        H[iu(k), ix(k)] = data.Hxu[k].T
        H[iu(k), iu(k)] = data.Huu[k]
        g[ix(k)] = data.hx[k]
        g[iu(k)] = data.hu[k]
    H[ix(N), ix(N)] = data.S_N
    g[ix(N)] = data.hx[N]
    rows, rhs, tags = [], [], []
    for i in range(nx):  # dx(0) = dx0
        r = np.zeros(nz)
        r[k0 := i] = 1.0
        del k0
        rows.append(r)
        rhs.append(dx0[i])
        tags.append(("x0", i))
    for k in range(N):  # dx(k+1) - fx dx - fu du = d
        for i in range(nx):
            r = np.zeros(nz)
            r[ix(k + 1).start + i] = 1.0
            r[ix(k)] -= data.fx[k, i]
            r[iu(k)] -= data.fu[k, i]
            rows.append(r)
            rhs.append(data.d[k, i])
            tags.append(("dyn", k, i))
        for j in np.flatnonzero(data.Wc[k]):
            r = np.zeros(nz)
            r[ix(k)] = data.Cx[k, j]
            r[iu(k)] = data.Cu[k, j]
            rows.append(r)
            rhs.append(-data.c[k, j])
            tags.append(("c", k, j))
    for k in range(1, N + 1):
        for j in np.flatnonzero(data.Wb[k]):
            r = np.zeros(nz)
            r[ix(k)] = data.Cbx[k, j]
            rows.append(r)
            rhs.append(-data.cb[k, j])
            tags.append(("b", k, j))
    A = np.array(rows)
    b = np.array(rhs)
    m = A.shape[0]
    KKT = np.block([[H, A.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(KKT, np.concatenate([-g, b]))
    z, nu_ = sol[:nz], sol[nz:]
    dx = z[: (N + 1) * nx].reshape(N + 1, nx)
    du = z[(N + 1) * nx :].reshape(N, nu)
    dlam = np.zeros((N + 1, nx))
    dmu = np.zeros(data.c.shape)
    dmub = np.zeros(data.cb.shape)
    for t, v in zip(tags, nu_, strict=True):
        if t[0] == "x0":
            dlam[0, t[1]] = -v
        elif t[0] == "dyn":
            dlam[t[1] + 1, t[2]] = -v
        elif t[0] == "c":
            dmu[t[1], t[2]] = v
        else:
            dmub[t[1], t[2]] = v
    return dx, du, dlam, dmu, dmub, np.linalg.matrix_rank(A) == m


def pendulum_ode(x, u):
    """Inverted pendulum on a cart (2.2.4, from [110]); x1 = pi is upright."""
    s, c = ops.sin(x[0]), ops.cos(x[0])
    d = 1 + 0.5 * s**2
    return np.array([
        x[1],
        -0.5 * (x[1] ** 2 * s * c + s) / d - c / d * u[0],
        x[3],
        1.5 * (x[1] ** 2 * s - c * s) / d + 3 / d * u[0],
    ])
