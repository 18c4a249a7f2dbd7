"""Dimension scaling of the set queries: LP-only answers against the vertex route.

Random H-polytopes (seeded): ``4n`` rows with standard normal normals and right-hand
sides in [1, 2], for n = 2, 3, 4, 6, 8, 10, 12, 16, 20.  Each query runs on a fresh
Polytope (no cached representation), so a row measures what a first call costs:

``is_empty``, ``chebyshev_center``, ``interior_point``, ``contains`` (100 points),
``support`` (20 directions), ``bounding_box``, ``P <= B`` (B a box), ``(P & B).is_empty``
(an intersection is free until queried), and the minimal H-rep ``P.A`` (the route the
rule of :func:`robustsets.hrep.prefer_vertex_route` picks, plus a row forcing the LP
route).

Baseline (library ``robustsets[vertex route]``): the exact-polytope route of earlier
releases, where the first query of an H-set built its canonical form (vertex
enumeration, :func:`robustsets.conversion.canonical_from_halfspaces`): its time is that
conversion plus the query on the canonical form.  It is run where it finishes in
reasonable time (one conversion per n; none in ``--quick`` from n = 10 on, none at all
from n = 16 on) and its answers are compared with the LP answers (``ok``).

A row ``all queries`` per n sums the LP-route medians (target: < 1 s at n = 20).

Cost in the number of directions: ``support, k directions`` for k = 5, 20, 80 on a fresh
Polytope, the batched LPs (:meth:`robustsets.lp.LinearProgram.maximize_batch`, the
route ``support`` takes) against ``robustsets[sequential LPs]``, one warm-started
``maximize`` per direction on the same model (the reference path); the note gives the
solves answered by the dense simplex and by HiGHS.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

import robustsets as rs
from bench._timing import time_call
from robustsets import conversion, hrep
from robustsets.tolerance import DEFAULT as TOL

P_ = rs.Polytope
DIMS = (2, 3, 4, 6, 8, 10, 12, 16, 20)
#: dimension from which the vertex route is not run (measured: 20 s at n = 12, and the
#: conversion grows about 30-fold per two dimensions there)
VERTEX_SKIP_FROM = 16
#: in --quick, the vertex route is not run from this dimension on
VERTEX_SKIP_QUICK_FROM = 10
#: numbers of support directions of the k-scaling rows
DIRECTIONS = (5, 20, 80)


def problem(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)``: 4n random rows in R^n (seeded by n)."""
    rng = np.random.default_rng(1000 + n)
    return rng.standard_normal((4 * n, n)), rng.uniform(1.0, 2.0, 4 * n)


def _queries(n: int) -> dict[str, Callable[[P_], object]]:
    rng = np.random.default_rng(n)
    X = 0.3 * rng.standard_normal((100, n))
    D = rng.standard_normal((20, n))
    B = P_.box(-10 * np.ones(n), 10 * np.ones(n))
    return {
        "is_empty": lambda P: P.is_empty,
        "chebyshev_center": lambda P: P.chebyshev_center()[1],
        "interior_point": lambda P: P.contains(P.interior_point()),
        "contains": lambda P: P.contains(X),
        "support": lambda P: P.support(D),
        "bounding_box": lambda P: np.r_[P.bounding_box()],
        "P <= B": lambda P: P <= B,
        "intersection": lambda P: (P & B).is_empty,
        "minimal H-rep": lambda P: P.A.shape[0],
    }


def _agree(x: object, y: object) -> bool:
    try:
        return bool(np.allclose(np.asarray(x, float), np.asarray(y, float), atol=1e-6))
    except (TypeError, ValueError):
        return x == y


def run(quick: bool = False) -> list[dict]:
    """Rows for the runner (see bench/run.py)."""
    repeats = 3 if quick else 7
    rows: list[dict] = []
    for n in DIMS:
        A, b = problem(n)
        m = A.shape[0]
        queries = _queries(n)
        vertex_ok = n < (VERTEX_SKIP_QUICK_FROM if quick else VERTEX_SKIP_FROM)
        canon = None
        t_conv = None
        if vertex_ok:
            t0 = time.perf_counter()
            canon = conversion.canonical_from_halfspaces(A, b, np.zeros((0, n)), np.zeros(0),
                                                         TOL)
            t_conv = time.perf_counter() - t0
        total = 0.0
        for name, q in queries.items():
            case = f"{name}, n={n} ({m} rows)"
            med, p95, ans = time_call(lambda q=q: q(P_.from_hrep(A, b)), repeats)
            total += med
            if canon is not None and t_conv is not None:
                c = canon
                med_v, p95_v, ans_v = time_call(
                    lambda q=q, c=c: q(P_._from_parts(n, canon=c)), repeats)
                ok = _agree(ans, ans_v)
                rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                                 ok=ok, note=f"LP route; {t_conv + med_v:.3g} s by the "
                                 "vertex route"))
                rows.append(dict(case=case, library="robustsets[vertex route]",
                                 median_s=t_conv + med_v, p95_s=t_conv + p95_v, ok=ok,
                                 note=f"conversion {t_conv:.3g} s (one run) + query"))
            else:
                rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                                 ok=True, note="LP route; vertex route not run"))
                why = (f"skipped in --quick from n={VERTEX_SKIP_QUICK_FROM}"
                       if n < VERTEX_SKIP_FROM else f"skipped: vertex route > 60 s at n={n}")
                rows.append(dict(case=case, library="robustsets[vertex route]",
                                 median_s=None, p95_s=None, ok=False, note=why))
        # the LP route of the minimal H-rep, whatever the rule picks
        case = f"minimal H-rep by LPs only, n={n} ({m} rows)"
        med, p95, k = time_call(
            lambda: hrep.minimal_hrep(P_.from_hrep(A, b)._reduction(), TOL)[0].shape[0],
            repeats)
        rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                         ok=True, note=f"{k} facets of {m} rows"))
        rows.append(dict(case=f"all queries, n={n} ({m} rows)", library="robustsets",
                         median_s=total, p95_s=None, ok=n < 20 or total < 1.0,
                         note="sum of the LP-route medians above (target < 1 s at n=20)"))
        rows.extend(_direction_rows(n, A, b, repeats))
    return rows


def _direction_rows(n: int, A: np.ndarray, b: np.ndarray, repeats: int) -> list[dict]:
    """``support`` of k directions: batched LPs against one LP per direction."""
    rows: list[dict] = []
    m = A.shape[0]
    for k in DIRECTIONS:
        D = np.random.default_rng(10 * n + k).standard_normal((k, n))
        case = f"support, {k} directions, n={n} ({m} rows)"

        def batched(D=D):
            P = P_.from_hrep(A, b)
            return P.support(D), P._solver()

        def sequential(D=D):
            P = P_.from_hrep(A, b)
            lp = P._solver()
            if P.is_empty:  # as support does first
                return np.full(D.shape[0], -np.inf), lp
            return np.array([lp.maximize(d).value for d in D]), lp

        med, p95, (h, lp) = time_call(batched, repeats)
        med_s, p95_s, (h_s, lp_s) = time_call(sequential, repeats)
        ok = _agree(h, h_s)
        rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95, ok=ok,
                         note=f"batched LPs: {lp.fast_solves} dense, {lp.highs_solves} HiGHS"))
        rows.append(dict(case=case, library="robustsets[sequential LPs]", median_s=med_s,
                         p95_s=p95_s, ok=ok, note=f"one LP per direction: {lp_s.fast_solves}"
                         f" dense, {lp_s.highs_solves} HiGHS"))
    return rows


if __name__ == "__main__":
    for row in run(quick=True):
        print(row)
