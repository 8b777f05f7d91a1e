"""Control-system objects built from linearizations: python-control StateSpace and descriptor systems."""

from .descriptor import DescriptorSystem, descriptor
from .modal import modal_realization
from .statespace import Realization, finish_statespace, named_statespace

__all__ = ["DescriptorSystem", "Realization", "descriptor", "finish_statespace", "modal_realization",
           "named_statespace"]
