"""A scenario's true machine for a platform (the mismatch of :mod:`.scenario` drawn on
the platform's parameters): the point machine's streams and magnitudes, applied to what
a platform machine has.

From ``numpy.random.SeedSequence(seed).spawn(4)`` (the point machine's streams:
parameters, friction, calibration, encoder offsets), per chain in order, then the
platform:

* ``parameter_error`` s: every mass and inertia x clip(1 + s N(0, 1), 0.5, 1.5), every
  COM distance x clip(1 + s/2 N(0, 1)) (kept on its link); the platform's mass and
  inertia likewise (its COM offset unchanged);
* ``friction_error``: Coulomb and viscous x clip(1 + s N(0, 1)); the Stribeck peak
  ``F_s = stribeck_ratio F_c`` at ``stribeck_velocity`` (rad/s for RRR chains, m/s for
  PRR and RPR);
* ``base_error`` [m]: each base point and each platform attachment + N(0, s^2) per
  coordinate; ``length_error`` [m]: the RRR chains' two links, the PRR chains' link
  + N(0, s^2) (an RPR leg's length is its measurement); ``offset_error`` [rad]: the
  RRR encoders' zero offsets (a slider's or leg's zero is a length: not drawn).
"""

from __future__ import annotations

import numpy as np


def clip_factor(x) -> float:
    """``x`` clipped to [0.5, 1.5]: a drawn multiplicative error (np.clip, on floats)."""
    return min(max(float(x), 0.5), 1.5)


def rr_link_draws(c, p: float, zp, l1: float, l2: float) -> dict:
    """The drawn inertia of an RR (point) or RRR (platform) chain ``c``'s two links,
    as keyword arguments of ``c.replace``: ``parameter_error`` ``p``, the chain's seven
    standard normals ``zp`` (7,), its drawn link lengths ``l1, l2`` [m] (each COM kept
    on its link). The point and the platform scenario share these numbers."""
    return dict(
        active_mass=c.active_mass * clip_factor(1 + p * zp[0]),
        active_com=min(c.active_com * clip_factor(1 + 0.5 * p * zp[1]), l1),
        active_inertia=c.active_inertia * clip_factor(1 + p * zp[2]),
        rotor_inertia=c.rotor_inertia * clip_factor(1 + p * zp[3]),
        passive_mass=c.passive_mass * clip_factor(1 + p * zp[4]),
        passive_com=min(c.passive_com * clip_factor(1 + 0.5 * p * zp[5]), l2),
        passive_inertia=c.passive_inertia * clip_factor(1 + p * zp[6]),
    )


def platform_true_parameters(scenario, nominal, seed: int):
    """The plant's true :class:`~rapm.model.platform.PlatformMechanismParameters`: the
    nominal ``nominal`` with ``scenario``'s errors drawn from ``seed``."""
    s_par, s_fric, s_cal, s_off = (
        np.random.default_rng(c) for c in np.random.SeedSequence(seed).spawn(4)
    )
    p = scenario.parameter_error
    fe = scenario.friction_error
    be = scenario.base_error
    le = scenario.length_error
    chains = []
    for c in nominal.chains:
        zp = s_par.standard_normal(7)
        zf = s_fric.standard_normal(2)
        zc = s_cal.standard_normal(6)
        zo = s_off.standard_normal()
        fc = c.coulomb_friction * clip_factor(1 + fe * zf[0])
        common = dict(
            base=(c.base[0] + be * zc[0], c.base[1] + be * zc[1]),
            attachment=(c.attachment[0] + be * zc[4], c.attachment[1] + be * zc[5]),
            coulomb_friction=fc,
            viscous_friction=c.viscous_friction * clip_factor(1 + fe * zf[1]),
            static_friction=fc * scenario.stribeck_ratio,
            stribeck_velocity=scenario.stribeck_velocity,
        )
        if c.kind == "RRR":
            l1 = c.active_length + le * zc[2]
            l2 = c.passive_length + le * zc[3]
            chains.append(
                c.replace(
                    **common,
                    active_length=l1,
                    passive_length=l2,
                    **rr_link_draws(c, p, zp, l1, l2),
                    encoder_offset=c.encoder_offset + scenario.offset_error * zo,
                )
            )
        elif c.kind == "PRR":
            l = c.passive_length + le * zc[3]
            chains.append(
                c.replace(
                    **common,
                    passive_length=l,
                    slider_mass=c.slider_mass * clip_factor(1 + p * zp[0]),
                    passive_mass=c.passive_mass * clip_factor(1 + p * zp[4]),
                    passive_com=min(c.passive_com * clip_factor(1 + 0.5 * p * zp[5]), l),
                    passive_inertia=c.passive_inertia * clip_factor(1 + p * zp[6]),
                )
            )
        else:
            chains.append(
                c.replace(
                    **common,
                    cylinder_mass=c.cylinder_mass * clip_factor(1 + p * zp[0]),
                    cylinder_com=c.cylinder_com * clip_factor(1 + 0.5 * p * zp[1]),
                    cylinder_inertia=c.cylinder_inertia * clip_factor(1 + p * zp[2]),
                    rod_mass=c.rod_mass * clip_factor(1 + p * zp[4]),
                    rod_com=c.rod_com * clip_factor(1 + 0.5 * p * zp[5]),
                    rod_inertia=c.rod_inertia * clip_factor(1 + p * zp[6]),
                )
            )
    zpl = s_par.standard_normal(2)
    plat = nominal.platform.replace(
        mass=nominal.platform.mass * clip_factor(1 + p * zpl[0]),
        inertia=nominal.platform.inertia * clip_factor(1 + p * zpl[1]),
    )
    return nominal.replace(
        chains=tuple(chains),
        platform=plat,
        name=f"{nominal.name} (true plant, scenario {scenario.name}, seed {seed})",
    )
