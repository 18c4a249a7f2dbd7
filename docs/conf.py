"""Sphinx configuration of the robustsets documentation.

Built without network access and with warnings as errors (see ``docs/build.sh``); the
built site reads offline too: the formulas are rendered by the copy of MathJax 3 that the
``sphinx-mathjax-offline`` package ships, copied into ``_static/mathjax`` of the build, and
``docs/_ext/check_offline.py`` (run by ``build.sh``) fails the build if a page loads a
script, style sheet or font from the network.  Needs: sphinx, numpydoc, myst-parser,
sphinx-mathjax-offline (the ``docs`` extra) and matplotlib (a core dependency).  Executed
examples use the small ``runcode`` directive of ``_ext/rsdocs.py``.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import pkgutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))          # document the source tree
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import robustsets  # noqa: E402

project = "robustsets"
author = "the robustsets developers"
copyright = "2024, the robustsets developers"
version = release = robustsets.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",        # MathJax 3 from the package, not from a CDN
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "rsdocs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated", "examples", "Thumbs.db", ".DS_Store", "build.sh"]
templates_path = ["_templates"]

# -- MyST
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# -- autodoc / autosummary / numpydoc
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "none"            # numpydoc states the types in the docstring
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

PACKAGES = ("robustsets", "controllers", "cases")


def _is_private_module(dotted: str) -> bool:
    """A module of the packages with a private component (``robustsets._canonical_form``)."""
    parts = dotted.split(".")
    return parts[0] in PACKAGES and any(part.startswith("_") for part in parts)


def _public_members(cls: type) -> bool:
    """Whether ``cls`` defines a public method or property."""
    return any(not name.startswith("_") and (inspect.isfunction(member)
               or isinstance(member, (property, functools.cached_property,
                                          staticmethod, classmethod)))
               for name, member in vars(cls).items())


def inherit_from_private() -> dict[str, dict[str, str]]:
    """The public classes that inherit public members from private mixins, per module.

    ``{module: {class: bases}}``: autodoc shows only the members a class defines, so
    ``Polytope.support`` (defined in ``robustsets._polytope_queries.PolytopeQueries``)
    would be on no page.  The module template (``_templates/autosummary/module.rst``)
    documents each such class on its own with ``:inherited-members: bases``, where
    ``bases`` names every other class of the MRO (public ones are documented on their own
    pages, ``object``'s and the standard library's members are not ours), so exactly the
    members inherited from private modules are added and no object is documented twice.
    """
    found: dict[str, dict[str, str]] = {}
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names = [pkg_name] + [info.name for info in pkgutil.walk_packages(
            pkg.__path__, prefix=pkg_name + ".") if not _is_private_module(info.name)]
        for mod_name in names:
            module = importlib.import_module(mod_name)
            for name, obj in vars(module).items():
                if (name.startswith("_") or not inspect.isclass(obj)
                        or obj.__module__ != mod_name):
                    continue
                bases = obj.__mro__[1:]
                if not any(_is_private_module(b.__module__) and _public_members(b)
                           for b in bases):
                    continue
                stop = sorted({b.__name__ for b in bases if not _is_private_module(b.__module__)})
                found.setdefault(mod_name, {})[name] = ", ".join(stop)
    return found


autosummary_context = {"inherit_from_private": inherit_from_private()}

# -- HTML
html_theme = "alabaster"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_title = f"robustsets {release}"
html_theme_options = {
    "description": "Polytopic sets and robust constrained control (Ghaemi 2010, reproduced)",
    "page_width": "1180px",
    "sidebar_width": "250px",
    "fixed_sidebar": True,
    "show_relbars": True,
}
html_sidebars = {"**": ["about.html", "navigation.html", "relations.html", "searchbox.html"]}
html_show_sourcelink = False
