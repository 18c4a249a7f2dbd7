"""Problem files of the command line: schema, loader and validator.

A *problem file* is a JSON object that states one set computation of the toolbox — the
system matrices and the sets — so that ``robustsets mrpi|maxrpi|mria|roa FILE`` can run
it.  Example (``docs/examples/mrpi.json``)::

    {
      "problem": "mrpi",
      "version": 1,
      "title": "LQR loop of a double integrator",
      "A": [[0.72, 0.86], [-0.29, 0.58]],
      "W": {"box": {"lower": [-0.1, -0.1], "upper": [0.1, 0.1]}},
      "epsilon": 1e-3
    }

Top-level keys
--------------
problem (required)
    Which computation the file describes: one of :data:`PROBLEM_KINDS`
    (``"mrpi"``, ``"maxrpi"``, ``"mria"``, ``"roa"``, ``"verify"``, ``"nstep"``,
    ``"template"``).  The command that reads the file
    must match.
version (optional, default 1)
    Schema version; this reader knows :data:`SCHEMA_VERSION`.
title, description (optional)
    Free text, printed by the command line.
options (optional)
    An object of extra keyword arguments for the library function (iteration caps and
    the like); each key must be a keyword of that function.
plot_dims (optional)
    Coordinates drawn in the PNG, by number (``[1, 2]`` draws x1 and x2, as the axes are
    labelled), at most three; default the first ``min(n, 2)`` (``min(n, 3)`` for
    ``n = 3``).
*fields*
    The matrices, numbers and sets of the problem kind, see :data:`PROBLEM_KINDS`.

Matrices are nested lists (rows), a bare number is a 1x1 matrix; every entry must be a
finite number.  A *set* is an object with exactly one of the keys

* ``"box"``: ``{"lower": [...], "upper": [...]}`` — the box ``{x : lower <= x <= upper}``,
* ``"hrep"``: ``{"A": [[...]], "b": [...]}`` with optional ``"Aeq"``, ``"beq"`` —
  ``{x : A x <= b, Aeq x = beq}``,
* ``"vrep"``: ``[[...], ...]`` — the convex hull of the listed points (rows),
* ``"zonotope"``: ``{"center": [...], "generators": [[...], ...]}`` — the zonotope
  ``{c + G ξ : ||ξ||_inf <= 1}``, G as n rows of p numbers (columns are generators),
  only in fields that take one (marked in :data:`PROBLEM_KINDS`),
* ``"file"``: ``"path.json"`` — a set file written by :func:`robustsets.save` /
  ``to_dict`` of a Polytope, a Zonotope or a ProjectedPolytope (relative paths are
  taken from the problem file's folder),

or a set dictionary exactly as ``to_dict`` writes it.  A field that needs a Polytope
refuses the other set types, naming the field.

Errors
------
Every defect raises :class:`robustsets.errors.FileFormatError` with a one-line message
that names the file and the field, e.g.
``"mrpi.json: field 'W': set has dimension 3, expected n = 2 (the size of 'A')"``.

This module holds the schema (:class:`Problem`, :func:`parse_problem`,
:func:`load_problem`); the reading of single values, set descriptions and set files
(:func:`read_json`, :func:`parse_set`, :func:`load_set_file`) is defined in
``cases/_file_reading.py`` and re-exported here.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import robustsets as rs
from robustsets.errors import FileFormatError

from ._file_reading import _describe, _Reader, load_set_file, parse_set, read_json
from .problem_kinds import PROBLEM_KINDS, FieldSpec, ProblemKind, schema_markdown

__all__ = [
    "SCHEMA_VERSION", "FieldSpec", "ProblemKind", "PROBLEM_KINDS", "Problem",
    "load_problem", "parse_problem", "parse_set", "load_set_file", "read_json",
    "schema_markdown", "AnySet",
]

#: the set types a set description or a set file can hold
AnySet = rs.Polytope | rs.Zonotope | rs.ProjectedPolytope

#: the problem-file schema version this reader understands
SCHEMA_VERSION = 1

_TOP_KEYS = {"problem", "version", "title", "description", "options", "plot_dims"}


@dataclass
class Problem:
    """A validated problem file.

    Attributes
    ----------
    kind
        The problem kind (a key of :data:`PROBLEM_KINDS`).
    path
        The file it was read from.
    values
        Field name -> value: float ``numpy`` arrays for matrices, :class:`Polytope` for
        sets (or :class:`Zonotope` in the fields that take one), ``float``/``int`` for
        numbers, ``None`` for an absent optional field.
    options
        Extra keyword arguments for the library call (JSON values).
    dims
        The bound dimension symbols, e.g. ``{"n": 2, "m": 1}``.
    title, description
        Free text from the file ("" when absent).
    plot_dims
        Coordinate numbers to draw (1 for x1), or ``None`` for the command's default.
    """

    kind: str
    path: Path
    values: dict[str, Any]
    options: dict[str, Any] = field(default_factory=dict)
    dims: dict[str, int] = field(default_factory=dict)
    title: str = ""
    description: str = ""
    plot_dims: list[int] | None = None


# ----------------------------------------------------------------------------- problems

def load_problem(path: Path | str, expect: str | None = None) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    path
        The JSON problem file (schema in the module docstring).
    expect
        The problem kind the caller runs (e.g. ``"mrpi"``); a file of another kind is
        an error that says which command to use.

    Returns
    -------
    Problem

    Raises
    ------
    FileFormatError
        One line naming the file and the field.
    """
    p = Path(path)
    return parse_problem(read_json(p), p, expect=expect)


