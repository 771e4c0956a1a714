"""Convex sets with one protocol: support, support point, gauge/membership, cvxpy constraints,
extents, log-volume, implicit linear images and Minkowski sums (``base.ConvexSet``)."""

from .base import ConvexSet, LinearImage, MinkowskiSum
from .box import Box
from .ellipsoid import Ellipsoid
from .polytope import HPolytope
from .zonotope import Zonotope

__all__ = ["Box", "ConvexSet", "Ellipsoid", "HPolytope", "LinearImage", "MinkowskiSum", "Zonotope"]
