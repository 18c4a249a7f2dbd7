"""N-step controllable sets of the chain of masses: implicit lifted sets against the explicit
projection.

The plant is ``cases.chain_of_masses`` (n/2 masses, ZOH 0.1 s, |x| <= 5, |u| <= 1, W the
box 0.01); the target is its maximal RPI set under the LQR gain (``rs.max_rpi`` of
``A + BK`` in ``X ∩ {|K x| <= 1}`` with W).  For n = 2, 4, 6, 8 and N = 2, 5, 10:

* ``build``: ``rs.n_step_controllable_set(..., method="lifted",
  representation="implicit")``, the robust open-loop set as one polyhedron in
  ``(x, u_0, ..., u_{N−1})`` (no projection); the note gives its lifted dimension and
  rows.  Verified: ``K ⊆ X`` (one support LP per row of X).
* ``support query``: time per direction of ``K.support`` (one LP over the lifted set),
  20 random directions.  Verified against the explicit set where that is computed.
* ``membership query``: time per point of ``K.contains`` (one LP), on 20 points known to
  be inside (``c + 0.9 (s − c)``, s a support vector, c the interior point) and 20 known
  to be outside (``c + 1.1 (s − c)``).  Verified: all answers right.
* ``recursive, W = 0``: the closed-loop recursion without disturbance, implicit (nested
  lifted sets, one emptiness LP per step); verified equal to the nominal lifted set in
  20 directions.
* ``robustsets[explicit]``: the same robust set by ``representation="polytope"`` (the
  lifted polyhedron projected, ``projection="auto"``), where it finishes within about a
  minute: n = 2 for every N, and n = 4, N = 2 without ``--quick`` (10-35 s, 2647 facets
  on the 2-core machine; N = 5 did not finish in 90 s).  Larger cases are not run.

No peer computes these sets beyond two states (MPT3 projects explicitly, as the baseline
row does), so there are no peer rows.
"""

from __future__ import annotations

import time
from typing import cast

import numpy as np

import robustsets as rs
from bench._timing import time_call
from cases.chain_of_masses import chain_of_masses

DIMS = (2, 4, 6, 8)
HORIZONS = (2, 5, 10)
QUERIES = 20


def _chain(n: int):
    c = chain_of_masses(n)
    X = rs.Polytope.box(-c.x_max * np.ones(n), c.x_max * np.ones(n))
    U = rs.Polytope.box(-c.u_max * np.ones(c.m), c.u_max * np.ones(c.m))
    XK = rs.Polytope.from_hrep(np.vstack([np.eye(n), -np.eye(n), c.K, -c.K]),
                               np.r_[c.x_max * np.ones(2 * n), c.u_max * np.ones(2 * c.m)])
    T = rs.max_rpi(c.A_K, XK, c.W)
    return c, X, U, T


def _explicit_runs(n: int, N: int, quick: bool) -> bool:
    return n <= 2 or (n == 4 and N == 2 and not quick)


def run(quick: bool = False) -> list[dict]:
    """Rows ``case, library, median_s, p95_s, ok, note`` (module docstring).

    Parameters
    ----------
    quick : bool
        One repetition, and no explicit projection beyond n = 2.

    Returns
    -------
    list of dict
        One row per case and route.
    """
    rows: list[dict] = []
    reps = 1 if quick else 3
    for n in DIMS:
        c, X, U, T = _chain(n)
        rng = np.random.default_rng(n)
        for N in HORIZONS:
            case = f"n_step chain n={n} N={N}"

            def build(c=c, X=X, U=U, T=T, N=N):
                return rs.n_step_controllable_set(c.A, c.B, X, U, T, N, c.W, method="lifted",
                                                  representation="implicit")

            med, p95, out = time_call(build, reps)
            K = cast(rs.ProjectedPolytope, out)
            inside_X = bool(K <= X)
            rows.append(dict(case=case + ": build", library="robustsets[implicit]",
                             median_s=med, p95_s=p95, ok=inside_X and not K.is_empty,
                             note=f"lifted dim {K.lifted_dim}, {K.num_rows} rows; "
                                  "no projection"))
            D = rng.normal(size=(QUERIES, n))
            t0 = time.perf_counter()
            h = np.asarray(K.support(D))
            ts = (time.perf_counter() - t0) / QUERIES
            ok_support = bool(np.all(np.isfinite(h)))
            note_support = "1 LP per direction"
            Ke = None
            if _explicit_runs(n, N, quick):
                t0 = time.perf_counter()
                Ke = rs.n_step_controllable_set(c.A, c.B, X, U, T, N, c.W, method="lifted")
                te = time.perf_counter() - t0
                diff = float(np.max(np.abs(np.asarray(Ke.support(D)) - h)))
                ok_support = ok_support and diff <= 1e-7
                note_support += f"; max |h - h_explicit| = {diff:.1e}"
                rows.append(dict(case=case + ": build", library="robustsets[explicit]",
                                 median_s=te, p95_s=te, ok=diff <= 1e-7,
                                 note=f"{Ke.A.shape[0]} facets (one run)"))
            else:
                rows.append(dict(case=case + ": build", library="robustsets[explicit]",
                                 median_s=None, p95_s=None, ok=False,
                                 note="not run: the projection takes minutes (n = 4, N = 2: "
                                      "10-35 s, 2647 facets; N = 5 > 90 s)"))
            rows.append(dict(case=case + ": support query", library="robustsets[implicit]",
                             median_s=ts, p95_s=ts, ok=ok_support, note=note_support))
            ctr = K.interior_point()
            S = np.atleast_2d(K.support_vector(D))
            P_in = ctr + 0.9 * (S - ctr)
            P_out = ctr + 1.1 * (S - ctr)
            far = h - D @ ctr > 1e-6  # directions with S on the far side of the centre
            t0 = time.perf_counter()
            got_in = np.asarray(K.contains(P_in))
            got_out = np.asarray(K.contains(P_out))
            tc = (time.perf_counter() - t0) / (2 * QUERIES)
            ok_c = bool(np.all(got_in) and not np.any(got_out[far]))
            if Ke is not None:
                ok_c = ok_c and bool(np.array_equal(np.asarray(Ke.contains(P_in)), got_in))
            rows.append(dict(case=case + ": membership query", library="robustsets[implicit]",
                             median_s=tc, p95_s=tc, ok=ok_c,
                             note=f"1 LP per point; {QUERIES} inside, {int(far.sum())} outside"))

            def recursive(c=c, X=X, U=U, T=T, N=N):
                return rs.n_step_controllable_set(c.A, c.B, X, U, T, N,
                                                  representation="implicit")

            med, p95, Kr = time_call(recursive, reps)
            Kn = rs.n_step_controllable_set(c.A, c.B, X, U, T, N, method="lifted",
                                            representation="implicit")
            Kr = cast(rs.ProjectedPolytope, Kr)
            same = bool(np.allclose(np.asarray(Kr.support(D)), np.asarray(Kn.support(D)),
                                    atol=1e-7))
            rows.append(dict(case=case + ": recursive, W = 0", library="robustsets[implicit]",
                             median_s=med, p95_s=p95, ok=same,
                             note=f"nested lifted sets, {N} emptiness LPs; equal to the "
                                  "nominal lifted set in 20 directions"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run(quick=True):
        print(row)
