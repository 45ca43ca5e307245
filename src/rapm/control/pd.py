"""Independent joint-space PD (a model-free baseline):

    tau_i = Kp (qa_d,i - qa_i) + Kd (dqa_d,i - dqa_i) [+ f_a,i]

with ``qa_d = IK(qe_d)`` of the nominal model. Each joint fights for its own
reference: with kinematic mismatch the chains then pull against each other, which is
exactly the internal load redundancy makes possible. Default gains give each joint
about the task-space stiffness of the paper's APD (``Kp_task ~ S^T S Kp``).
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..dynamics.friction import add_compensation
from ..errors import ParameterError
from ..kinematics.chain import wrap_angle
from .base import FRICTION_VELOCITY, LAW_PD, EncoderController, check_number
from .observer import EncoderObserver


@kernel
def joint_pd_torque(P, qa, dqa, qad, dqad, kp, kd, fric_mode):
    n = qa.shape[0]
    tau = np.empty(n)
    for i in range(n):
        tau[i] = kp * wrap_angle(qad[i] - qa[i]) + kd * (dqad[i] - dqa[i])
    return add_compensation(P, tau, dqa, dqad, fric_mode)


class JointPD(EncoderController):
    """Decentralised joint PD on encoder feedback."""

    name = "pd"
    law_id = LAW_PD

    def __init__(
        self,
        model,
        trajectory,
        sample_time: float = 0.002,
        Kp: float = 1500.0,
        Kd: float = 13.0,
        friction_velocity: str = "desired",
        velocity: str = "backward_difference",
        cutoff_hz: float = 100.0,
    ):
        super().__init__(
            model, trajectory, sample_time, EncoderObserver(model, sample_time, velocity, cutoff_hz)
        )
        Kp = check_number("Kp", Kp)
        Kd = check_number("Kd", Kd)
        if friction_velocity not in FRICTION_VELOCITY:
            raise ParameterError(
                "friction_velocity", friction_velocity, f"must be one of {FRICTION_VELOCITY}"
            )
        self.Kp = float(Kp)
        self.Kd = float(Kd)
        self.friction_velocity = friction_velocity

    def settings(self) -> dict:
        return {
            "kind": "pd",
            "Kp": self.Kp,
            "Kd": self.Kd,
            "friction_velocity": self.friction_velocity,
            **self.observer.settings(),
        }

    def kernel_inputs(self):
        gains = np.zeros((3, 2, 2))
        gains[0, 0, 0] = self.Kp
        gains[1, 0, 0] = self.Kd
        iopts = np.array([FRICTION_VELOCITY.index(self.friction_velocity), 0, 0, 0], dtype=np.int64)
        return gains, iopts

    def _law(self, k, qe, dqe, dqa, qa, ref):
        _, _, _, qad, dqad = ref
        return joint_pd_torque(
            self.model.P,
            qa,
            dqa,
            qad,
            dqad,
            self.Kp,
            self.Kd,
            FRICTION_VELOCITY.index(self.friction_velocity),
        )
