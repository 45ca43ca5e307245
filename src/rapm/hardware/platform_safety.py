"""The safety layer on a platform machine: :class:`PlatformSafetyLayer`, the
:class:`~rapm.hardware.safety.SafetyLayer` with its reading check, its workspace check
and its start check in the platform's 3-D pose; :func:`safety_layer_class` picks the
layer of a machine (the point machine's is unchanged, its hot path untouched).

What changes on a platform (docs/hardware.md, "On a platform"):

* the estimate is the least-squares FK of the platform kernels, ``qe = [px, py, phi]``
  [m, m, rad];
* the readings are in the chains' units: an RRR joint in rad (differences wrapped), a
  PRR slider or RPR leg in m (not wrapped), and so are ``max_tracking_error``,
  ``max_joint_velocity``, ``max_inconsistency``, ``joint_min``/``joint_max``,
  ``frozen_motion`` for that chain;
* the start check asks the position within ``start_tolerance`` [m] *and* the angle
  within ``start_orientation_tolerance`` [rad] of the trajectory's start; every sample
  asks the estimated angle within ``max_orientation_error`` [rad] of the reference's;
* the workspace: each chain's reach margin [m] (an RRR chain's annulus, a slider's or
  leg's stroke), its transmission, and ``max_condition`` on the **scale-aware**
  ``cond(S diag(1, 1, 1/L))`` (a raw cond(S) of a lab-size platform is about 10 by its
  units alone).
"""

from __future__ import annotations

import numpy as np

from . import checks as C
from . import platform_checks as PC
from .robot import RefusedToEnable
from .safety import SafetyLayer


def safety_layer_class(model):
    """:class:`PlatformSafetyLayer` for a platform machine, else :class:`SafetyLayer`."""
    return PlatformSafetyLayer if getattr(model, "task", "point") == "platform" else SafetyLayer


class PlatformSafetyLayer(SafetyLayer):
    """:class:`~rapm.hardware.safety.SafetyLayer` on a platform (see the module)."""

    _cond_label = "scale-aware cond(S)"

    def reset(self, qa) -> None:
        super().reset(qa)
        L = self.limits
        self._lim = np.concatenate(
            [self._lim, [L.max_orientation_error, self.model.characteristic_length()]]
        )
        self._work = self.model.kernel_work()
        self._rm = np.zeros(self.n)

    def _reach_margin(self, qe) -> np.ndarray:
        w = self.model.kernel_work()
        T = self.model.T
        from ..mechanism.kernels.platform import kinematics_into

        bad, _ = kinematics_into(T, np.asarray(qe, float), w)
        if bad >= 0:
            self.model.inverse_kinematics(qe)  # raises naming the chain
        out = np.zeros(self.n)
        PC.reach_margins(T, np.asarray(qe, float), w, out)
        return out

    def _check_start(self, qe) -> dict:
        L = self.limits
        d = float(np.hypot(*(qe[:2] - self.qe_d[0][:2])))
        dphi = float(abs(self.model.task_difference(qe, self.qe_d[0])[2]))
        if d > L.start_tolerance or dphi > L.start_orientation_tolerance:
            raise RefusedToEnable(
                f"the robot is at qe = {np.round(qe, 4).tolist()} (m, m, rad), the trajectory "
                f"starts at {np.round(self.qe_d[0], 4).tolist()} ({d * 1e3:.1f} mm, start_"
                f"tolerance {L.start_tolerance * 1e3:g} mm; {dphi:.4g} rad, start_orientation_"
                f"tolerance {L.start_orientation_tolerance:g} rad): bring it to the start first"
            )
        return {"start_error_m": d, "start_orientation_error_rad": dphi}

    def _check(self, k, qa, dt):
        return PC.check_platform_reading(
            self.model.T, qa, self._prev_qa, self.qa_d, self.qe_d, k, self._since, self._qe,
            dt, self._lim, self._jmin_a, self._jmax_a, self._guess, self.last_inconsistency,
            self._work, self._rm,
        )  # fmt: skip

    def _reading_message(self, code, j, v, k, qa) -> str:
        L = self.limits
        if code == PC.ORIENTATION:
            return (
                f"orientation: the platform's estimated angle is {v:.4g} rad from its reference "
                f"(> max_orientation_error {L.max_orientation_error:g} rad)"
            )
        if code == C.CONDITION:
            return f"workspace: scale-aware cond(S) = {v:.3g} > max_condition {L.max_condition:g}"
        unit = "rad" if self.model.kinds[j if j >= 0 else 0] == "RRR" else "m"
        msg = super()._reading_message(code, j, v, k, qa)
        return msg if unit == "rad" else msg.replace(" rad", " m")
