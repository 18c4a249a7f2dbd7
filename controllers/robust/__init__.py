"""Robust controllers of chapters 4 and 5 (the ``controllers.robust`` package).

* :class:`OptimizationFreeController` — chapter 4: one LP at start-up, then the
  shift-and-correct law (4.11)–(4.13), with batch verification (:meth:`simulate_batch`).
* :class:`RobustMPC` — the same tightened constraints with the quadratic cost of 4.4
  (cvxpy + Clarabel / OSQP as a DPP problem, or OSQP directly on the condensed QP).
* :class:`TubeMPC` (Mayne, Seron & Raković 2005) and :class:`MRIATubeMPC` (5.41)–(5.47).

Disturbance sets and tubes may be Polytopes or Zonotopes: the offline design uses only
their support functions and LPs on inequalities (``controllers.robust.constraints``), so a
Zonotope W keeps the design of 10- to 20-state plants to seconds; the online steps use no
set operation.  The disturbance set of the tightening may also be any
:class:`robustsets.ConvexSet` (an ellipsoid known by its support function, a
ProjectedPolytope); the calls that need more than ``h_W`` say which representation.

* :func:`simulate`, :class:`LinearPlant`, :class:`SimulationResult` — closed loops.
* Disturbance generators: :class:`Sinusoid`, :class:`UniformInW`, :class:`BangBang`,
  :class:`RateBounded`, :class:`Filtered`, :class:`Adversarial`, :class:`FromArray`,
  :class:`Zero`.
"""

from __future__ import annotations

from .disturbances import (
    Adversarial,
    BangBang,
    Disturbance,
    Filtered,
    FromArray,
    RateBounded,
    Sinusoid,
    UniformInW,
    Zero,
    sample_uniform,
)
from .mria_tube import MRIATubeMPC
from .optimization_free import BatchResult, OptimizationFreeController, OutOfBounds, Plan
from .robust_mpc import SOLVERS, RobustMPC
from .simulation import LinearPlant, SimulationResult, constraint_margins, simulate
from .tube import TubeMPC

__all__ = [
    "OptimizationFreeController", "Plan", "OutOfBounds", "BatchResult",
    "RobustMPC", "SOLVERS", "TubeMPC", "MRIATubeMPC",
    "simulate", "LinearPlant", "SimulationResult", "constraint_margins",
    "Disturbance", "Sinusoid", "UniformInW", "BangBang", "RateBounded", "Filtered",
    "Adversarial", "FromArray", "Zero", "sample_uniform",
]
