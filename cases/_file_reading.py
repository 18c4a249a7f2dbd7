"""Reading the JSON of problem and set files: values checked field by field, sets built.

:func:`read_json` (a file, with ``NaN``/``Infinity`` kept so that the field can be
named), the field reader ``_Reader`` (finite numbers and arrays, the symbolic
dimensions ``n``, ``m``, ... bound by the first field that fixes them, and messages
``"<file>: field '<name>': ..."``), the set descriptions of a problem file
(:func:`parse_set`: ``box``, ``hrep``, ``vrep``, ``zonotope``, ``file`` or a ``to_dict``
dictionary) and set files (:func:`load_set_file`).  They return the set types
``cases.problems.AnySet`` names.

Separate from :mod:`cases.problems` (the problem-file schema: the top-level keys, the
kinds and versions, :class:`~cases.problems.Problem` and its loader), which re-exports
the public names of this module: this module knows how one value is read and checked,
not which values a problem file holds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import robustsets as rs
from robustsets.errors import FileFormatError, RobustSetsError
from robustsets.io import from_dict as set_from_dict

from .problem_kinds import FieldSpec

if TYPE_CHECKING:
    from .problems import AnySet

__all__ = ["read_json", "parse_set", "load_set_file"]


def _reject_constant(name: str) -> float:
    # NaN/Infinity literals are not JSON; keep them so that the field can be named.
    return float(name.replace("Infinity", "inf"))


def read_json(path: Path | str) -> Any:
    """Read a JSON file.

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    object
        The decoded JSON value (``NaN``/``Infinity`` literals are kept as floats, so that
        the field holding them can be named).

    Raises
    ------
    FileFormatError
        One line naming the file: missing, a folder, not text, not valid JSON.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{p}: is a directory, expected a JSON file") from None
    except UnicodeDecodeError:
        raise FileFormatError(f"{p}: not a text file (expected JSON)") from None
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read ({exc.strerror})") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: "
                              f"{exc.msg})") from None


