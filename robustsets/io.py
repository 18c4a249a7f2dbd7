"""JSON-ready dictionaries and files for :class:`~robustsets.polytope.Polytope` (and the
dispatch to the dictionaries of :class:`~robustsets.zonotope.Zonotope` and
:class:`~robustsets.projected.ProjectedPolytope`, whose ``lifted`` field is a Polytope
dictionary of this schema).

Schema (version 1)
------------------
::

    {"type": "Polytope", "schema_version": 1, "dim": n, "empty": false,
     "hrep": {"A": [[...]], "b": [...], "Aeq": [[...]], "beq": [...]},   # optional
     "vrep": {"points": [[...]], "rays": [[...]]}}                      # optional

At least one of ``hrep`` / ``vrep`` is present for a non-empty set.  ``to_dict`` stores
what the set already knows without converting: the stored H-data, and the stored points
or the canonical vertices and rays.  Floats are stored as Python floats, and
:func:`save` writes them with ``json`` (shortest repr, round-trip exact), so
``load(save(P))`` reproduces every number bit for bit.

Errors: a malformed dictionary or file raises
:class:`~robustsets.errors.FileFormatError` naming the offending field (and the file).
"""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import FileFormatError
from .polytope import Polytope

if TYPE_CHECKING:
    from .projected import ProjectedPolytope
    from .zonotope import Zonotope

__all__ = ["SCHEMA_VERSION", "to_dict", "from_dict", "polytope_from_dict",
           "projected_from_dict", "zonotope_from_dict", "save", "load"]

SCHEMA_VERSION = 1


def _rows(M: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(M, dtype=float)]


def to_dict(P: Polytope) -> dict:
    """JSON-ready dictionary of P (schema in the module docstring).

    Parameters
    ----------
    P : Polytope
        The set.

    Returns
    -------
    dict
        The representations already at hand (no conversion is triggered).

    Raises
    ------
    FileFormatError
        When P is not a set.

    Notes
    -----
    O(size of the data).
    """
    from .projected import ProjectedPolytope
    from .zonotope import Zonotope
    if isinstance(P, (Zonotope, ProjectedPolytope)):
        return P.to_dict()
    if not isinstance(P, Polytope):
        raise FileFormatError(f"to_dict: expected a Polytope; got {type(P).__name__}")
    d: dict[str, Any] = {"type": "Polytope", "schema_version": SCHEMA_VERSION, "dim": P.dim}
    if P._canon is not None and P._canon.empty or (
            P._vraw is not None and P._vraw.shape[0] == 0):
        d["empty"] = True
        return d
    d["empty"] = False
    if P._hraw is not None:
        A, b, Aeq, beq = P._hraw
        d["hrep"] = {"A": _rows(A), "b": [float(x) for x in b], "Aeq": _rows(Aeq),
                     "beq": [float(x) for x in beq]}
    if P._vraw is not None:
        d["vrep"] = {"points": _rows(P._vraw), "rays": []}
    elif P._canon is not None:
        c = P._canon
        d["vrep"] = {"points": _rows(c.V), "rays": _rows(c.R)}
        if "hrep" not in d:
            d["hrep"] = {"A": _rows(c.A), "b": [float(x) for x in c.b], "Aeq": _rows(c.E),
                         "beq": [float(x) for x in c.e]}
    return d


def _field(d: dict, key: str, where: str) -> Any:
    if key not in d:
        raise FileFormatError(f"{where}missing field '{key}'")
    return d[key]


