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

import os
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