def parse_problem(data: Any, path: Path | str = "<data>", expect: str | None = None) -> Problem:
    """Validate the decoded JSON ``data`` of a problem file (see :func:`load_problem`).

    Parameters
    ----------
    data
        The decoded JSON value.
    path
        The file it came from (named in the messages; a ``set`` of the ``file`` form is
        read relative to its folder).
    expect
        The problem kind the caller runs, or None for any.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    FileFormatError
        One line naming the file and the field.
    """
    p = Path(path)
    r = _Reader(p)
    if not isinstance(data, dict):
        raise FileFormatError(f"{p.name}: expected a JSON object at the top level, got "
                              f"{_describe(data)}")
    if "problem" not in data:
        raise r.err("problem", "missing; say which computation this is: one of "
                               + ", ".join(PROBLEM_KINDS))
    kind = data["problem"]
    if not isinstance(kind, str) or kind not in PROBLEM_KINDS:
        raise r.err("problem", f"unknown problem {kind!r}; expected one of "
                               + ", ".join(PROBLEM_KINDS))
    if expect is not None and kind != expect:
        raise r.err("problem", f"this file describes a {kind!r} problem; run "
                               f"'robustsets {kind} {shlex.quote(str(p))}' (or change the "
                               "field)")
    version = data.get("version", SCHEMA_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise r.err("version", f"expected a positive integer, got {_describe(version)}")
    if version > SCHEMA_VERSION:
        raise r.err("version", f"schema version {version} is newer than this reader "
                               f"({SCHEMA_VERSION}); upgrade robustsets")
    spec = PROBLEM_KINDS[kind]
    known = _TOP_KEYS | {f.name for f in spec.fields}
    unknown = sorted(set(data) - known)
    if unknown:
        raise r.err(unknown[0], f"unknown field for a {kind!r} problem; known fields: "
                                + ", ".join(f.name for f in spec.fields))
    for key in ("title", "description"):
        if key in data and not isinstance(data[key], str):
            raise r.err(key, f"expected a string, got {_describe(data[key])}")
    options = data.get("options", {})
    if not isinstance(options, dict):
        raise r.err("options", f"expected an object of keyword arguments, got "
                               f"{_describe(options)}")
    values: dict[str, Any] = {}
    for f in spec.fields:
        if f.name not in data or data[f.name] is None:
            if f.required:
                raise r.err(f.name, f"missing ({f.doc})")
            values[f.name] = f.default
            continue
        v = data[f.name]
        if f.kind == "matrix":
            values[f.name] = r.matrix(f, v)
        elif f.kind == "set":
            values[f.name] = r.set(f, v)
        elif f.kind == "float":
            x = r.number(f.name, v)
            if f.positive and x <= 0:
                raise r.err(f.name, f"must be positive, got {x:g}")
            values[f.name] = x
        elif f.kind == "int":
            k = r.integer(f.name, v)
            if f.positive and k < 1:
                raise r.err(f.name, f"must be at least 1, got {k}")
            values[f.name] = k
        else:  # pragma: no cover - schema definition error
            raise AssertionError(f.kind)
    if spec.check is not None:
        spec.check(values, r.err)
    plot_dims = None
    if "plot_dims" in data:
        pd = data["plot_dims"]
        if (not isinstance(pd, list) or not 1 <= len(pd) <= 3
                or not all(isinstance(i, int) and not isinstance(i, bool) for i in pd)):
            raise r.err("plot_dims", "expected a list of 1 to 3 coordinate numbers "
                                     "(1 for x1)")
        if len(set(pd)) != len(pd) or min(pd) < 1:
            raise r.err("plot_dims", "coordinate numbers must be distinct and at least 1 "
                                     "(1 for x1)")
        plot_dims = list(pd)
    return Problem(kind=kind, path=p, values=values, options=dict(options), dims=dict(r.dims),
                   title=data.get("title", ""), description=data.get("description", ""),
                   plot_dims=plot_dims)
