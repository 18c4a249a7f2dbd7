"""Test data defined here (the cases package is written separately) and independent
reference computations used by the robust-controller tests."""

from __future__ import annotations

import numpy as np

import robustsets as rs
from robustsets.lp import LinearProgram

# ---------------------------------------------------------------- fin stabilizer (4.51)
# SEED-NOTES item 1, reading (b): B_d -> -B_d, u = K x with the printed K.
A_FIN = np.array([[0.99, 0.095], [-0.08, 0.90]])
B_FIN = -np.array([[-0.007], [-0.142]])
BW_FIN = np.array([[0.004], [0.095]])
K_FIN = np.array([[-6.31, -3.66]])
ALPHA_SAT = 0.436
ALPHA_STALL = 0.41
RF_OVER_U = 4.22 / 7.7167
N_FIN = 10


def fin_W(amplitude: float = 0.2) -> rs.Polytope:
    """W = {B_w w : |w| <= amplitude} (a segment in R^2)."""
    return rs.Polytope.from_vrep(np.vstack([amplitude * BW_FIN[:, 0],
                                            -amplitude * BW_FIN[:, 0]]))


def fin_omega() -> rs.Polytope:
    """(4.47)-(4.48) as written in (4.52)-(4.53): |u| <= sat, |c_u u + c_x x| <= stall,
    c_u = 1, c_x = [0, r_f/U], in (u, x) = (u, phi, p) (reading (b): the model's B_d is
    sign-flipped, the constraint rows are those of (4.52))."""
    G = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0],
                  [1.0, 0.0, RF_OVER_U], [-1.0, 0.0, -RF_OVER_U]])
    g = np.array([ALPHA_SAT, ALPHA_SAT, ALPHA_STALL, ALPHA_STALL])
    return rs.Polytope.from_hrep(G, g)


# ---------------------------------------------------------------- reference max RPI
def reference_max_rpi(AK: np.ndarray, H: np.ndarray, h: np.ndarray, Wv: np.ndarray,
                      max_iter: int = 200) -> rs.Polytope:
    """Maximal RPI subset of {x : H x <= h} for x+ = AK x + w, w in conv(Wv).

    Gilbert-Tan with disturbance: rows H AK^j x <= h - sum_{i<j} max_v H AK^i v; stop
    when every new row is redundant (LP)."""
    rows, rhs = [H], [h]
    D = H.copy()
    shift = np.zeros(H.shape[0])
    for _ in range(max_iter):
        shift = shift + np.max(D @ Wv.T, axis=1)
        D = D @ AK
        A = np.vstack(rows)
        b = np.concatenate(rhs)
        lp = LinearProgram(A, b)
        new_b = h - shift
        if np.any(new_b < 0):
            raise RuntimeError("empty max RPI")
        redundant = True
        for d, bb in zip(D, new_b, strict=True):
            res = lp.maximize(d)
            if res.status != "optimal" or res.value > bb + 1e-10:
                redundant = False
                break
        if redundant:
            return rs.Polytope.from_hrep(A, b)
        rows.append(D.copy())
        rhs.append(new_b)
    raise RuntimeError("max RPI not determined")
