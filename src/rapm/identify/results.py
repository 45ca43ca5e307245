"""Turning an :class:`~rapm.identify.friction.Identification` into mechanism parameters."""

from __future__ import annotations

import numpy as np

from ..model.parameters import MechanismParameters
from .inertial import IdentificationError, apply_inertial


def apply_friction(
    params: MechanismParameters, result, inertia: bool = True
) -> MechanismParameters:
    """``params`` with the identified Coulomb and viscous friction of every joint (a
    plain Coulomb + viscous model: any Stribeck peak is dropped), and, if the result
    holds inertial base parameters and ``inertia``, the identified inertia (the
    unidentifiable directions kept nominal, :func:`apply_inertial`).

    Negative estimates (possible for a joint with negligible friction and noisy data)
    are refused with the joint named. Point and platform machines (a platform's
    friction in N m or N per chain, :mod:`.platform`).
    """
    fc, fv = result.coulomb, result.viscous
    for i in range(params.n):
        for name, v, se in (
            ("Coulomb", fc[i], result.coulomb_stderr[i]),
            ("viscous", fv[i], result.viscous_stderr[i]),
        ):
            if v < 0:
                raise IdentificationError(
                    f"joint {i + 1}: identified {name} friction {v:.4g} (stderr {se:.2g}) is "
                    "negative; a mechanism file cannot hold it"
                )
    chains = tuple(
        c.replace(
            coulomb_friction=float(fc[i]),
            viscous_friction=float(fv[i]),
            static_friction=float(fc[i]),
            stribeck_velocity=0.0,
        )
        for i, c in enumerate(params.chains)
    )
    out = params.replace(chains=chains)
    if inertia and result.base is not None:
        pi = result.base.realize(result.inertial, result.inertial_nominal)
        if getattr(params, "task", "point") == "platform":
            from .platform import apply_platform_inertial

            out = apply_platform_inertial(out, np.asarray(pi))
        else:
            out = apply_inertial(out, np.asarray(pi))
    return out