def _matrix(value: Any, name: str, cols: int, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise FileFormatError(f"{where}field '{name}' must be a list of rows")
    if len(value) == 0:
        return np.zeros((0, cols))
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}field '{name}' must hold numbers in rows of equal "
                              "length") from None
    if M.ndim != 2 or M.shape[1] != cols:
        raise FileFormatError(f"{where}field '{name}' must have shape (k, {cols}); "
                              f"got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise FileFormatError(f"{where}field '{name}' contains NaN or inf")
    return M


def _vector(value: Any, name: str, size: int, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise FileFormatError(f"{where}field '{name}' must be a list of numbers")
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}field '{name}' must hold numbers") from None
    if v.size != size or len(value) != size:
        raise FileFormatError(f"{where}field '{name}' must have length {size}; got {v.size}")
    if not np.all(np.isfinite(v)):
        raise FileFormatError(f"{where}field '{name}' contains NaN or inf")
    return v


def from_dict(d: Any, *, _where: str = "") -> Polytope | Zonotope | ProjectedPolytope:
    """Inverse of :func:`to_dict`: the set a dictionary describes, by its ``type`` field.

    Parameters
    ----------
    d : dict
        The dictionary: ``"type"`` is ``"Polytope"`` (the schema above), ``"Zonotope"``
        (:meth:`Zonotope.to_dict`) or ``"ProjectedPolytope"``
        (:meth:`ProjectedPolytope.to_dict`).
    _where : str, optional
        Prefix of error messages (the file name).

    Returns
    -------
    Polytope, Zonotope or ProjectedPolytope
        The set (:meth:`Polytope.from_dict` accepts Polytope dictionaries only).

    Raises
    ------
    FileFormatError
        Naming the malformed field.

    Notes
    -----
    H-data is preferred when both are stored (no conversion at load); the stored points
    are attached as well when there are no rays, so vertex-based queries stay cheap.
    O(size of the data).
    """
    kind = d.get("type") if isinstance(d, dict) else None
    if kind == "Zonotope":
        return zonotope_from_dict(d, _where)
    if kind == "ProjectedPolytope":
        return projected_from_dict(d, _where)
    return polytope_from_dict(d, _where)


def polytope_from_dict(d: Any, where: str = "") -> Polytope:
    """Read a Polytope dictionary (schema in the module docstring).

    Parameters
    ----------
    d : dict
        ``{"type": "Polytope", "schema_version": 1, "dim": n, ...}``.
    where : str
        Prefix of error messages (e.g. the file name).

    Returns
    -------
    Polytope
        The set, with the stored representations attached (no conversion).

    Raises
    ------
    FileFormatError
        Naming the malformed field (a dictionary of another set type included).
    """
    if not isinstance(d, dict):
        raise FileFormatError(f"{where}expected a JSON object (dict); got {type(d).__name__}")
    if _field(d, "type", where) != "Polytope":
        raise FileFormatError(f"{where}field 'type' must be 'Polytope'; got {d['type']!r}")
    version = _field(d, "schema_version", where)
    if version != SCHEMA_VERSION:
        raise FileFormatError(f"{where}field 'schema_version' is {version!r}; this version "
                              f"of robustsets reads schema {SCHEMA_VERSION}")
    n = _field(d, "dim", where)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise FileFormatError(f"{where}field 'dim' must be a positive integer; got {n!r}")
    empty = d.get("empty", False)
    if not isinstance(empty, bool):
        raise FileFormatError(f"{where}field 'empty' must be true or false")
    if empty:
        return Polytope.empty(n)
    H = d.get("hrep")
    V = d.get("vrep")
    if H is None and V is None:
        raise FileFormatError(f"{where}field 'hrep' or 'vrep' is required for a non-empty set")
    hraw = points = rays = None
    if H is not None:
        if not isinstance(H, dict):
            raise FileFormatError(f"{where}field 'hrep' must be an object")
        A = _matrix(_field(H, "A", where + "hrep: "), "hrep.A", n, where)
        b = _vector(_field(H, "b", where + "hrep: "), "hrep.b", A.shape[0], where)
        Aeq = _matrix(H.get("Aeq", []), "hrep.Aeq", n, where)
        beq = _vector(H.get("beq", []), "hrep.beq", Aeq.shape[0], where)
        hraw = (A, b, Aeq, beq)
    if V is not None:
        if not isinstance(V, dict):
            raise FileFormatError(f"{where}field 'vrep' must be an object")
        points = _matrix(_field(V, "points", where + "vrep: "), "vrep.points", n, where)
        rays = _matrix(V.get("rays", []), "vrep.rays", n, where)
    if hraw is not None:
        keep_points = points is not None and rays is not None and rays.shape[0] == 0 \
            and points.size
        return Polytope._from_parts(n, hraw=hraw, vraw=points if keep_points else None)
    if rays is not None and rays.shape[0]:
        from .generators import from_generators
        return from_generators(points, rays)
    return Polytope.from_vrep(points)


def zonotope_from_dict(d: Any, where: str = "") -> Zonotope:
    """Read a Zonotope dictionary (:meth:`~robustsets.zonotope.Zonotope.to_dict`).

    Parameters
    ----------
    d : dict
        The dictionary.
    where : str
        Prefix of error messages (e.g. the file name).

    Returns
    -------
    Zonotope
        The stored set.

    Raises
    ------
    FileFormatError
        A field is missing or malformed.
    """
    from .zonotope import SCHEMA_VERSION as ZONO_VERSION
    from .zonotope import Zonotope

    if not isinstance(d, dict):
        raise FileFormatError(f"{where}expected a JSON object (dict); got {type(d).__name__}")
    for key in ("type", "schema_version", "dim", "center", "generators"):
        if key not in d:
            raise FileFormatError(f"{where}missing field '{key}'")
    if d["type"] != "Zonotope":
        raise FileFormatError(f"{where}field 'type' must be 'Zonotope'; got {d['type']!r}")
    if d["schema_version"] != ZONO_VERSION:
        raise FileFormatError(f"{where}field 'schema_version' is {d['schema_version']!r}; "
                              f"this version of robustsets reads schema {ZONO_VERSION}")
    n = d["dim"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise FileFormatError(f"{where}field 'dim' must be a positive integer; got {n!r}")
    try:
        c = np.array(d["center"], dtype=float)
        G = np.array(d["generators"], dtype=float)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}fields 'center' and 'generators' must hold numbers "
                              "(generators as rows of equal length)") from None
    if c.shape != (n,):
        raise FileFormatError(f"{where}field 'center' must have length {n}; got shape {c.shape}")
    if G.size == 0:
        G = np.zeros((n, 0))
    if G.ndim != 2 or G.shape[0] != n:
        raise FileFormatError(f"{where}field 'generators' must be {n} rows of p numbers; "
                              f"got shape {G.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(G))):
        raise FileFormatError(f"{where}fields 'center'/'generators' contain NaN or inf")
    return Zonotope(c, G)


def projected_from_dict(d: Any, where: str = "") -> ProjectedPolytope:
    """Read the dictionary of :meth:`ProjectedPolytope.to_dict` (``where`` prefixes messages).

    Parameters
    ----------
    d : dict
        ``{"type": "ProjectedPolytope", "schema_version": 1, "dim": n, "keep": [...],
        "lifted": {Polytope dictionary}}``.
    where : str
        Prefix of error messages (e.g. the file name).

    Returns
    -------
    ProjectedPolytope
        The stored set (its lifted polyhedron read by :func:`from_dict`).

    Raises
    ------
    FileFormatError
        A field is missing or malformed (the message names it).
    """
    from .errors import RobustSetsError
    from .projected import SCHEMA_VERSION as PROJ_VERSION
    from .projected import ProjectedPolytope
    if not isinstance(d, dict):
        raise FileFormatError(f"{where}expected a JSON object (dict); got {type(d).__name__}")
    if _field(d, "type", where) != "ProjectedPolytope":
        raise FileFormatError(f"{where}field 'type' must be 'ProjectedPolytope'; "
                              f"got {d['type']!r}")
    version = _field(d, "schema_version", where)
    if version != PROJ_VERSION:
        raise FileFormatError(f"{where}field 'schema_version' is {version!r}; this version "
                              f"of robustsets reads schema {PROJ_VERSION}")
    n = _field(d, "dim", where)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise FileFormatError(f"{where}field 'dim' must be a positive integer; got {n!r}")
    keep = _field(d, "keep", where)
    if not isinstance(keep, list) or len(keep) != n or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in keep):
        raise FileFormatError(f"{where}field 'keep' must be a list of {n} integers")
    L = polytope_from_dict(_field(d, "lifted", where), where + "lifted: ")
    try:
        return ProjectedPolytope(L, keep)
    except RobustSetsError as exc:
        raise FileFormatError(f"{where}field 'keep': {exc}") from None


def save(P: Polytope, path: str | os.PathLike) -> None:
    """Write ``to_dict(P)`` as JSON to ``path`` (floats round-trip exactly).

    Parameters
    ----------
    P : Polytope
        The set.
    path : str or os.PathLike
        The file written.
    """
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(to_dict(P), fh)


def load(path: str | os.PathLike) -> Polytope | Zonotope | ProjectedPolytope:
    """Read a set written by :func:`save` (a Polytope, a Zonotope or a ProjectedPolytope,
    by its ``type``).

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    Polytope, Zonotope or ProjectedPolytope
        The set.

    Raises
    ------
    FileFormatError
        Naming the field and the file.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{os.fspath(path)}: not valid JSON ({exc})") from None
    return from_dict(data, _where=f"{os.fspath(path)}: ")
