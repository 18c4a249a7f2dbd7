"""Invariant sets: mRPI approximations, maximal RPI sets, pre/reach and N-step sets, and
the chapter-5 minimal robust invariant attractor (MRIA) with its correspondence g.

Public names (re-exported by :mod:`robustsets`):

* :func:`max_rpi`
* :func:`pre_set`, :func:`reach_set`, :func:`n_step_controllable_set`
* :func:`mrpi` (a Polytope or a Zonotope), :func:`mrpi_inner`, :func:`mrpi_bounds`,
  :func:`minkowski_series`
* :func:`rpi_template`, :func:`modal_template`: a fixed-complexity RPI polytope by one LP
* :func:`rpi_zonotope`, :func:`modal_generators`: a fixed-complexity RPI zonotope by one LP
* :func:`mria`, :func:`mria_step`, :class:`LiftedSystem` (chapter 5)
* :class:`Correspondence` (g of (5.16)), :func:`correspondence_fixed_point`
* results: :class:`MRPIResult` (and the others in :mod:`.results`)

Diagnostics: every iterative routine takes ``return_diagnostics=True`` and then returns
``(set, result)`` with a frozen result object (``converged``, ``iterations``,
``status``, ``message`` and the algorithm's own quantities); ``progress=True`` draws a bar
on stderr.
"""

from __future__ import annotations

from .correspondence import Correspondence, correspondence_fixed_point
from .maximal import max_rpi
from .modal_zonotope import modal_generators
from .mria import LiftedSystem, mria, mria_step
from .mrpi import minkowski_series, mrpi, mrpi_bounds, mrpi_inner
from .reach import n_step_controllable_set, pre_set, reach_set
from .results import (
    FixedPointResult,
    MaxRPIResult,
    MRIAResult,
    MRPIResult,
    NStepResult,
    TemplateRPIResult,
)
from .template import modal_template, rpi_template
from .zonotope_rpi_lp import ZonotopeRPIResult, rpi_zonotope

__all__ = [
    "max_rpi", "pre_set", "reach_set", "n_step_controllable_set",
    "mrpi", "mrpi_inner", "mrpi_bounds", "minkowski_series",
    "mria", "mria_step", "LiftedSystem", "Correspondence", "correspondence_fixed_point",
    "MRPIResult", "MaxRPIResult", "MRIAResult", "FixedPointResult", "NStepResult",
    "TemplateRPIResult", "rpi_template", "modal_template",
    "ZonotopeRPIResult", "rpi_zonotope", "modal_generators",
]
