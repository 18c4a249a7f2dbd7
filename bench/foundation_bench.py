"""Foundation benchmarks: vertex enumeration, facet enumeration, redundancy removal.

Random polytopes in 4-D and 6-D (seeded): the hull of random points for facet
enumeration, their H-representation (plus redundant rows) for vertex enumeration and
redundancy removal.  Peers: ``polytope`` (tulip-control) and ``pypoman`` where they
install, and plain cddlib (pycddlib) as the common engine of both.  Every result is
compared with robustsets' for equality (same vertex set / same facet count).

Vertex enumeration has a second robustsets row, ``robustsets[LP centre, triangulated
hull]``: the routes before issue 16 (the interior point by an LP, the dual hull by
Qhull's triangulated convex hull), forced on the same data, so that the routing rules
(:data:`robustsets.hrep.CENTER_CHORD_FRACTION`,
:data:`robustsets.conversion.HALFSPACE_ENGINE_MAX_DIM`) are measured against what they
replace in one run.
"""

from __future__ import annotations

import numpy as np

import robustsets as rs
from bench._timing import time_call
from robustsets import conversion, hrep
from robustsets.tolerance import DEFAULT as TOL


def _same_vertices(X: np.ndarray, Y: np.ndarray, tol: float = 1e-6) -> bool:
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    if X.shape != Y.shape:
        return False
    D = np.linalg.norm(X[:, None] - Y[None], axis=2)
    return bool(np.all(D.min(0) < tol) and np.all(D.min(1) < tol))


def _vertex_note(G: np.ndarray, V: np.ndarray) -> str:
    """Why a vertex list is not ok: empty when it matches ``V``."""
    if _same_vertices(G, V):
        return ""
    if len(G) != len(V):
        return f"{len(G)} points returned for {len(V)} vertices"
    return f"{len(G)} points, but not all at the {len(V)} vertices"


def _reference_route_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vertices by the routes before issue 16: LP centre, triangulated dual hull."""
    n = A.shape[1]
    z = (np.zeros((0, n)), np.zeros(0))
    saved = conversion.HALFSPACE_ENGINE_MAX_DIM
    conversion.HALFSPACE_ENGINE_MAX_DIM = 0
    try:
        red = hrep.reduce_halfspaces(A, b, *z, TOL, center="lp")
        return conversion.canonical_from_halfspaces(A, b, *z, TOL, reduction=red).V
    finally:
        conversion.HALFSPACE_ENGINE_MAX_DIM = saved


def _problems(quick: bool) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(2024)
    sizes = [(4, 40), (6, 40)] if not quick else [(4, 20)]
    return [(f"{n}-D hull of {k} points", rng.normal(size=(k, n))) for n, k in sizes]


def run(quick: bool = False) -> list[dict]:
    """Rows for the runner (see bench/run.py)."""
    repeats = 3 if quick else 7
    rows: list[dict] = []
    try:
        import polytope as tulip
    except Exception as exc:
        tulip = None
        tulip_note = f"not installed: {exc}"
    try:
        import pypoman
    except Exception as exc:
        pypoman = None
        pypoman_note = f"not installed: {exc}"
    import cdd

    for label, X in _problems(quick):
        ref = rs.Polytope.from_vrep(X)
        A, b, V = ref.A, ref.b, ref.vertices
        m = A.shape[0]
        # ---- vertex enumeration from H
        case = f"vertex enumeration, {label} ({m} facets)"
        med, p95, P = time_call(lambda: rs.Polytope.from_hrep(A, b).vertices, repeats)
        rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                         ok=_same_vertices(P, V), note=f"{len(V)} vertices"))
        med, p95, G = time_call(lambda: _reference_route_vertices(A, b), repeats)
        rows.append(dict(case=case, library="robustsets[LP centre, triangulated hull]",
                         median_s=med, p95_s=p95, ok=_same_vertices(G, V),
                         note="the routes before issue 16, same data"))

        def cdd_vertices():
            mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]),
                                        rep_type=cdd.RepType.INEQUALITY)
            g = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array)
            return g[:, 1:]
        med, p95, G = time_call(cdd_vertices, repeats)
        rows.append(dict(case=case, library="cddlib (pycddlib)", median_s=med, p95_s=p95,
                         ok=_same_vertices(G, V), note=_vertex_note(G, V)))
        if tulip is not None:
            med, p95, G = time_call(lambda: tulip.extreme(tulip.Polytope(A, b)), repeats)
            rows.append(dict(case=case, library="polytope (tulip)", median_s=med, p95_s=p95,
                             ok=_same_vertices(G, V), note=_vertex_note(G, V)))
        else:
            rows.append(dict(case=case, library="polytope (tulip)", median_s=None, p95_s=None,
                             ok=False, note=tulip_note))
        if pypoman is not None:
            med, p95, G = time_call(lambda: np.array(pypoman.compute_polytope_vertices(A, b)),
                                repeats)
            rows.append(dict(case=case, library="pypoman", median_s=med, p95_s=p95,
                             ok=_same_vertices(G, V), note=_vertex_note(G, V)))
        else:
            rows.append(dict(case=case, library="pypoman", median_s=None, p95_s=None,
                             ok=False, note=pypoman_note))
        # ---- facet enumeration from V
        case = f"facet enumeration, {label}"
        med, p95, H = time_call(lambda: rs.Polytope.from_vrep(X).A, repeats)
        rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                         ok=H.shape[0] == m, note=f"{m} facets"))
        if tulip is not None:
            med, p95, T = time_call(lambda: tulip.qhull(X), repeats)
            rows.append(dict(case=case, library="polytope (tulip)", median_s=med, p95_s=p95,
                             ok=T.A.shape[0] == m, note=f"{T.A.shape[0]} rows"))
        if pypoman is not None:
            med, p95, T = time_call(lambda: pypoman.compute_polytope_halfspaces(X), repeats)
            rows.append(dict(case=case, library="pypoman", median_s=med, p95_s=p95,
                             ok=T[0].shape[0] == m, note=f"{T[0].shape[0]} rows"))
        # ---- redundancy removal: the facets plus as many redundant rows
        rng = np.random.default_rng(7)
        Ar = np.vstack([A, A + 0.05 * rng.normal(size=A.shape)])
        br = np.r_[b, b + 0.5 + np.abs(A + 0.05 * rng.normal(size=A.shape)).sum(1)]
        Ar, br = Ar, br
        case = f"redundancy removal, {label} ({2 * m} rows)"
        med, p95, H = time_call(lambda: rs.Polytope.from_hrep(Ar, br).A, repeats)
        rows.append(dict(case=case, library="robustsets", median_s=med, p95_s=p95,
                         ok=H.shape[0] == m, note=f"{H.shape[0]} rows kept"))
        if tulip is not None:
            med, p95, T = time_call(lambda: tulip.reduce(tulip.Polytope(Ar, br)), repeats)
            rows.append(dict(case=case, library="polytope (tulip)", median_s=med, p95_s=p95,
                             ok=T.A.shape[0] == m, note=f"{T.A.shape[0]} rows kept"))

        def cdd_reduce():
            mat = cdd.matrix_from_array(np.hstack([br[:, None], -Ar]),
                                        rep_type=cdd.RepType.INEQUALITY)
            cdd.matrix_canonicalize(mat)
            return np.array(mat.array)
        med, p95, T = time_call(cdd_reduce, repeats)
        rows.append(dict(case=case, library="cddlib (pycddlib)", median_s=med, p95_s=p95,
                         ok=T.shape[0] == m, note=f"{T.shape[0]} rows kept"))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
