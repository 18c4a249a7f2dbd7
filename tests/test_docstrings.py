"""Every public object of ``robustsets``, ``controllers`` and ``cases`` has a numpydoc docstring.

The rule (CONTRIBUTING.md, "Docstrings"): every public function, class and method has a
docstring with

* a summary line;
* a ``Parameters`` section naming every parameter besides ``self``/``cls`` and private
  ones with a leading underscore (``*args`` and ``**kwargs`` written with their stars);
  for a class, the constructor's parameters go in the class docstring or in
  ``__init__``'s;
* a ``Returns`` (or ``Yields``) section when it returns something: the return annotation
  is not ``None`` (without an annotation: a ``return`` with a value, or a ``yield``, in its
  body);
* for a dataclass (or a named tuple), every field in an ``Attributes`` or ``Parameters``
  section;
* no control character (TAB, backspace, form feed, ...): in a docstring that is not raw,
  ``\\tau`` or ``\\text`` written with one backslash becomes a TAB (use ``r\"\"\"``).

Public objects are those the API shows (one definition, :func:`is_public_name` and
:func:`is_public_module` below): a name without a leading underscore defined (not
imported) in a module whose dotted name has no component with a leading underscore; the
public methods and properties a public class inherits from a class defined in a private
module of the packages (``Polytope.support`` from ``robustsets._polytope_queries``); and
the names in a public module's ``__all__`` defined in a private module of the packages
(``robustsets.conversion.affine_hull`` from ``robustsets._canonical_form``).

Properties need only the summary.  The docstrings are read with numpydoc's own parser
(:class:`numpydoc.docscrape.NumpyDocString`).  The test collects every offender and fails
once, with the offenders grouped by file.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import functools
import importlib
import inspect
import os
import pkgutil
import textwrap
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

import pytest
from numpydoc.docscrape import NumpyDocString

os.environ.setdefault("MPLBACKEND", "Agg")

PACKAGES = ("robustsets", "controllers", "cases")
ROOT = Path(__file__).resolve().parent.parent

#: characters that only a lost backslash puts in a docstring (\t, \b, \f, \v, \a)
CONTROL_CHARACTERS = "\t\b\f\v\a"

#: return annotations (as written, possibly a string) that mean "returns nothing"
NO_RETURN = {"None", "NoReturn", "Never", "typing.NoReturn", "typing_extensions.Never"}


# ----------------------------------------------------------------------------- discovery
# What "public" means, in one place: a name is public when it has no leading underscore;
# a module is public when no component of its dotted name has one.  The checked objects
# are (a) every public function and class *defined* in a public module, with the public
# methods and properties defined in the class, (b) every public method or property a
# public class inherits from a class defined in a private module of the three packages
# (a mixin such as ``robustsets._polytope_queries.PolytopeQueries``), and (c) every name
# in a public module's ``__all__`` whose object is defined in a private module of the
# packages (a re-export such as ``robustsets.conversion.affine_hull``).
def is_public_name(name: str) -> bool:
    """A name is public when it has no leading underscore."""
    return not name.startswith("_")


def is_public_module(dotted: str) -> bool:
    """A module is public when no component of its dotted name is private."""
    return all(is_public_name(part) for part in dotted.split("."))


def in_packages(dotted: str | None) -> bool:
    """Whether the module ``dotted`` belongs to one of the three packages."""
    return bool(dotted) and str(dotted).split(".")[0] in PACKAGES


def is_private_package_module(dotted: str | None) -> bool:
    """A module of the three packages that is not public (``robustsets._canonical_form``)."""
    return in_packages(dotted) and not is_public_module(str(dotted))


def public_modules() -> list[ModuleType]:
    """Import and return every public module of the three packages (recursively)."""
    mods: list[ModuleType] = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        mods.append(pkg)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg_name + "."):
            if not is_public_module(info.name):
                continue
            mods.append(importlib.import_module(info.name))
    return mods


def _defined_in(obj: Any, module: ModuleType) -> bool:
    return getattr(obj, "__module__", None) == module.__name__


def _function(obj: Any) -> Callable[..., Any] | None:
    """The plain function behind ``obj`` (through ``functools`` wrappers), or None."""
    target = inspect.unwrap(obj) if callable(obj) else obj
    return target if inspect.isfunction(target) else None


def private_bases(cls: type) -> list[type]:
    """The classes of ``cls``'s MRO (itself excluded) defined in private package modules."""
    return [base for base in cls.__mro__[1:]
            if is_private_package_module(getattr(base, "__module__", None))]