class _Reader:
    """Validates the fields of one file, producing messages that name file and field."""

    def __init__(self, path: Path):
        self.path = path
        self.dims: dict[str, int] = {}
        self.bound_by: dict[str, str] = {}

    def err(self, fieldname: str, message: str) -> FileFormatError:
        return FileFormatError(f"{self.path.name}: field '{fieldname}': {message}")

    # -- numbers
    def number(self, fieldname: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.err(fieldname, f"expected a number, got {_describe(value)}")
        if not math.isfinite(value):
            raise self.err(fieldname, f"must be finite, got {value}")
        return float(value)

    def integer(self, fieldname: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise self.err(fieldname, f"expected an integer, got {_describe(value)}")
        return int(value)

    def array(self, fieldname: str, value: Any, ndim: int) -> np.ndarray:
        """A finite float array with ``ndim`` dimensions (a scalar is promoted)."""
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] if ndim == 1 else [[value]]
        if not isinstance(value, list):
            raise self.err(fieldname, f"expected a {'list' if ndim == 1 else 'list of rows'}, "
                                      f"got {_describe(value)}")
        if ndim == 2:
            if value and not all(isinstance(r, list) for r in value):
                bad = next(i for i, r in enumerate(value) if not isinstance(r, list))
                raise self.err(fieldname, f"row {bad} is {_describe(value[bad])}, "
                                          "expected a list of numbers")
            lengths = {len(r) for r in value}
            if len(lengths) > 1:
                raise self.err(fieldname, f"rows have different lengths {sorted(lengths)}")
            flat = [x for r in value for x in r]
        else:
            flat = list(value)
        for x in flat:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self.err(fieldname, f"entries must be numbers, found {_describe(x)}")
        arr = np.array(value, dtype=float)
        if ndim == 2 and arr.ndim == 1:  # [] -> (0, 0)
            arr = arr.reshape(0, 0)
        if not np.all(np.isfinite(arr)):
            kind = "NaN" if np.any(np.isnan(arr)) else "an infinite value"
            raise self.err(fieldname, f"contains {kind}; every entry must be a finite number")
        return arr

    # -- symbolic dimensions
    def bind(self, fieldname: str, symbol: str, size: int, what: str) -> None:
        if "+" in symbol:
            parts = symbol.split("+")
            if all(s in self.dims for s in parts):
                expect = sum(self.dims[s] for s in parts)
                if size != expect:
                    src = " + ".join(f"{s} = {self.dims[s]}" for s in parts)
                    raise self.err(fieldname, f"{what} {size}, expected {symbol} ({src})")
            return
        if symbol in self.dims:
            if size != self.dims[symbol]:
                raise self.err(fieldname, f"{what} {size}, expected {symbol} = "
                                          f"{self.dims[symbol]} (from '{self.bound_by[symbol]}')")
        else:
            if size == 0:
                raise self.err(fieldname, f"{what} 0; dimensions must be at least 1")
            self.dims[symbol] = size
            self.bound_by[symbol] = fieldname

    def matrix(self, spec: FieldSpec, value: Any) -> np.ndarray:
        arr = self.array(spec.name, value, 2)
        r, c = spec.shape
        self.bind(spec.name, r, arr.shape[0], f"has {arr.shape[0]} rows (shape "
                                             f"{arr.shape[0]}x{arr.shape[1]}); rows =")
        self.bind(spec.name, c, arr.shape[1], f"has {arr.shape[1]} columns (shape "
                                             f"{arr.shape[0]}x{arr.shape[1]}); columns =")
        return arr

    def set(self, spec: FieldSpec, value: Any) -> AnySet:
        P = parse_set(value, where=spec.name, path=self.path)
        if not isinstance(P, rs.Polytope) and not (spec.zonotope and isinstance(P, rs.Zonotope)):
            takes = "a Polytope or a Zonotope" if spec.zonotope else "a Polytope (box, hrep, " \
                "vrep or a Polytope set file)"
            raise self.err(spec.name, f"is a {type(P).__name__}; this field takes {takes}")
        self.bind(spec.name, spec.shape[0], P.dim, "set has dimension")
        return P


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        short = value if len(value) <= 20 else value[:17] + "..."
        return f"the string {short!r}"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return f"a list of length {len(value)}"
    return repr(value)


_SET_FORMS = ("box", "hrep", "vrep", "zonotope", "file")


def parse_set(value: Any, *, where: str = "set", path: Path | str = "<data>") -> AnySet:
    """Build a set from a problem file's set description.

    Parameters
    ----------
    value
        One of the forms listed in the module docstring (``box``, ``hrep``, ``vrep``,
        ``zonotope``, ``file``) or a ``to_dict`` dictionary of a set.
    where
        The field name used in error messages (e.g. ``"W"``).
    path
        The problem file (for messages, and as the base of relative ``file`` paths).

    Returns
    -------
    Polytope, Zonotope or ProjectedPolytope
        A Polytope for ``box``, ``hrep`` and ``vrep``, a Zonotope for ``zonotope``;
        a ``file`` or a dictionary holds whichever type it names.

    Raises
    ------
    FileFormatError
        Naming ``path`` and ``where`` when the description is malformed.
    """
    p = Path(path)
    r = _Reader(p)
    if not isinstance(value, dict):
        raise r.err(where, f"expected a set object (one of {', '.join(_SET_FORMS)}), "
                           f"got {_describe(value)}")
    forms = [k for k in _SET_FORMS if k in value]
    if not forms or "type" in value or "schema_version" in value:  # a to_dict dictionary
        return _from_set_dict(value, where, p)
    if len(forms) > 1 or len(value) > 1:
        extra = sorted(set(value) - {forms[0]})
        raise r.err(where, f"a set has exactly one key ({', '.join(_SET_FORMS)}); found "
                           f"{', '.join([forms[0], *extra])}")
    form = forms[0]
    body = value[form]
    try:
        if form == "box":
            if not isinstance(body, dict):
                raise r.err(f"{where}.box", "expected {\"lower\": [...], \"upper\": [...]}, "
                                            f"got {_describe(body)}")
            for k in ("lower", "upper"):
                if k not in body:
                    raise r.err(f"{where}.box.{k}", "missing")
            unknown = sorted(set(body) - {"lower", "upper"})
            if unknown:
                raise r.err(f"{where}.box.{unknown[0]}", "unknown key (expected lower, upper)")
            lo = r.array(f"{where}.box.lower", body["lower"], 1)
            hi = r.array(f"{where}.box.upper", body["upper"], 1)
            if lo.shape != hi.shape:
                raise r.err(f"{where}.box", f"lower has length {lo.size} but upper has "
                                            f"length {hi.size}")
            if lo.size == 0:
                raise r.err(f"{where}.box", "lower and upper are empty")
            if np.any(lo > hi):
                i = int(np.argmax(lo > hi))
                raise r.err(f"{where}.box", f"lower[{i}] = {lo[i]:g} exceeds upper[{i}] = "
                                            f"{hi[i]:g}")
            return rs.Polytope.box(lo, hi)
        if form == "hrep":
            if not isinstance(body, dict):
                raise r.err(f"{where}.hrep", f"expected an object with A and b, got "
                                             f"{_describe(body)}")
            for k in ("A", "b"):
                if k not in body:
                    raise r.err(f"{where}.hrep.{k}", "missing")
            unknown = sorted(set(body) - {"A", "b", "Aeq", "beq"})
            if unknown:
                raise r.err(f"{where}.hrep.{unknown[0]}", "unknown key (expected A, b, Aeq, beq)")
            A = r.array(f"{where}.hrep.A", body["A"], 2)
            b = r.array(f"{where}.hrep.b", body["b"], 1)
            if A.shape[0] != b.size:
                raise r.err(f"{where}.hrep.b", f"has length {b.size} but A has {A.shape[0]} rows")
            if A.shape[1] == 0:
                raise r.err(f"{where}.hrep.A", "has no columns; the dimension must be >= 1")
            kw: dict[str, Any] = {}
            if ("Aeq" in body) != ("beq" in body):
                raise r.err(f"{where}.hrep", "'Aeq' and 'beq' go together")
            if "Aeq" in body:
                Aeq = r.array(f"{where}.hrep.Aeq", body["Aeq"], 2)
                beq = r.array(f"{where}.hrep.beq", body["beq"], 1)
                if Aeq.shape[0] and Aeq.shape[1] != A.shape[1]:
                    raise r.err(f"{where}.hrep.Aeq", f"has {Aeq.shape[1]} columns but A has "
                                                     f"{A.shape[1]}")
                if Aeq.shape[0] != beq.size:
                    raise r.err(f"{where}.hrep.beq", f"has length {beq.size} but Aeq has "
                                                     f"{Aeq.shape[0]} rows")
                kw = {"Aeq": Aeq.reshape(-1, A.shape[1]), "beq": beq}
            return rs.Polytope.from_hrep(A, b, **kw)
        if form == "zonotope":
            if not isinstance(body, dict):
                raise r.err(f"{where}.zonotope", "expected {\"center\": [...], \"generators\": "
                                                 f"[[...]]}}, got {_describe(body)}")
            for k in ("center", "generators"):
                if k not in body:
                    raise r.err(f"{where}.zonotope.{k}", "missing")
            unknown = sorted(set(body) - {"center", "generators"})
            if unknown:
                raise r.err(f"{where}.zonotope.{unknown[0]}",
                            "unknown key (expected center, generators)")
            c = r.array(f"{where}.zonotope.center", body["center"], 1)
            G = r.array(f"{where}.zonotope.generators", body["generators"], 2)
            if c.size == 0:
                raise r.err(f"{where}.zonotope.center", "is empty; the dimension must be >= 1")
            if G.size == 0:
                G = np.zeros((c.size, 0))
            if G.shape[0] != c.size:
                raise r.err(f"{where}.zonotope.generators",
                            f"has {G.shape[0]} rows but the center has length {c.size} "
                            "(one row per coordinate, one column per generator)")
            return rs.Zonotope(c, G)
        if form == "vrep":
            V = r.array(f"{where}.vrep", body, 2)
            if V.shape[0] == 0 or V.shape[1] == 0:
                raise r.err(f"{where}.vrep", "needs at least one point of dimension >= 1")
            return rs.Polytope.from_vrep(V)
        # file
        if not isinstance(body, str) or not body:
            raise r.err(f"{where}.file", f"expected a file name, got {_describe(body)}")
        target = Path(body)
        if not target.is_absolute():
            target = p.parent / target
        sets = load_set_file(target)
        if len(sets) != 1:
            raise r.err(f"{where}.file", f"{target.name} holds {len(sets)} sets; expected one")
        return sets[0]
    except FileFormatError:
        raise
    except RobustSetsError as exc:
        raise r.err(where, _first_line(exc)) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _from_set_dict(value: dict, where: str, path: Path) -> AnySet:
    """A ``to_dict`` dictionary of a set, with errors re-worded to name file and field."""
    try:
        return set_from_dict(value)
    except (ImportError, AttributeError):  # robustsets.io not available in this tree
        raise FileFormatError(f"{path.name}: field '{where}': set dictionaries need "
                              "robustsets.io, which is not available; use box/hrep/vrep"
                              ) from None
    except (RobustSetsError, KeyError, TypeError, ValueError) as exc:
        msg = _first_line(exc)
        if isinstance(exc, KeyError):
            msg = f"missing key {exc.args[0]!r}"
        raise FileFormatError(f"{path.name}: field '{where}': not a valid set description "
                              f"({msg}); expected one of {', '.join(_SET_FORMS)} or a set "
                              "dictionary written by to_dict") from None


def load_set_file(path: Path | str) -> list[AnySet]:
    """Read a set file (``to_dict`` JSON of sets, one set or a list of them).

    Parameters
    ----------
    path
        The JSON file.  It holds one set dictionary, a list of them, or an object with a
        ``"sets"`` list.

    Returns
    -------
    list of Polytope, Zonotope or ProjectedPolytope
        Each entry of the type its ``type`` field names (Polytope for the
        problem-file forms ``box``, ``hrep``, ``vrep``; Zonotope for ``zonotope``).

    Raises
    ------
    FileFormatError
        With a one-line message naming the file (and the offending entry).
    """
    p = Path(path)
    data = read_json(p)
    if isinstance(data, list):
        items = [(f"[{i}]", d) for i, d in enumerate(data)]
    elif isinstance(data, dict) and isinstance(data.get("sets"), list) and not _looks_like_set(
            data):
        items = [(f"sets[{i}]", d) for i, d in enumerate(data["sets"])]
    elif isinstance(data, dict):
        items = [("", data)]
    else:
        raise FileFormatError(f"{p}: expected a set object (or a list of sets), got "
                              f"{_describe(data)}")
    if not items:
        raise FileFormatError(f"{p}: holds no set")
    out = []
    for label, d in items:
        if not isinstance(d, dict):
            raise FileFormatError(f"{p}: entry {label}: expected a set object, got "
                                  f"{_describe(d)}")
        try:
            if any(k in d for k in _SET_FORMS) and len(d) == 1:
                out.append(parse_set(d, where=label or "set", path=p))
            else:
                out.append(set_from_dict(d))
        except FileFormatError as exc:
            msg = str(exc)
            if not msg.startswith((str(p), p.name)):
                msg = f"{p}: {msg}"
            raise FileFormatError(msg.splitlines()[0]) from None
        except (ImportError, AttributeError):
            raise FileFormatError(f"{p}: reading set files needs robustsets.io, which is "
                                  "not available") from None
        except (RobustSetsError, KeyError, TypeError, ValueError) as exc:
            msg = f"missing key {exc.args[0]!r}" if isinstance(exc, KeyError) else \
                _first_line(exc)
            at = f"entry {label}: " if label else ""
            raise FileFormatError(f"{p}: {at}not a valid set file ({msg})") from None
    return out


def _looks_like_set(d: dict) -> bool:
    return any(k in d for k in ("A", "b", "V", "vertices", "dim", "hrep", "vrep", "type",
                                "center", "generators"))
