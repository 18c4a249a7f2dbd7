"""robustsets — polytopic set computation for robust constrained control.

The ground floor of the toolbox: the :class:`Polytope`, :class:`Zonotope` and
:class:`ProjectedPolytope` value types (sharing the :class:`ConvexSet` protocol), set
operations,
projection, invariant sets, plotting and I/O.  It imports neither ``controllers`` nor
``cases``, and importing it does not import matplotlib.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

from . import errors
from .generators import from_generators
from .invariance import (
    Correspondence,
    correspondence_fixed_point,
    max_rpi,
    minkowski_series,
    mria,
    mrpi,
    mrpi_bounds,
    mrpi_inner,
    n_step_controllable_set,
    pre_set,
    reach_set,
    rpi_template,
    rpi_zonotope,
)
from .io import load, save
from .operations import convex_hull, hausdorff_distance
from .plotting import plot_sets
from .polytope import Polytope
from .projected import ProjectedPolytope
from .sets import ConvexSet
from .support import matrix_powers, support_sum
from .tolerance import DEFAULT as DEFAULT_TOLERANCE
from .tolerance import Tolerance
from .zonotope import Zonotope

try:  # one source for the version: the package metadata (pyproject.toml)
    __version__ = _version("robustsets")
except _PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "Polytope", "Zonotope", "ProjectedPolytope", "ConvexSet", "convex_hull", "hausdorff_distance",
    "Tolerance", "DEFAULT_TOLERANCE",
    "errors", "__version__",
    "mrpi", "mrpi_inner", "mrpi_bounds", "minkowski_series", "max_rpi",
    "pre_set", "reach_set", "n_step_controllable_set", "rpi_template",
    "rpi_zonotope",
    "mria", "Correspondence", "correspondence_fixed_point",
    "from_generators", "support_sum", "matrix_powers", "save", "load", "plot_sets",
]