def inherited_from_private(cls: type) -> Iterator[tuple[type, str, Any, str]]:
    """(base, name, object, kind) of the public members ``cls`` inherits from private bases.

    Only the member that attribute lookup on ``cls`` finds is yielded: a method that
    ``cls`` (or a class before the base in the MRO) overrides is not.
    """
    for base in private_bases(cls):
        for name, member, kind in class_members(base):
            owner = next(k for k in cls.__mro__ if name in vars(k))
            if owner is base:
                yield base, name, member, kind


def reexported_from_private(module: ModuleType) -> list[tuple[str, Any]]:
    """(name, object) of the names in ``module.__all__`` defined in private package modules."""
    out = []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        if (is_public_name(name) and (inspect.isclass(obj) or _function(obj) is not None)
                and is_private_package_module(getattr(obj, "__module__", None))):
            out.append((name, obj))
    return out


# ----------------------------------------------------------------------------- parsing
def parse(doc: str | None) -> NumpyDocString | str:
    """numpydoc's reading of ``doc``, or a string saying why it cannot be read."""
    if not doc or not doc.strip():
        return "no docstring"
    found = sorted({repr(c) for c in doc if c in CONTROL_CHARACTERS})
    if found:
        return (f"the docstring holds the control character(s) {', '.join(found)}: a "
                "backslash escape in a docstring that is not raw (write r\"\"\")")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return NumpyDocString(textwrap.dedent(doc))
        except Exception as exc:  # numpydoc raises ValueError/ParseError on bad layout
            return f"numpydoc cannot parse the docstring ({exc})"


def documented_names(parsed: NumpyDocString, *sections: str) -> set[str]:
    """Names listed in the given numpydoc sections (``"a, b : float"`` lists two)."""
    names: set[str] = set()
    for section in sections:
        for item in parsed[section]:
            for name in item.name.split(","):
                name = name.strip().replace("\\", "")
                if name:
                    names.add(name)
    return names


def _param_names(sig: inspect.Signature, drop_first: bool) -> list[str]:
    params = list(sig.parameters.values())
    if drop_first and params:
        params = params[1:]
    out = []
    for p in params:
        if not is_public_name(p.name):
            continue  # a private keyword (internal use) is not part of the documented API
        if p.kind is inspect.Parameter.VAR_POSITIONAL:
            out.append("*" + p.name)
        elif p.kind is inspect.Parameter.VAR_KEYWORD:
            out.append("**" + p.name)
        else:
            out.append(p.name)
    return out


def _annotation_text(annotation: Any) -> str | None:
    if annotation is inspect.Signature.empty:
        return None
    if annotation is None or annotation is type(None):
        return "None"
    if isinstance(annotation, str):
        return annotation.strip()
    return getattr(annotation, "__name__", repr(annotation))


def _body_returns_value(func: Callable[..., Any]) -> bool:
    """True when ``func``'s own body has ``return <value>`` or a ``yield``."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError, SyntaxError):
        return False
    top = tree.body[0]
    pending: list[ast.AST] = list(ast.iter_child_nodes(top))
    while pending:
        node = pending.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue  # nested scopes return for themselves
        if isinstance(node, ast.Return) and node.value is not None:
            if not (isinstance(node.value, ast.Constant) and node.value.value is None):
                return True
        if isinstance(node, (ast.Yield, ast.YieldFrom)):
            return True
        pending.extend(ast.iter_child_nodes(node))
    return False


def returns_something(func: Callable[..., Any]) -> bool:
    """Whether ``func`` returns a value (by its annotation, else by its body)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return False
    text = _annotation_text(sig.return_annotation)
    if text is None:
        return _body_returns_value(func)
    return text not in NO_RETURN


