"""Lumped mechanical networks: inertias, springs and dampers between DOFs or to ground."""
from .lumped import Element, LumpedModel

__all__ = ["Element", "LumpedModel"]
