"""Robust controllers of chapters 4 and 5 (the ``controllers.robust`` package).

* :class:`OptimizationFreeController` — chapter 4: one LP at start-up, then the
  shift-and-correct law (4.11)–(4.13), with batch verification (:meth:`simulate_batch`).
"""

from __future__ import annotations

from .optimization_free import BatchResult, OptimizationFreeController, Plan, Violation

__all__ = ["OptimizationFreeController", "Plan", "Violation", "BatchResult"]