# ----------------------------------------------------------------------------- checks
def check_function(func: Callable[..., Any], *, is_method: bool) -> list[str]:
    """Problems of one function's (or method's) docstring; empty when it follows the rule."""
    parsed = parse(func.__doc__)
    if isinstance(parsed, str):
        return [parsed]
    problems = []
    if not parsed["Summary"]:
        problems.append("no summary line")
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return problems
    drop_first = is_method and bool(sig.parameters) and next(iter(sig.parameters)) in (
        "self", "cls")
    params = _param_names(sig, drop_first)
    listed = documented_names(parsed, "Parameters", "Other Parameters")
    missing = [p for p in params if p not in listed]
    if missing and not parsed["Parameters"]:
        problems.append("no Parameters section")
    elif missing:
        problems.append("Parameters does not list " + ", ".join(missing))
    if (func.__name__ != "__init__" and returns_something(func)
            and not (parsed["Returns"] or parsed["Yields"])):
        problems.append("no Returns section")
    return problems


def _record_fields(cls: type) -> list[str]:
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return list(cls._fields)
    return []


def check_class(cls: type) -> list[str]:
    """Problems of a class docstring: summary, constructor parameters, record fields."""
    parsed = parse(cls.__doc__)
    if isinstance(parsed, str):
        return [parsed]
    problems = []
    if not parsed["Summary"]:
        problems.append("no summary line")
    if issubclass(cls, enum.Enum) or getattr(cls, "_is_protocol", False):
        return problems  # members, not constructor arguments; a Protocol has no instances
    fields = _record_fields(cls)
    listed = documented_names(parsed, "Parameters", "Other Parameters", "Attributes")
    init = cls.__dict__.get("__init__")
    if init is not None and _function(init) is not None:
        init_parsed = parse(init.__doc__)
        if not isinstance(init_parsed, str):
            listed |= documented_names(init_parsed, "Parameters", "Other Parameters")
        try:
            ctor = _param_names(inspect.signature(init), drop_first=True)
        except (TypeError, ValueError):
            ctor = []
    elif fields:  # a named tuple: the constructor is its fields
        ctor = []
    else:
        ctor = []  # constructor inherited: documented where it is defined
    required = list(dict.fromkeys(ctor + fields))
    missing = [p for p in required if p not in listed]
    if missing:
        what = "fields" if fields else "constructor parameters"
        problems.append(f"Parameters/Attributes do not list the {what} " + ", ".join(missing))
    return problems


def class_members(cls: type) -> Iterator[tuple[str, Any, str]]:
    """(name, object, kind) of the public methods and properties defined in ``cls``."""
    for name, member in vars(cls).items():
        if not is_public_name(name):
            continue
        if isinstance(member, (property, functools.cached_property)):
            yield name, member, "property"
        elif isinstance(member, staticmethod):
            yield name, member.__func__, "static"
        elif isinstance(member, classmethod):
            yield name, member.__func__, "method"
        elif _function(member) is not None:
            yield name, member, "method"


def check_member(member: Any, kind: str) -> list[str]:
    """Problems of one class member of the given kind (see :func:`class_members`)."""
    if kind == "property":
        func = member.fget if isinstance(member, property) else member.func
        parsed = parse(getattr(func, "__doc__", None))
        if isinstance(parsed, str):
            return [parsed]
        return [] if parsed["Summary"] else ["no summary line"]
    return check_function(member, is_method=(kind == "method"))


def check_object(name: str, obj: Any) -> list[str]:
    """Problems of a public class (with its own members) or function, prefixed by ``name``."""
    out: list[str] = []
    if inspect.isclass(obj):
        out += [f"{name}: {p}" for p in check_class(obj)]
        for mname, member, kind in class_members(obj):
            out += [f"{name}.{mname}: {p}" for p in check_member(member, kind)]
    elif _function(obj) is not None:
        out += [f"{name}: {p}" for p in check_function(obj, is_method=False)]
    return out


def offenders_of(module: ModuleType) -> list[str]:
    """Every public object defined in ``module`` whose docstring breaks the rule."""
    out: list[str] = []
    doc = module.__doc__ or ""
    if any(c in doc for c in CONTROL_CHARACTERS):
        out.append("module docstring: holds a control character (write r\"\"\")")
    for name, obj in sorted(vars(module).items()):
        if is_public_name(name) and _defined_in(obj, module):
            out += check_object(name, obj)
    return out


