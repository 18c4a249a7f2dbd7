"""The model layer of the NMPC package: how a user's model is traced and evaluated.

``ops``          elementary functions a model is written with (numbers and symbols)
``derivatives``  tracing with sympy and the generated, vectorised exact derivatives
``runge_kutta``  the Runge-Kutta chain of a continuous model (NumPy), a mixin of ``derivatives``
``delay``        input-delay augmentation of a model and the delay compensator (3.2.4)

Nothing here solves an optimisation problem; the solvers live in
:mod:`controllers.nmpc.engine`, the compiled kernels in :mod:`controllers.nmpc.compiled`.
"""
