"""The built-in laws' platform variants, registered with
:func:`rapm.control.platform_laws.register_platform_kernel`: APD, computed torque, the
coordination controller and joint PD, each with the platform kernel of
:mod:`.platform_laws` and its gains made 3 x 3 (:func:`~.platform_laws.platform_gain`;
the rotation scaled by the characteristic length L, docs/controllers.md "On a
platform").

This module sits above the laws and :mod:`.platform_laws` (it imports both; neither
imports it); :mod:`rapm.control` imports it, so the registrations are made before any
law of the package can be constructed.
"""

from __future__ import annotations

from .apd import PDGains, apd_step
from .computed_torque import computed_torque_step
from .coordination import EPS_RATES, FRICTION_PLACES, CoordinationGains, coordination_step
from .params import FRICTION_VELOCITY
from .pd import JointPDGains, joint_pd_step
from .platform_laws import (
    apd_platform_step,
    computed_torque_platform_step,
    coordination_platform_step,
    joint_pd_platform_step,
    platform_gain,
    register_platform_kernel,
)


def pd_params(law, force: bool) -> PDGains:
    """APD's (``force``: ``Kp`` [N/m], ``Kv`` [N s/m], rotation scaled by L^2) or computed
    torque's (``Kp`` [1/s^2], ``Kv`` [1/s], rotation as given) gains on a platform."""
    p = law.params
    L = law.model.characteristic_length()
    s = L * L if force else 1.0
    return PDGains(
        platform_gain(p.Kp, "Kp", s),
        platform_gain(p.Kv, "Kv", s),
        FRICTION_VELOCITY.index(p.friction_velocity),
    )


def coordination_params(law) -> CoordinationGains:
    """The coordination controller's gains on a platform (``R`` scaled by 1/L^2 with the
    ``transpose`` map, ``Kd`` by L^2, ``P`` as given)."""
    p = law.params
    L = law.model.characteristic_length()
    return CoordinationGains(
        platform_gain(p.R, "R", 1.0 if p.map == "pinv" else 1.0 / (L * L)),
        platform_gain(p.P, "P", 1.0),
        platform_gain(p.Kd, "Kd", L * L),
        p.map == "pinv",
        EPS_RATES.index(p.eps_rate),
        FRICTION_PLACES.index(p.friction),
        FRICTION_VELOCITY.index(p.friction_velocity),
        law.sample_time,
    )


def joint_pd_params(law) -> JointPDGains:
    """Joint PD's gains on a platform (per joint, as on a point machine)."""
    p = law.params
    return JointPDGains(p.Kp, p.Kd, FRICTION_VELOCITY.index(p.friction_velocity))


register_platform_kernel(apd_step, apd_platform_step, lambda law: pd_params(law, True))
register_platform_kernel(
    computed_torque_step, computed_torque_platform_step, lambda law: pd_params(law, False)
)
register_platform_kernel(coordination_step, coordination_platform_step, coordination_params)
register_platform_kernel(joint_pd_step, joint_pd_platform_step, joint_pd_params)
