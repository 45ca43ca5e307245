"""The built-in laws' platform variants, registered with
:func:`rapm.control.platform_laws.register_platform_kernel`: APD, computed torque, the
coordination controller, joint PD (their kernels in :mod:`.platform_laws`), nonlinear
computed torque, sliding mode and the adaptive law (friction part only; their kernels
in :mod:`.nonlinear_ct`, :mod:`.sliding_mode` and :mod:`.adaptive`), each with its gains made 3 x 3
(:func:`~.platform_laws.platform_gain`; the rotation scaled by the characteristic
length L where the gain is in force units, docs/controllers.md "On a platform").

This module sits above the laws and :mod:`.platform_laws` (it imports both; neither
imports it); :mod:`rapm.control` imports it, so the registrations are made before any
law of the package can be constructed.
"""

from __future__ import annotations

from .adaptive import AdaptivePlatformGains, adaptive_platform_step, adaptive_step
from .apd import PDGains, apd_step
from .computed_torque import computed_torque_step
from .coordination import EPS_RATES, FRICTION_PLACES, CoordinationGains, coordination_step
from .nonlinear_ct import (
    SHAPES,
    NonlinearCTPlatformGains,
    nonlinear_ct_platform_step,
    nonlinear_ct_step,
)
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
from .sliding_mode import (
    VARIANTS,
    SlidingModePlatformGains,
    sliding_mode_platform_step,
    sliding_mode_step,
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


def nonlinear_ct_params(law) -> NonlinearCTPlatformGains:
    """The nonlinear computed torque's gains on a platform: ``Kp`` [1/s^2], ``Kv`` [1/s]
    rates (rotation as given), the shaping's widths in metres with the angle as the arc
    at L (:mod:`.nonlinear_ct`)."""
    p = law.params
    return NonlinearCTPlatformGains(
        platform_gain(p.Kp, "Kp", 1.0),
        platform_gain(p.Kv, "Kv", 1.0),
        FRICTION_VELOCITY.index(p.friction_velocity),
        SHAPES.index(p.shape),
        p.width,
        p.rate_width,
        p.alpha,
        law.model.characteristic_length(),
    )


def sliding_mode_params(law) -> SlidingModePlatformGains:
    """The sliding mode's gains on a platform: ``Lambda`` [1/s] (rotation as given), ``K``
    [N s/m] (rotation scaled by L^2), the switching scalars on the surface in metres
    (:mod:`.sliding_mode`)."""
    p = law.params
    L = law.model.characteristic_length()
    return SlidingModePlatformGains(
        platform_gain(p.Lambda, "Lambda", 1.0),
        platform_gain(p.K, "K", L * L),
        VARIANTS.index(p.variant),
        p.Ks,
        p.phi,
        p.k1,
        p.k2,
        law.sample_time,
        FRICTION_VELOCITY.index(p.friction_velocity),
        L,
    )


def adaptive_params(law) -> AdaptivePlatformGains:
    """The adaptive law's gains on a platform (the friction part only, :mod:`.adaptive`):
    ``Lambda`` [1/s] (rotation as given), ``K`` [N s/m] (rotation scaled by L^2)."""
    p = law.params
    L = law.model.characteristic_length()
    return AdaptivePlatformGains(
        platform_gain(p.Lambda, "Lambda", 1.0),
        platform_gain(p.K, "K", L * L),
        p.gamma_coulomb,
        p.gamma_viscous,
        p.coulomb_max,
        p.viscous_max,
        law.sample_time,
        p.friction_velocity == "desired",
    )


register_platform_kernel(apd_step, apd_platform_step, lambda law: pd_params(law, True))
register_platform_kernel(
    computed_torque_step, computed_torque_platform_step, lambda law: pd_params(law, False)
)
register_platform_kernel(coordination_step, coordination_platform_step, coordination_params)
register_platform_kernel(joint_pd_step, joint_pd_platform_step, joint_pd_params)
register_platform_kernel(nonlinear_ct_step, nonlinear_ct_platform_step, nonlinear_ct_params)
register_platform_kernel(sliding_mode_step, sliding_mode_platform_step, sliding_mode_params)
register_platform_kernel(adaptive_step, adaptive_platform_step, adaptive_params)
