"""Kinematic calibration: the geometric error model, self-calibration from the
encoders' inconsistency, and full calibration with external points (docs/calibration.md)."""
