"""MJCF generation: any :class:`~rapm.Mechanism` as a MuJoCo model (a platform machine,
:class:`~rapm.mechanism.PlatformMechanism`, is written by :mod:`.mjcf_platform`, to
which :func:`mechanism_to_mjcf` and :func:`compile_mechanism` hand it).

The model (names in brackets; ``i`` counts chains from 1):

* one hinge chain per RR chain: body ``chain{i}_active`` at the base ``A_i`` with the
  active hinge ``chain{i}_active`` (the reflected actuator inertia as its
  ``armature``), its child body ``chain{i}_passive`` at the elbow ``B_i`` with the
  passive hinge ``chain{i}_passive``, and the site ``chain{i}_tip`` at the tip O;
* every body has an explicit ``<inertial>`` (``compiler inertiafromgeom="false"``); the
  capsule geoms are for the eye only (``contype = conaffinity = 0``, contacts disabled,
  because the chains' tips meet);
* the end-effector mass ``me`` is the body ``effector`` (site ``effector``) welded at
  chain 1's tip: a point mass at O, as in the rigid model;
* the loops are closed by ``n - 1`` ``<connect>`` equalities ``closure{i}`` between
  the sites ``chain1_tip`` and ``chain{i}_tip`` (the site form: the ``body1`` +
  ``anchor`` form assumes the model is assembled at ``qpos0`` and otherwise leaves the
  loop silently open);
* one ``<motor>`` ``motor{i}`` (gear 1, torque in N m) per active hinge;
* the body frames are written at an *assembled* configuration ``qe`` (default the
  mechanism's ``home``) with each hinge's ``ref`` equal to its angle there, so that
  ``qpos0`` and the keyframe ``assembled`` are that configuration and the file opens
  closed in MuJoCo's viewer. Hinge values are therefore angles in rapm's convention:
  the active hinge reads the link's absolute angle ``theta_i`` (CCW from +x), the
  passive one the relative angle ``qb_i = phi_i - theta_i``. The encoder reads
  ``qa_i = theta_i + encoder_offset_i``: with non-zero offsets the file carries them
  as ``<custom><numeric name="chain{i}_encoder_offset">`` (and says so in its header
  comment), and :class:`rapm.mujoco.plant.MujocoPlant` adds them to the hinge angle in
  ``measure()``.

A chain with a compliant transmission (:mod:`rapm.model.transmission`; one slope, no
play: MuJoCo's tendon spring is linear, so a multi-slope curve or a backlash is refused
naming the key) gets a motor side: the world body ``chain{i}_motor`` at ``A_i`` with
the hinge ``chain{i}_motor`` (the rotor inertia as its ``armature``, the joint friction
on it; the active hinge then has none of either), the motor ``motor{i}`` on it, and the
fixed tendon ``chain{i}_gear`` of length ``theta_m - theta`` (coefficients +1 on the
motor hinge, -1 on the active hinge) with ``stiffness = gear_stiffness``, ``damping =
gear_damping`` and ``springlength = 0``: the transmitted torque ``k delta + D
delta'``. The motor hinge comes first in ``qpos`` (per chain: motor, active, passive);
``encoder = "motor"`` is not written (the file has both angles).

The closure stiffness (``solref``/``solimp`` of the connects), the time step and the
integrator are the named :class:`MjcfOptions`. Generating the text needs no MuJoCo;
compiling it (:func:`compile_mechanism`) does, and checks in MuJoCo's own kinematics
that the keyframe is assembled.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..errors import ParameterError, SingularityError, WorkspaceError
from ..mechanism import Mechanism
from ..mechanism.kernels.point import inverse_kinematics, transmission, wrap_angle
from ..model.layout import OFF
from .mjcf_base import (
    ASSEMBLY_TOLERANCE,
    JOINT_FRICTION,
    MIN_INERTIA,
    MjcfOptions,
    MujocoAssemblyError,
    _closing,
    _f,
    _preamble,
    _vec,
    compile_mjcf,
    require_mujoco,
)
from .mjcf_platform import compile_platform, platform_to_mjcf


def assembled_angles(mechanism: Mechanism, qe=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(qe, qa, qb)`` at the keyframe: task point (2,), the active links' absolute
    angles (n,) — the hinge values, which are the encoder readings minus the
    chains' ``encoder_offset`` — and the relative passive angles ``qb = phi - qa`` (n,)
    [rad].

    Raises :class:`MujocoAssemblyError` if some chain cannot reach ``qe`` or is
    singular there.
    """
    qe = mechanism.home if qe is None else np.asarray(qe, dtype=float)
    if qe.shape != (2,) or not np.all(np.isfinite(qe)):
        raise ParameterError("qe", qe, "must be 2 finite numbers [x, y] in metres")
    where = f"qe = ({qe[0]:.6g}, {qe[1]:.6g}) m"
    qa, phi, bad = inverse_kinematics(mechanism.P, qe)
    if bad >= 0:
        try:
            mechanism.inverse_kinematics(qe)
        except WorkspaceError as exc:
            detail = str(exc)
        else:  # pragma: no cover - the kernels agree
            detail = f"chain {bad + 1} cannot reach it"
        raise MujocoAssemblyError(
            f"mechanism '{mechanism.name}' cannot be assembled at its keyframe {where}: "
            f"{detail}; choose a keyframe every chain reaches (the mechanism's home, or --at X Y)"
        )
    t = transmission(mechanism.P, qa, phi)
    if np.min(t) < 1e-6:
        raise MujocoAssemblyError(
            f"mechanism '{mechanism.name}' cannot be assembled at its keyframe {where}: "
            + str(
                SingularityError(f"chain {int(np.argmin(t)) + 1} is singular there (links aligned)")
            )
        )
    # MuJoCo's hinge holds the link angle; the encoder reads it plus the offset
    qa = np.array([wrap_angle(qa[i] - mechanism.P[i, OFF]) for i in range(mechanism.n)])
    qb = np.array([wrap_angle(phi[i] - qa[i]) for i in range(mechanism.n)])
    return qe, qa, qb