def offenders_through(module: ModuleType) -> list[tuple[str, str]]:
    """(defining module, problem) of what ``module`` exposes from private modules.

    The public members its public classes inherit from private bases, and the names of
    its ``__all__`` defined in private modules; each problem is named as the public API
    shows it (``Polytope.support``, ``robustsets.conversion.affine_hull``).
    """
    out: list[tuple[str, str]] = []
    for name, obj in sorted(vars(module).items()):
        if not (is_public_name(name) and inspect.isclass(obj) and _defined_in(obj, module)):
            continue
        for base, mname, member, kind in inherited_from_private(obj):
            where = f"{name}.{mname} (from {base.__qualname__})"
            out += [(base.__module__, f"{where}: {p}") for p in check_member(member, kind)]
    for name, obj in reexported_from_private(module):
        out += [(obj.__module__, p) for p in check_object(f"{module.__name__}.{name}", obj)]
    return out


def _relative_file(module: ModuleType) -> str:
    path = Path(getattr(module, "__file__", "") or module.__name__)
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def collect() -> dict[str, list[str]]:
    """Offenders of all public modules, keyed by the file that defines them.

    An object reached by two routes (a mixin inherited by two classes, a name re-exported
    twice) is reported once per name it is shown under.
    """
    by_file: dict[str, list[str]] = defaultdict(list)
    for module in public_modules():
        found = offenders_of(module)
        if found:
            by_file[_relative_file(module)] += found
        for defining, problem in offenders_through(module):
            path = _relative_file(importlib.import_module(defining))
            if problem not in by_file[path]:
                by_file[path].append(problem)
    return {path: items for path, items in by_file.items() if items}


# ----------------------------------------------------------------------------- the checker
# The checker itself, on small examples: each rule must be able to fail.
def _good(a: int, *rest: int, b: float = 1.0, **options: Any) -> float:
    """Add things.

    Parameters
    ----------
    a, b : numbers
        The terms.
    *rest : int
        More terms.
    **options
        Ignored.

    Returns
    -------
    float
    """
    return a + b + sum(rest)


def _no_returns(a: int) -> int:
    """Double ``a``.

    Parameters
    ----------
    a : int
    """
    return 2 * a


def _missing_param(a: int, b: int, _internal: int = 0) -> None:
    """Do nothing.

    Parameters
    ----------
    a : int
    """


def _unannotated_returns(a):
    """Half of ``a``.

    Parameters
    ----------
    a : float
    """
    return a / 2


def _unannotated_procedure(a):
    """Print nothing.

    Parameters
    ----------
    a : float
    """
    def inner() -> float:
        return a
    return None


@dataclasses.dataclass
class _Record:
    """A record.

    Attributes
    ----------
    x : float
        Documented.
    """

    x: float
    y: float = 0.0

    @property
    def twice(self) -> float:
        return 2 * self.x


class _Plain:
    """A plain class.

    Parameters
    ----------
    n : int
    """

    def __init__(self, n: int, m: int = 0) -> None:
        self.n, self.m = n, m

    def size(self, k: int) -> int:
        """How big.

        Parameters
        ----------
        k : int

        Returns
        -------
        int
        """
        return self.n * k


class _Shape(Protocol):
    """A protocol: no constructor to document."""

    def area(self) -> float:
        """The area.

        Returns
        -------
        float
        """


def test_checker_accepts_a_complete_docstring():
    assert check_function(_good, is_method=False) == []
    assert check_function(_Plain.size, is_method=True) == []
    assert check_function(_unannotated_procedure, is_method=False) == []
    assert check_class(_Shape) == []


def test_checker_flags_each_missing_part():
    assert check_function(_no_returns, is_method=False) == ["no Returns section"]
    assert check_function(_missing_param, is_method=False) == ["Parameters does not list b"]
    assert check_function(_unannotated_returns, is_method=False) == ["no Returns section"]
    assert check_function(lambda: None, is_method=False) == ["no docstring"]
    assert check_class(_Record) == ["Parameters/Attributes do not list the fields y"]
    assert check_class(_Plain) == [
        "Parameters/Attributes do not list the constructor parameters m"]
    members = {name: kind for name, _, kind in class_members(_Record)}
    assert members == {"twice": "property"}


def test_checker_flags_a_lost_backslash():
    def f() -> None:
        """Uses \tau without a raw docstring."""

    assert check_function(f, is_method=False)[0].startswith(
        "the docstring holds the control character(s) '\\t'")


def test_checker_needs_the_stars_of_varargs():
    def f(*args: Any) -> None:
        """Take anything.

        Parameters
        ----------
        args
            Anything.
        """

    assert check_function(f, is_method=False) == ["Parameters does not list *args"]


