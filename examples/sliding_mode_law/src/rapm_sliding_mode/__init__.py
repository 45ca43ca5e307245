"""A task-space sliding-mode controller for rapm: a user's law written in Python."""

from .law import SlidingMode, SlidingModeParams

__all__ = ["SlidingMode", "SlidingModeParams"]
