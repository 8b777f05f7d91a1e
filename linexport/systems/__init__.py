"""Control-system objects built from linearizations: python-control StateSpace and descriptor systems."""

from .descriptor import DescriptorSystem, descriptor

__all__ = ["DescriptorSystem", "descriptor"]
