"""A compiled adaptive task-space law for rapm: a user's law with a numba kernel."""

from .law import AdaptiveFriction, AdaptiveFrictionParams

__all__ = ["AdaptiveFriction", "AdaptiveFrictionParams"]
