"""The solver engine of the NMPC package (chapter 2), as a plain NumPy reference.

``recursion``    EQP data, the backward run (factorisation) and the forward run (2.20)-(2.27)
``sqp``          the iterate, the active-set QP loop and the SQP iteration (2.2.1)
``subproblem``   the QP of one SQP linearisation: data, options, convexified backward run
``inpa``         InPA-SQP (2.2.2) and its MPC step (2.2.3)
``ne``           neighboring-extremal updates and the path algorithm (2.1)
``multipliers``  co-states and Lagrange multipliers from a primal solution
``kkt``          the KKT residual (2.83)
``lp``           the LP (A.1) of Appendix A for inconsistent linearisations
``restoration``  the feasibility-restoration phase when (A.1) is infeasible too
``initialization`` cold-start guesses (rollout, or lifted on unstable rollouts)
``ssc``          second-order sufficient conditions (Theorem 2.1.1)
``forecasting``  forecasting MPC (2.3)

The compiled backend (:mod:`controllers.nmpc.compiled`) does the same arithmetic; the
engine dispatches to it where :func:`controllers.nmpc.compiled.enabled` says so.
"""
