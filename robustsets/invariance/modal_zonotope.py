r"""The modal polygon template: generator directions in which a Schur A contracts.

In real modal coordinates ``A = V Λ V^{-1}`` acts as λ on a real eigenvector and as
``ρ R(θ)`` on the plane ``span(Re v, Im v)`` of a complex pair.  On that plane the
template holds m generators ``cos(πj/m) Re v + sin(πj/m) Im v`` (a regular 2m-gon);
rotating one by θ lands between two neighbours, ``R(θ) g_j = a g_j + b g_{j+1}`` with
``a, b >= 0``, ``a + b = cos(π/(2m) − φ)/cos(π/(2m))``, ``φ = θ mod π/m`` (law of sines),
so the plane is contracted in the ℓ1 sense of the zonotope-containment LP
(:mod:`robustsets.invariance.zonotope_rpi_lp`) iff ``κ(ρ, θ, m) < 1``
(:func:`polygon_factor`), which holds for m large enough whenever ρ < 1.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..tolerance import Tolerance, resolve
from ..validation import as_square

__all__ = ["modal_generators", "polygon_factor", "MAX_POLYGON"]

#: largest number of generators per complex pair in the modal template
MAX_POLYGON = 64


def polygon_factor(rho: float, theta: float, m: int) -> float:
    r"""ℓ1 contraction factor of ``ρ R(θ)`` on the regular 2m-gon zonotope.

    Parameters
    ----------
    rho : float
        Modulus of the complex eigenvalue, ``0 <= ρ < 1``.
    theta : float
        Its argument (radians).
    m : int
        Number of generators of the polygon (at angles ``πj/m``), ``m >= 2``.

    Returns
    -------
    float
        ``κ = ρ cos(π/(2m) − φ) / cos(π/(2m))``, ``φ = |θ| mod π/m``: the row sums of
        the exact representation ``ρ R(θ) g_j = a g_j + b g_{j+1}`` (module docstring).
        O(1).
    """
    half = math.pi / (2 * m)
    phi = abs(theta) % (math.pi / m)
    return rho * math.cos(half - phi) / math.cos(half)


def _modal_blocks(A: np.ndarray, t: Tolerance) -> list[tuple[np.ndarray, float, float | None]]:
    """Real modal blocks ``(V_block, ρ, θ or None)`` of a diagonalisable A."""
    n = A.shape[0]
    lam, Vc = np.linalg.eig(A)
    cond = np.linalg.cond(Vc)
    if not np.isfinite(cond) or cond > 1.0 / (t.rank * 1e3):
        raise InvalidInputError(
            f"modal_generators: A is not diagonalisable to working accuracy (eigenvector "
            f"condition number {cond:.3g}); pass template= to rpi_zonotope")
    used = np.zeros(n, dtype=bool)
    out: list[tuple[np.ndarray, float, float | None]] = []
    for j in range(n):
        if used[j]:
            continue
        used[j] = True
        if abs(lam[j].imag) <= t.zero * max(1.0, abs(lam[j])) * 1e3:
            out.append((np.real(Vc[:, [j]]), float(abs(lam[j])), None))
            continue
        k = int(np.argmin(np.where(used, np.inf, np.abs(lam - np.conj(lam[j])))))
        used[k] = True
        out.append((np.column_stack([np.real(Vc[:, j]), np.imag(Vc[:, j])]),
                    float(abs(lam[j])), float(abs(np.angle(lam[j])))))
    return out


def _polygon_counts(blocks: list[tuple[np.ndarray, float, float | None]], extra: int
                    ) -> list[int]:
    """Generators per block: 1 per real mode, the least m with κ < 1 per complex pair,
    then ``extra`` more given one at a time to the pair with the largest κ."""
    counts: list[int] = []
    for _, rho, theta in blocks:
        if theta is None:
            counts.append(1)
            continue
        m = 2
        while polygon_factor(rho, theta, m) >= 1.0 and m < MAX_POLYGON:
            m += 1
        counts.append(m)
    pairs = [i for i, b in enumerate(blocks) if b[2] is not None]
    for _ in range(extra):
        open_pairs = [i for i in pairs if counts[i] < MAX_POLYGON]
        if not open_pairs:
            break
        worst = max(open_pairs, key=lambda i: polygon_factor(blocks[i][1],
                                                             float(blocks[i][2] or 0.0),
                                                             counts[i]))
        counts[worst] += 1
    return counts


def _assemble(blocks: list[tuple[np.ndarray, float, float | None]], counts: list[int]
              ) -> np.ndarray:
    cols: list[np.ndarray] = []
    for (V, _, theta), m in zip(blocks, counts, strict=True):
        if theta is None:
            cols.append(V[:, 0])
            continue
        for ang in math.pi * np.arange(m) / m:
            cols.append(math.cos(ang) * V[:, 0] + math.sin(ang) * V[:, 1])
    G = np.column_stack(cols)
    return G / np.linalg.norm(G, axis=0)


def modal_generators(A: Any, order: float | None = None, *,
                     tolerance: Tolerance | None = None) -> np.ndarray:
    r"""Modal polygon template: generator directions in which a Schur A is ℓ1-contractive.

    Parameters
    ----------
    A : (n, n) array_like
        Schur matrix, diagonalisable.
    order : float, optional
        Fill the template up to ``floor(order · n)`` generators, each extra one going to
        the complex pair with the largest contraction factor κ (a larger polygon there);
        default: the minimal template.
    tolerance : Tolerance, optional
        Tolerance policy (conditioning of the eigenvectors).

    Returns
    -------
    ndarray, shape (n, p)
        Unit columns: the real eigenvector of each real mode, and for a complex pair
        ``λ = ρ e^{iθ}`` with eigenvector ``v`` the m directions
        ``cos(πj/m) Re v + sin(πj/m) Im v``, ``j < m``, m the least with
        ``κ(ρ, θ, m) < 1`` (:func:`polygon_factor`).

    Raises
    ------
    InvalidInputError
        A not diagonalisable to working accuracy, or ``order`` below what the minimal
        template needs (``p_min / n``).

    Notes
    -----
    For every such template the LP of :func:`rpi_zonotope` is feasible (module
    docstring).  O(n³) for the eigendecomposition plus O(n p).
    """
    t = resolve(tolerance)
    A = as_square("A", A)
    n = A.shape[0]
    blocks = _modal_blocks(A, t)
    counts = _polygon_counts(blocks, 0)
    p0 = sum(counts)
    extra = 0
    if order is not None:
        budget = int(math.floor(_check_order(order) * n))
        if budget < p0:
            raise InvalidInputError(
                f"modal_generators: order {order} allows {budget} generators, but the "
                f"modal template needs {p0} (order >= {p0 / n:.3g}) for A to contract it")
        extra = budget - p0
    return _assemble(blocks, _polygon_counts(blocks, extra))


def _check_order(order: Any) -> float:
    try:
        o = float(order)
    except (TypeError, ValueError):
        raise InvalidInputError(f"order must be a number >= 1; got {order!r}") from None
    if isinstance(order, bool) or not math.isfinite(o) or o < 1.0:
        raise InvalidInputError(f"order must be a number >= 1; got {order!r}")
    return o
