"""MJCF generation for a :class:`~rapm.mechanism.PlatformMechanism`.

The model (names in brackets; ``i`` counts chains from 1):

* the platform is the body ``platform`` with three joints, ``platform_x`` and
  ``platform_y`` (slides along the world's x and y) and ``platform_phi`` (a hinge about
  z through the platform frame's origin), so that ``qpos[:3]`` is the pose ``[px, py,
  phi]`` itself; its ``<inertial>`` carries the platform's mass, COM and inertia; the
  sites ``platform_att{i}`` are the attachments ``c_i``;
* chain ``i``, by kind:

  - RRR: body ``chain{i}_active`` at ``A_i`` with the hinge ``chain{i}_active``
    (absolute link angle; the reflected rotor inertia as its ``armature``), its child
    ``chain{i}_passive`` at the elbow with the hinge ``chain{i}_passive`` (relative angle
    ``psi - t``), the site ``chain{i}_tip`` at the link's end;
  - PRR: body ``chain{i}_slider`` on the guide with the slide ``chain{i}_slider``
    (position ``s`` along the guide from ``A_i``; the slider's mass), its child
    ``chain{i}_passive`` with the hinge ``chain{i}_passive`` (angle ``psi - alpha``
    relative to the guide), the site ``chain{i}_tip``;
  - RPR: body ``chain{i}_cylinder`` at ``A_i`` with the hinge ``chain{i}_leg_angle``
    (absolute angle ``beta``), its child ``chain{i}_rod`` with the slide
    ``chain{i}_leg`` (length ``rho``), the site ``chain{i}_tip`` at the rod's end;

* every loop is closed by the ``<connect>`` ``closure{i}`` between the sites
  ``chain{i}_tip`` and ``platform_att{i}`` (the site form, as for the point machine);
* one ``<motor>`` ``motor{i}`` (gear 1: N m on a hinge, N on a slide) per actuated joint;
* the frames are written at an assembled pose (default ``home``) with every joint's
  ``ref`` equal to its value there, so ``qpos0`` and the keyframe ``assembled`` are that
  pose; the machine's in-plane ``gravity`` is MuJoCo's gravity.

Friction (``joint_friction``): ``"none"`` (default; the MuJoCo plant then applies the
model's friction law itself, as the point machine's plant does), or ``"native"``: on
each actuated joint MuJoCo's ``damping`` = the viscous coefficient (N m s/rad, N s/m)
and ``frictionloss`` = the Coulomb level (N m, N) -- MuJoCo's dry friction is a soft
constraint, with no tanh smoothing and no Stribeck term (a Stribeck term of the
machine is not written, as for the point machine's export; the MuJoCo plant refuses
``friction="native"`` on such a machine), so the file shows friction in MuJoCo's own
viewer; it equals rapm's law only in the limit smoothing -> 0 without a Stribeck term.
Contacts are disabled. The closure stiffness, step and integrator are
:class:`~rapm.mujoco.mjcf.MjcfOptions`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from ..errors import ParameterError, WorkspaceError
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


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def joint_values(mechanism, qe, dqe=None) -> tuple[np.ndarray, np.ndarray]:
    """``(qpos, qvel)`` of the exported model at the pose ``qe`` (3,) moving at ``dqe``
    (3,) (default at rest): the platform's three joints, then each chain's two joints in
    the order of the module docstring. Passive hinge values are wrapped to (-pi, pi]."""
    qe = np.asarray(qe, dtype=float)
    dqe = np.zeros(3) if dqe is None else np.asarray(dqe, dtype=float)
    theta = mechanism.chain_coordinates(qe)
    S_rows = np.zeros((mechanism.n, 2))
    if np.any(dqe):
        from ..mechanism.kernels import platform as _kin

        S_rows = _kin.chain_rates(_kin.kinematics(mechanism.params, qe), dqe)
    qpos = [*qe]
    qvel = [*dqe]
    for i, c in enumerate(mechanism.params.chains):
        (a, b), (da, db) = theta[i], S_rows[i]
        if c.kind == "RRR":
            qpos += [a, _wrap(b - a)]
            qvel += [da, db - da]
        elif c.kind == "PRR":
            qpos += [a, _wrap(b - c.axis_angle)]
            qvel += [da, db]
        else:  # RPR: the hinge (beta) first, then the leg (rho)
            qpos += [b, a]
            qvel += [db, da]
    return np.array(qpos), np.array(qvel)


def platform_to_mjcf(
    mechanism, options: MjcfOptions | None = None, *, qe=None, joint_friction: str = "none"
) -> str:
    """The MJCF text of the platform machine ``mechanism`` (see the module docstring)."""
    options = MjcfOptions() if options is None else options
    if joint_friction not in JOINT_FRICTION:
        raise ParameterError("joint_friction", joint_friction, f"must be one of {JOINT_FRICTION}")

    def native(c) -> dict:
        if joint_friction != "native":
            return {}
        return {
            "damping": _f(c.viscous_friction),
            "frictionloss": _f(c.coulomb_friction),
        }

    qe = mechanism.home if qe is None else np.asarray(qe, dtype=float)
    if qe.shape != (3,) or not np.all(np.isfinite(qe)):
        raise ParameterError("qe", qe, "must be a pose of 3 finite numbers [px, py, phi]")
    try:
        theta = mechanism.chain_coordinates(qe)
    except WorkspaceError as exc:
        raise MujocoAssemblyError(
            f"mechanism '{mechanism.name}' cannot be assembled at its keyframe: {exc}"
        ) from None
    qpos, _ = joint_values(mechanism, qe)
    p = mechanism.params
    pl = p.platform

    root = ET.Element("mujoco", model=p.name)
    root.append(
        ET.Comment(
            f" generated by rapm from platform mechanism '{p.name}' ({p.n} chains: "
            f"{', '.join(p.kinds)}); source: {p.source or 'n/a'}. qpos[:3] = the pose "
            "[px, py, phi] (m, m, rad). "
        )
    )
    world = _preamble(root, options, (p.gravity[0], p.gravity[1], options.gravity[2]), qe)
    # the platform: slides along the world axes (written in its rotated frame), a hinge
    c0, s0 = math.cos(qe[2]), math.sin(qe[2])
    body = ET.SubElement(
        world, "body", name="platform", pos=_vec(qe[0], qe[1], 0.02), euler=_vec(0, 0, qe[2])
    )
    ET.SubElement(
        body, "joint", name="platform_x", type="slide", axis=_vec(c0, -s0, 0), ref=_f(qe[0])
    )
    ET.SubElement(
        body, "joint", name="platform_y", type="slide", axis=_vec(s0, c0, 0), ref=_f(qe[1])
    )
    ET.SubElement(body, "joint", name="platform_phi", type="hinge", ref=_f(qe[2]))
    ip = max(pl.inertia, MIN_INERTIA)
    ET.SubElement(
        body,
        "inertial",
        pos=_vec(pl.com[0], pl.com[1], 0),
        mass=_f(pl.mass),
        diaginertia=_vec(ip, ip, ip),
    )
    for i, c in enumerate(p.chains, start=1):
        ET.SubElement(
            body,
            "geom",
            type="capsule",
            fromto=_vec(0, 0, 0, c.attachment[0], c.attachment[1], 0),
            size="0.006",
            rgba="0.9 0.2 0.2 1",
        )
        ET.SubElement(body, "site", name=f"platform_att{i}", pos=_vec(*c.attachment, -0.02))

    actuated = []  # the actuated joint of each chain, in order
    for i, c in enumerate(p.chains, start=1):
        k = i - 1
        a, b = theta[k]
        A = np.asarray(c.base, dtype=float)
        ET.SubElement(
            world,
            "geom",
            name=f"base{i}",
            type="cylinder",
            pos=_vec(A[0], A[1], -0.015),
            size="0.02 0.015",
            rgba="0.3 0.3 0.3 1",
        )
        if c.kind == "RRR":
            b1 = ET.SubElement(
                world, "body", name=f"chain{i}_active", pos=_vec(A[0], A[1], 0), euler=_vec(0, 0, a)
            )
            ET.SubElement(
                b1,
                "joint",
                name=f"chain{i}_active",
                type="hinge",
                ref=_f(a),
                armature=_f(c.rotor_inertia),
                **native(c),
            )
            _inertial(b1, c.active_com, c.active_mass, c.active_inertia)
            _link(b1, c.active_length, "0.2 0.45 0.8 1")
            b2 = ET.SubElement(
                b1,
                "body",
                name=f"chain{i}_passive",
                pos=_vec(c.active_length, 0, 0),
                euler=_vec(0, 0, qpos[3 + 2 * k + 1]),
            )
            ET.SubElement(
                b2, "joint", name=f"chain{i}_passive", type="hinge", ref=_f(qpos[3 + 2 * k + 1])
            )
            _inertial(b2, c.passive_com, c.passive_mass, c.passive_inertia)
            _link(b2, c.passive_length, "0.3 0.7 0.4 1")
            ET.SubElement(b2, "site", name=f"chain{i}_tip", pos=_vec(c.passive_length, 0, 0))
            actuated.append(f"chain{i}_active")
        elif c.kind == "PRR":
            ua = np.array([math.cos(c.axis_angle), math.sin(c.axis_angle)])
            Bp = A + a * ua
            ET.SubElement(
                world,
                "geom",
                type="capsule",
                fromto=_vec(*(A + c.stroke[0] * ua), -0.01, *(A + c.stroke[1] * ua), -0.01),
                size="0.004",
                rgba="0.5 0.5 0.5 1",
            )
            b1 = ET.SubElement(
                world,
                "body",
                name=f"chain{i}_slider",
                pos=_vec(Bp[0], Bp[1], 0),
                euler=_vec(0, 0, c.axis_angle),
            )
            ET.SubElement(
                b1,
                "joint",
                name=f"chain{i}_slider",
                type="slide",
                axis="1 0 0",
                ref=_f(a),
                **native(c),
            )
            _inertial(b1, 0.0, c.slider_mass, 0.0)
            ET.SubElement(b1, "geom", type="box", size="0.02 0.012 0.008", rgba="0.2 0.45 0.8 1")
            rel = qpos[3 + 2 * k + 1]
            b2 = ET.SubElement(
                b1, "body", name=f"chain{i}_passive", pos="0 0 0", euler=_vec(0, 0, rel)
            )
            ET.SubElement(b2, "joint", name=f"chain{i}_passive", type="hinge", ref=_f(rel))
            _inertial(b2, c.passive_com, c.passive_mass, c.passive_inertia)
            _link(b2, c.passive_length, "0.3 0.7 0.4 1")
            ET.SubElement(b2, "site", name=f"chain{i}_tip", pos=_vec(c.passive_length, 0, 0))
            actuated.append(f"chain{i}_slider")
        else:  # RPR: theta = (rho, beta)
            rho, beta = a, b
            b1 = ET.SubElement(
                world,
                "body",
                name=f"chain{i}_cylinder",
                pos=_vec(A[0], A[1], 0),
                euler=_vec(0, 0, beta),
            )
            ET.SubElement(b1, "joint", name=f"chain{i}_leg_angle", type="hinge", ref=_f(beta))
            _inertial(b1, c.cylinder_com, c.cylinder_mass, c.cylinder_inertia)
            _link(b1, c.stroke[0], "0.2 0.45 0.8 1", size="0.012")
            b2 = ET.SubElement(b1, "body", name=f"chain{i}_rod", pos=_vec(rho, 0, 0))
            ET.SubElement(
                b2,
                "joint",
                name=f"chain{i}_leg",
                type="slide",
                axis="1 0 0",
                ref=_f(rho),
                **native(c),
            )
            _inertial(b2, -c.rod_com, c.rod_mass, c.rod_inertia)
            ET.SubElement(
                b2,
                "geom",
                type="capsule",
                fromto=_vec(-c.stroke[0], 0, 0.004, 0, 0, 0.004),
                size="0.006",
                rgba="0.3 0.7 0.4 1",
            )
            ET.SubElement(b2, "site", name=f"chain{i}_tip", pos="0 0 0")
            actuated.append(f"chain{i}_leg")
    closures = [(f"closure{i}", f"chain{i}_tip", f"platform_att{i}") for i in range(1, p.n + 1)]
    return _closing(root, options, closures, actuated, qpos)


def _inertial(body, com: float, mass: float, inertia: float) -> None:
    i = max(inertia, MIN_INERTIA)
    ET.SubElement(
        body,
        "inertial",
        pos=_vec(com, 0, 0),
        mass=_f(max(mass, MIN_INERTIA)),
        diaginertia=_vec(i, i, i),
    )


def _link(body, length: float, rgba: str, size: str = "0.008") -> None:
    ET.SubElement(
        body, "geom", type="capsule", fromto=_vec(0, 0, 0, length, 0, 0), size=size, rgba=rgba
    )


def closure_gap(model, data, n: int) -> float:
    """Largest distance [m] between a chain's tip and its platform attachment."""
    gaps = [
        np.linalg.norm(data.site(f"chain{i}_tip").xpos - data.site(f"platform_att{i}").xpos)
        for i in range(1, n + 1)
    ]
    return float(max(gaps))


def compile_platform(
    mechanism, options: MjcfOptions | None = None, *, qe=None, joint_friction: str = "none"
):
    """``(model, xml)``: the compiled ``mujoco.MjModel`` and its MJCF text, checked to
    be closed at its keyframe (every tip within 1e-9 m of its attachment)."""
    mujoco = require_mujoco()
    xml = platform_to_mjcf(mechanism, options, qe=qe, joint_friction=joint_friction)
    model = compile_mjcf(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    gap = closure_gap(model, data, mechanism.n)
    if not gap <= ASSEMBLY_TOLERANCE:
        raise MujocoAssemblyError(
            f"mechanism '{mechanism.name}': the loops are open at the keyframe (a tip "
            f"{gap:.3g} m from its attachment)"
        )
    return model, xml
