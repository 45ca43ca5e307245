"""A compiled joint-space PID law for rapm, with a platform kernel registered: a user's
law that runs on point machines and on platform machines (m = 3)."""

from .law import JointPID, JointPIDParams

__all__ = ["JointPID", "JointPIDParams"]