def mechanism_to_mjcf(
    mechanism: Mechanism,
    options: MjcfOptions | None = None,
    *,
    qe=None,
    joint_friction: str = "none",
) -> str:
    """The MJCF text of ``mechanism`` (see the module docstring for its layout).

    ``qe`` (2,) [m]: the assembled configuration the frames and the keyframe are
    written at (default ``mechanism.home``). ``joint_friction``: ``"none"`` (the
    MuJoCo plant then applies the model's friction law itself), or ``"native"`` —
    MuJoCo's joint ``damping`` = the viscous coefficient and ``frictionloss`` = the
    Coulomb level (no Stribeck term, no tanh smoothing: MuJoCo's dry friction is a soft
    constraint), so that the exported file has friction in MuJoCo's own viewer.
    """
    options = MjcfOptions() if options is None else options
    if joint_friction not in JOINT_FRICTION:
        raise ParameterError("joint_friction", joint_friction, f"must be one of {JOINT_FRICTION}")
    if getattr(mechanism, "task", "point") == "platform":
        return platform_to_mjcf(mechanism, options, qe=qe, joint_friction=joint_friction)
    qe, qa, qb = assembled_angles(mechanism, qe)
    p = mechanism.params
    gears = [_mjcf_gear(c) for c in p.chains]

    root = ET.Element("mujoco", model=p.name)
    root.append(
        ET.Comment(
            f" generated by rapm from mechanism '{p.name}' ({p.n} RR chains); "
            f"source: {p.source or 'n/a'}. Hinge values: active = absolute link angle "
            "theta_i, passive = qb_i = phi_i - theta_i [rad]. "
            + (
                "Encoder readings are qa_i = theta_i + chain{i}_encoder_offset (custom "
                "numerics below) [rad]. "
                if any(c.encoder_offset != 0.0 for c in p.chains)
                else ""
            )
        )
    )
    if any(c.encoder_offset != 0.0 for c in p.chains):
        custom = ET.SubElement(root, "custom")
        for i, c in enumerate(p.chains, start=1):
            ET.SubElement(
                custom, "numeric", name=f"chain{i}_encoder_offset", data=_f(c.encoder_offset)
            )
    world = _preamble(root, options, options.gravity, qe, type="hinge")
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        pos=_vec(qe[0], qe[1], -0.03),
        size="1 1 0.01",
        rgba="0.85 0.85 0.85 1",
    )
    for i, c in enumerate(p.chains, start=1):
        k = i - 1
        ET.SubElement(
            world,
            "geom",
            name=f"base{i}",
            type="cylinder",
            pos=_vec(c.base[0], c.base[1], -0.015),
            size="0.02 0.015",
            rgba="0.3 0.3 0.3 1",
        )
        if gears[k] is not None:  # the motor side of a compliant transmission
            mb = ET.SubElement(
                world,
                "body",
                name=f"chain{i}_motor",
                pos=_vec(c.base[0], c.base[1], 0.0),
                euler=_vec(0.0, 0.0, qa[k]),
            )
            jm = {"name": f"chain{i}_motor", "ref": _f(qa[k]), "armature": _f(c.rotor_inertia)}
            if joint_friction == "native":
                jm["damping"] = _f(c.viscous_friction)
                jm["frictionloss"] = _f(c.coulomb_friction)
            ET.SubElement(mb, "joint", **jm)
            ET.SubElement(
                mb,
                "inertial",
                pos="0 0 0",
                mass=_f(MIN_INERTIA),
                diaginertia=_vec(MIN_INERTIA, MIN_INERTIA, MIN_INERTIA),
            )
        ja = {"name": f"chain{i}_active", "ref": _f(qa[k]), "armature": _f(c.rotor_inertia)}
        if joint_friction == "native":
            ja["damping"] = _f(c.viscous_friction)
            ja["frictionloss"] = _f(c.coulomb_friction)
        if gears[k] is not None:  # rotor and friction are the motor's
            ja = {"name": f"chain{i}_active", "ref": _f(qa[k])}
        a = _link_body(
            world, _vec(c.base[0], c.base[1], 0.0), qa[k], ja,
            c.active_com, c.active_mass, c.active_inertia, c.active_length, 0, "0.008",
            "0.2 0.45 0.8 1",
        )  # fmt: skip
        b = _link_body(
            a, _vec(c.active_length, 0, 0), qb[k], {"name": f"chain{i}_passive", "ref": _f(qb[k])},
            c.passive_com, c.passive_mass, c.passive_inertia, c.passive_length, 0.01, "0.006",
            "0.3 0.7 0.4 1",
        )  # fmt: skip
        ET.SubElement(b, "site", name=f"chain{i}_tip", pos=_vec(c.passive_length, 0, 0))
        if i == 1:
            e = ET.SubElement(b, "body", name="effector", pos=_vec(c.passive_length, 0, 0))
            if p.end_effector_mass > 0:
                ET.SubElement(
                    e,
                    "inertial",
                    pos="0 0 0",
                    mass=_f(p.end_effector_mass),
                    diaginertia=_vec(MIN_INERTIA, MIN_INERTIA, MIN_INERTIA),
                )
            ET.SubElement(
                e, "geom", type="sphere", pos="0 0 0.02", size="0.012", rgba="0.9 0.2 0.2 1"
            )
            ET.SubElement(e, "site", name="effector", pos="0 0 0", size="0.004")

    closures = [(f"closure{i}", "chain1_tip", f"chain{i}_tip") for i in range(2, p.n + 1)]
    actuated = [
        f"chain{i}_motor" if gears[i - 1] is not None else f"chain{i}_active"
        for i in range(1, p.n + 1)
    ]
    qpos = np.concatenate(
        [([qa[k]] if gears[k] is not None else []) + [qa[k], qb[k]] for k in range(p.n)]
    )
    return _closing(
        root, options, closures, actuated, qpos, extra=lambda r: _gear_tendons(r, gears)
    )