class _Mixin:
    """A mixin, as if defined in a private module of the package."""

    __module__ = "robustsets._fake_mixin"

    def shown(self, k: int) -> int:
        """Inherited and public, but ``k`` and the return are not documented."""
        return k

    def overridden(self) -> None:
        """Not reached through the public class."""

    def _hidden(self) -> None:
        pass


class _PublicClass(_Mixin):
    """A public class of a public module."""

    __module__ = "robustsets.fake_public"

    def overridden(self) -> None:
        """Overrides the mixin's method."""


def _reexported(a: int) -> int:
    """Defined in a private module, re-exported through ``__all__``; ``a`` undocumented."""
    return a


_reexported.__module__ = "robustsets._fake_mixin"


def _fake_public_module() -> ModuleType:
    module = ModuleType("robustsets.fake_public")
    module.PublicClass = _PublicClass  # type: ignore[attr-defined]
    module.reexported = _reexported  # type: ignore[attr-defined]
    module.textwrap = textwrap  # type: ignore[attr-defined]  # defined elsewhere: not checked
    module.__all__ = ["PublicClass", "reexported", "textwrap"]  # type: ignore[attr-defined]
    return module


def test_what_public_means():
    assert is_public_module("robustsets.conversion")
    assert not is_public_module("robustsets._canonical_form")
    assert is_private_package_module("controllers._x.y")
    assert not is_private_package_module("numpy._core")
    assert not is_public_name("_hidden")


def test_checker_reaches_members_inherited_from_a_private_mixin():
    assert [name for _, name, _, _ in inherited_from_private(_PublicClass)] == ["shown"]
    found = offenders_through(_fake_public_module())
    assert ("robustsets._fake_mixin",
            "PublicClass.shown (from _Mixin): no Parameters section") in found
    assert ("robustsets._fake_mixin",
            "PublicClass.shown (from _Mixin): no Returns section") in found


def test_checker_reaches_names_reexported_from_a_private_module():
    module = _fake_public_module()
    assert [name for name, _ in reexported_from_private(module)] == ["reexported"]
    found = offenders_through(module)
    assert ("robustsets._fake_mixin",
            "robustsets.fake_public.reexported: no Parameters section") in found
    assert len(found) == 4  # shown: 2 problems, reexported: 2 (Parameters, Returns)


def test_the_package_exposes_private_mixins_and_reexports():
    # the routes exist in the package, so the checks above are not vacuous there
    polytope = importlib.import_module("robustsets.polytope")
    conversion = importlib.import_module("robustsets.conversion")
    inherited = {name for _, name, _, _ in inherited_from_private(polytope.Polytope)}
    assert {"support", "contains", "affine_map"} <= inherited
    assert "affine_hull" in dict(reexported_from_private(conversion))


def test_the_api_docs_show_what_the_classes_inherit_from_private_mixins():
    # docs/conf.py picks the classes whose inherited members the API pages must show
    # (docs/_templates/autosummary/module.rst); it must pick exactly the classes this
    # test checks by that route.
    import importlib.util

    spec = importlib.util.spec_from_file_location("_rs_docs_conf", ROOT / "docs" / "conf.py")
    assert spec is not None and spec.loader is not None
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    shown = {(mod, cls) for mod, classes in conf.inherit_from_private().items()
             for cls in classes}
    checked = {(module.__name__, name) for module in public_modules()
               for name, obj in vars(module).items()
               if is_public_name(name) and inspect.isclass(obj) and _defined_in(obj, module)
               and any(True for _ in inherited_from_private(obj))}
    assert ("robustsets.polytope", "Polytope") in checked
    assert shown == checked


# ----------------------------------------------------------------------------- the rule
def test_every_public_object_has_a_numpydoc_docstring():
    offenders = collect()
    if offenders:
        total = sum(len(v) for v in offenders.values())
        lines = [f"{total} public objects break the docstring rule "
                 f"(CONTRIBUTING.md, 'Docstrings'), in {len(offenders)} files:"]
        for path in sorted(offenders):
            lines.append(f"\n{path} ({len(offenders[path])}):")
            lines += [f"    {item}" for item in offenders[path]]
        pytest.fail("\n".join(lines), pytrace=False)
