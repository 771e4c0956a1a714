"""Convex sets with one protocol: support, support point, gauge/membership, cvxpy constraints,
extents, log-volume, implicit linear images and Minkowski sums (``base.ConvexSet``).

The names are imported on first use (PEP 562 ``__getattr__``), so importing the package
costs only the submodules of the names used; ``from workbench.sets import X`` works as
before and ``__all__`` lists every name (documentation tools, ``import *``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import exports

#: Public name -> the submodule that defines it.
_WHERE = {
    "ConvexSet": "base", "LinearImage": "base", "MinkowskiSum": "base",
    "Box": "box",
    "Ellipsoid": "ellipsoid",
    "HPolytope": "polytope",
    "Zonotope": "zonotope",
}

__all__ = ["Box", "ConvexSet", "Ellipsoid", "HPolytope", "LinearImage", "MinkowskiSum",
           "Zonotope"]

if TYPE_CHECKING:  # static analysers see each name where it is defined
    from .base import ConvexSet, LinearImage, MinkowskiSum
    from .box import Box
    from .ellipsoid import Ellipsoid
    from .polytope import HPolytope
    from .zonotope import Zonotope

__getattr__, __dir__ = exports(__name__, _WHERE)