def _gear_tendons(root, gears) -> None:
    """The compliant transmissions' springs: a fixed tendon ``motor - link`` per chain
    with a gear (``gears[k] = (stiffness, damping)`` or None), written after the closures."""
    if not any(g is not None for g in gears):
        return
    tendon = ET.SubElement(root, "tendon")
    for i, g in enumerate(gears, start=1):
        if g is None:
            continue
        fx = ET.SubElement(
            tendon,
            "fixed",
            name=f"chain{i}_gear",
            stiffness=_f(g[0]),
            damping=_f(g[1]),
            springlength="0",
        )
        ET.SubElement(fx, "joint", joint=f"chain{i}_motor", coef="1")
        ET.SubElement(fx, "joint", joint=f"chain{i}_active", coef="-1")


def _link_body(parent, pos, angle, joint, com, mass, inertia, length, z, size, rgba):
    """A chain link as a body under ``parent`` at ``pos`` turned by ``angle`` [rad], named
    as its hinge (``joint``: the hinge's attributes): the inertial (centre of mass ``com``
    [m] along the link, ``mass`` [kg], ``inertia`` [kg m^2] floored at MIN_INERTIA) and a
    capsule of ``length`` [m] at height ``z`` [m]. Returns the body."""
    body = ET.SubElement(parent, "body", name=joint["name"], pos=pos, euler=_vec(0.0, 0.0, angle))
    ET.SubElement(body, "joint", **joint)
    i = max(inertia, MIN_INERTIA)
    ET.SubElement(body, "inertial", pos=_vec(com, 0, 0), mass=_f(mass), diaginertia=_vec(i, i, i))
    ET.SubElement(
        body, "geom", type="capsule", fromto=_vec(0, 0, z, length, 0, z), size=size, rgba=rgba
    )
    return body


