"""Multibody modelling in natural coordinates: describe bodies, joints and forces, get a :class:`linexport.Mechanism`.

:class:`Planar` and :class:`Spatial` are mutable builders (as CasADi's are);
``build()`` produces an ordinary, immutable mechanism with symbolic
parameters, so one build serves every parameter value.  The coordinates are
natural coordinates (García de Jalón & Bayo, the paper's ref. [22]): points
and unit vectors, a constant mass matrix, quadratic constraints.
"""

from .bodies import Body, Element
from .planar import Beam, BeamNode, Planar, planar
from .spatial import Spatial, spatial

__all__ = ["Beam", "BeamNode", "Body", "Element", "Planar", "Spatial", "planar", "spatial"]