def _mjcf_gear(chain):
    """``(stiffness, damping)`` of ``chain``'s transmission for the export, None without
    one; refuses what a linear tendon spring cannot be."""
    t = getattr(chain, "transmission", None)
    if t is None:
        return None
    if len(t.stiffness) > 1:
        raise ParameterError(
            "gear_torque_breaks",
            list(t.torque_breaks),
            "the MJCF export writes one-slope transmissions only (MuJoCo's tendon spring "
            "is linear): give one gear_stiffness",
        )
    if t.backlash > 0:
        raise ParameterError(
            "backlash",
            t.backlash,
            "the MJCF export writes transmissions without play (MuJoCo's tendon spring "
            "has no dead zone): backlash = 0",
        )
    return t.stiffness[0], t.damping


def tip_sites(model, n: int) -> np.ndarray:
    """Site ids (n,) of the chains' tips ``chain{i}_tip``."""
    mujoco = require_mujoco()
    return np.array(
        [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"chain{i}_tip")
            for i in range(1, n + 1)
        ]
    )


def tip_separation(site_xpos: np.ndarray, sites: np.ndarray) -> float:
    """Largest distance [m] between any two of the given sites."""
    x = site_xpos[sites]
    d = x[:, None, :] - x[None, :, :]
    return float(np.sqrt(np.max(np.sum(d * d, axis=-1))))


def check_assembled(model, n: int, name: str = "mechanism", key: str = "assembled") -> float:
    """Put ``model`` at its keyframe ``key``, and return the largest tip separation [m];
    raise :class:`MujocoAssemblyError` if it exceeds :data:`ASSEMBLY_TOLERANCE` (an open
    loop)."""
    mujoco = require_mujoco()
    data = mujoco.MjData(model)
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, key)
    if kid < 0:
        raise MujocoAssemblyError(f"{name}: the model has no keyframe '{key}'")
    mujoco.mj_resetDataKeyframe(model, data, kid)
    mujoco.mj_kinematics(model, data)
    r = tip_separation(data.site_xpos, tip_sites(model, n))
    if not r <= ASSEMBLY_TOLERANCE:
        raise MujocoAssemblyError(
            f"{name}: the loops are open at keyframe '{key}' (chain tips {r:.3g} m apart, "
            f"more than {ASSEMBLY_TOLERANCE:g} m)"
        )
    return r


def compile_mechanism(
    mechanism: Mechanism,
    options: MjcfOptions | None = None,
    *,
    qe=None,
    joint_friction: str = "none",
):
    """``(model, xml)``: the compiled ``mujoco.MjModel`` of ``mechanism`` and its MJCF
    text, checked to be assembled at its keyframe."""
    require_mujoco()
    if getattr(mechanism, "task", "point") == "platform":
        return compile_platform(mechanism, options, qe=qe, joint_friction=joint_friction)
    xml = mechanism_to_mjcf(mechanism, options, qe=qe, joint_friction=joint_friction)
    model = compile_mjcf(xml)
    check_assembled(model, mechanism.n, f"mechanism '{mechanism.name}'")
    return model, xml
