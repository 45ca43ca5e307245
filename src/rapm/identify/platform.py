"""Identification on a platform machine: inertial base parameters (platform mass,
first moments and inertia, each chain's constants) and each chain's friction, from
the task-space balance ``Yi pi + Yf theta_f = S^T tau`` (3 equations per sample,
:mod:`.platform_regressor`), by the point machine's weighted least squares
(:func:`rapm.identify.friction.fit`).

Base parameters (derived in docs/identification.md, section 8, checked by the
numerical reduction in the tests). A point mass ``m`` at the attachment ``C_i``, carried
by chain ``i``'s distal body, moves exactly as the same mass fixed on the platform at
``c_i``. It changes chain ``i``'s constants by ``m (l1^2, l2^2, l1 l2)`` (RRR ``J1, J2,
h``; with gravity also ``k1, k2`` by ``m (l1, l2)``), ``m (1, l, l^2)`` (PRR ``ms, hl,
J2``) or ``m`` (RPR ``mr``: the rod's tip), and the platform's by ``m (1, c_ix, c_iy,
|c_i|^2)`` (``mp, mp c_x, mp c_y, I_O``). Their difference is in the null space of
``Yi`` for every motion: one direction per chain, ``n`` in all, and the numerical
reduction finds no other for the shipped presets. :func:`find_platform_base_parameters`
keeps the platform's four constants and drops one constant per chain (RRR and PRR
``J2``, RPR ``mr``), so the base parameters are, for example on an RRR chain,

    J1_i - (l1/l2)^2 J2_i,   h_i - (l1/l2) J2_i,   and   mp + sum_i J2_i / l2_i^2, ...

(the platform's constants absorb each chain's tip mass).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ParameterError, RapmError
from .differentiate import Differentiator
from .friction import DEFAULT_DEADBAND, TORQUE_TIMINGS, Identification, fit, select_samples
from .inertial import BaseParameters, IdentificationError
from .logs import Log, LogError
from .platform_excitation import (
    PoseSumOfSines,
    check_pose_excitation,
    pose_excitation,
    pose_synthetic_log,
)
from .platform_regressor import (
    UNITS,
    friction_names,
    has_gravity,
    inertial_names,
    inertial_vector,
    regressor_rows,
)

#: Per chain kind, the constant the base reduction drops (the tip-mass direction).
DEPENDENT = {"RRR": "J2", "PRR": "J2", "RPR": "mr"}
#: The rate units of the actuated coordinates per chain kind.
RATE_UNITS = {"RRR": "rad/s", "PRR": "m/s", "RPR": "m/s"}
#: Default deadband of prismatic chains [m/s] (the revolute one is ``deadband`` [rad/s]).
DEFAULT_LINEAR_DEADBAND = 0.005


def deadbands(mechanism, deadband: float, linear_deadband: float) -> np.ndarray:
    """Per chain deadband (n,): ``deadband`` [rad/s] for RRR chains,
    ``linear_deadband`` [m/s] for PRR and RPR chains."""
    return np.array(
        [deadband if k == "RRR" else linear_deadband for k in mechanism.params.kinds], dtype=float
    )


def rate_units(mechanism) -> list[str]:
    return [RATE_UNITS[k] for k in mechanism.params.kinds]


# ------------------------------------------------------------------ base parameters
def rich_poses(mechanism, samples: int, rng: np.random.Generator):
    """``samples`` random states ``(qe, dqe, ddqe)`` near home inside the workspace
    (transmission >= 0.2, scale-aware condition <= 20); seeded by ``rng``."""
    home = mechanism.home
    L = mechanism.characteristic_length()
    span = np.array([0.5 * L, 0.5 * L, 0.3])
    qe = []
    tries = 0
    while len(qe) < samples:
        tries += 1
        if tries > 200 * samples:
            raise IdentificationError(
                f"mechanism '{mechanism.name}': too few poses near home inside the workspace"
            )
        x = home + rng.uniform(-1.0, 1.0, 3) * span
        if mechanism.in_workspace(x, min_transmission=0.2, max_condition=20.0):
            qe.append(x)
    qe = np.array(qe)
    return qe, rng.normal(size=(samples, 3)), rng.normal(size=(samples, 3)) * 5.0


def find_platform_base_parameters(
    mechanism, samples: int = 200, seed: int = 0, rtol: float = 1e-9
) -> BaseParameters:
    """Numerical base-parameter reduction of a platform machine's ``Yi``.

    Stacks ``Yi`` over ``samples`` seeded random states near home, normalises its
    columns and keeps, in the order platform constants, each chain's constants but
    :data:`DEPENDENT`, then the :data:`DEPENDENT` ones, each column that raises the rank
    (singular values above ``rtol`` times the largest); the others are expressed by least
    squares in the kept ones (module docstring).
    """
    params = mechanism.params
    rng = np.random.default_rng(seed)
    qe, dqe, ddqe = rich_poses(mechanism, samples, rng)
    Yi, _, _, _, bad = regressor_rows(params, qe, dqe, ddqe)
    if bad >= 0:  # pragma: no cover - the poses were checked
        raise IdentificationError("random state left the workspace")
    names = inertial_names(params)
    p = len(names)
    Y = Yi.reshape(3 * samples, p)
    scale = np.linalg.norm(Y, axis=0)
    Ys = Y / np.where(scale > 0, scale, 1.0)
    last = {f"{DEPENDENT[c.kind]}_{i + 1}" for i, c in enumerate(params.chains)}
    order = [j for j in range(p) if names[j] not in last] + [
        j for j in range(p) if names[j] in last
    ]
    keep: list[int] = []
    for j in order:
        if scale[j] == 0.0:
            continue
        trial = [*keep, j]
        sv = np.linalg.svd(Ys[:, trial], compute_uv=False)
        if sv[-1] > rtol * sv[0] * np.sqrt(len(trial)):
            keep = trial
    keep.sort()
    dep = [j for j in range(p) if j not in keep]
    if dep:
        K, *_ = np.linalg.lstsq(Y[:, keep], Y[:, dep], rcond=None)
        K[np.abs(K) < 1e-9 * max(1.0, np.abs(K).max())] = 0.0
    else:
        K = np.zeros((len(keep), 0))
    base_names = []
    for a, j in enumerate(keep):
        s = names[j]
        for b, d in enumerate(dep):
            if K[a, b] != 0.0:
                s += f" {'+' if K[a, b] > 0 else '-'} {abs(K[a, b]):.6g} {names[d]}"
        base_names.append(s)
    return BaseParameters(tuple(names), tuple(keep), tuple(dep), K, tuple(base_names))


def nominal_platform_inertial(mechanism) -> np.ndarray:
    """``pi`` of ``mechanism`` (:func:`.platform_regressor.inertial_vector`)."""
    return inertial_vector(mechanism.params)


def _record(chain: int | None, what: str, make):
    try:
        return make()
    except (ParameterError, ValueError) as exc:
        where = "platform" if chain is None else f"chain {chain + 1}"
        raise IdentificationError(f"{where}: identified {what} is not realisable: {exc}") from None


def apply_platform_inertial(params, pi: np.ndarray):
    """Platform machine parameters whose inertial constants are ``pi``.

    Platform: ``mass = mp``, ``com = (mp c_x, mp c_y) / mp``, ``inertia = I_O - mp |c|^2``
    (about the COM). RRR chains as the point machine (:func:`.inertial.apply_inertial`:
    ``h`` sets the passive COM, ``J2`` the passive inertia, ``J1`` the rotor inertia;
    with gravity ``k1`` the active COM, ``k2`` is reported only); PRR chains: ``hl``
    sets the passive COM, ``J2`` its inertia, ``ms`` the slider mass (``ms - m_link``);
    RPR chains: ``mr`` the rod mass, ``hr`` its COM (``hr / mr``), ``J0`` the cylinder's
    inertia, with gravity ``kc`` the cylinder's COM. Every other field is kept. Raises
    :class:`IdentificationError` naming the platform or chain whose values are not
    physical (a mass <= 0, an inertia < 0, a COM off its link).
    """
    pi = np.asarray(pi, dtype=float)
    names = inertial_names(params)
    val = dict(zip(names, pi, strict=True))
    gravity = has_gravity(params)
    mp, mcx, mcy, Io = pi[:4]
    if not mp > 0:
        raise IdentificationError(f"platform: identified mass {mp:.4g} kg <= 0")
    com = (mcx / mp, mcy / mp)
    inertia = Io - mp * (com[0] ** 2 + com[1] ** 2)
    if inertia < 0:
        raise IdentificationError(
            f"platform: identified inertia about the COM I_O - mp |c|^2 = {inertia:.4g} kg m^2 < 0"
        )
    platform = _record(
        None,
        f"(mass, com, inertia) = ({mp:.4g}, {list(np.round(com, 6))}, {inertia:.4g})",
        lambda: params.platform.replace(mass=float(mp), com=com, inertia=float(inertia)),
    )
    chains = []
    for i, c in enumerate(params.chains):
        v = {k.rsplit("_", 1)[0]: x for k, x in val.items() if k.endswith(f"_{i + 1}")}
        if c.kind == "RRR":
            J1, J2, h = v["J1"], v["J2"], v["h"]
            l1 = c.active_length
            c1 = c.active_com
            if gravity:
                c1 = (v["k1"] - c.passive_mass * l1) / c.active_mass
            c2 = h / (c.passive_mass * l1)
            I2 = J2 - c.passive_mass * c2 * c2
            Jr = J1 - c.active_inertia - c.active_mass * c1 * c1 - c.passive_mass * l1 * l1
            what = f"(J1, J2, h) = ({J1:.4g}, {J2:.4g}, {h:.4g})"
            if I2 < 0 or Jr < 0:
                raise IdentificationError(
                    f"chain {i + 1}: identified inertia {what} is not realisable with the "
                    f"nominal masses: passive inertia J2 - m2 c2^2 = {I2:.4g}, rotor inertia "
                    f"J1 - I1 - m1 c1^2 - m2 l1^2 = {Jr:.4g} kg m^2 (both must be >= 0)"
                )
            chains.append(
                _record(
                    i,
                    what,
                    lambda c=c, c1=c1, c2=c2, I2=I2, Jr=Jr: c.replace(
                        active_com=float(c1),
                        passive_com=float(c2),
                        passive_inertia=float(I2),
                        rotor_inertia=float(Jr),
                    ),
                )
            )
        elif c.kind == "PRR":
            ms, hl, J2 = v["ms"], v["hl"], v["J2"]
            cl = hl / c.passive_mass
            I2 = J2 - c.passive_mass * cl * cl
            slider = ms - c.passive_mass
            what = f"(ms, hl, J2) = ({ms:.4g}, {hl:.4g}, {J2:.4g})"
            if I2 < 0 or not slider > 0:
                raise IdentificationError(
                    f"chain {i + 1}: identified {what} is not realisable with the nominal link "
                    f"mass: slider mass ms - m_link = {slider:.4g} kg (must be > 0), link "
                    f"inertia J2 - m c^2 = {I2:.4g} kg m^2 (must be >= 0)"
                )
            chains.append(
                _record(
                    i,
                    what,
                    lambda c=c, cl=cl, I2=I2, slider=slider: c.replace(
                        slider_mass=float(slider), passive_com=float(cl), passive_inertia=float(I2)
                    ),
                )
            )
        else:
            mr, hr, J0 = v["mr"], v["hr"], v["J0"]
            cc = c.cylinder_com
            if gravity:
                cc = v["kc"] / c.cylinder_mass if c.cylinder_mass > 0 else c.cylinder_com
            if not mr > 0:
                raise IdentificationError(f"chain {i + 1}: identified rod mass {mr:.4g} kg <= 0")
            cr = hr / mr
            Ic = J0 - c.cylinder_mass * cc * cc - c.rod_inertia - mr * cr * cr
            what = f"(mr, hr, J0) = ({mr:.4g}, {hr:.4g}, {J0:.4g})"
            if Ic < 0:
                raise IdentificationError(
                    f"chain {i + 1}: identified {what} is not realisable with the nominal "
                    f"cylinder and rod inertia: cylinder inertia J0 - m_c c_c^2 - I_r - m_r "
                    f"c_r^2 = {Ic:.4g} kg m^2 < 0"
                )
            chains.append(
                _record(
                    i,
                    what,
                    lambda c=c, mr=mr, cr=cr, Ic=Ic, cc=cc: c.replace(
                        rod_mass=float(mr),
                        rod_com=float(cr),
                        cylinder_inertia=float(Ic),
                        cylinder_com=float(cc),
                    ),
                )
            )
    return params.replace(platform=platform, chains=tuple(chains))


# ------------------------------------------------------------------ estimation
def platform_friction_vector(params) -> np.ndarray:
    """``theta_f = [F_c1..F_cn, F_v1..F_vn]`` of the file."""
    return np.array(
        [c.coulomb_friction for c in params.chains] + [c.viscous_friction for c in params.chains]
    )


def estimate_platform(
    mechanism,
    qe,
    dqe,
    ddqe,
    tau,
    *,
    t=None,
    inertial: bool = False,
    deadband: float = DEFAULT_DEADBAND,
    linear_deadband: float = DEFAULT_LINEAR_DEADBAND,
    hac_lags: int = 0,
    differentiator: str = "exact (given)",
    samples_total: int | None = None,
    prefilter=None,
    usable=None,
    rows=None,
) -> Identification:
    """:func:`rapm.identify.friction.estimate` for a platform machine.

    ``qe, dqe, ddqe`` (N, 3) [m, m, rad and rates], ``tau`` (N, n) [N m or N]. Samples
    with some ``|dqa_i|`` below its deadband (``deadband`` [rad/s] for RRR chains,
    ``linear_deadband`` [m/s] for PRR and RPR chains) are dropped; each joint must move
    both ways. With ``inertial=False`` the file's inertia is taken as known. ``rows``:
    the :func:`.platform_regressor.regressor_rows` of this motion, if already computed.
    """
    qe, dqe, ddqe = (np.ascontiguousarray(a, dtype=float) for a in (qe, dqe, ddqe))
    tau = np.ascontiguousarray(tau, dtype=float)
    params = mechanism.params
    N0 = qe.shape[0]
    t = np.arange(N0, dtype=float) if t is None else np.asarray(t, dtype=float)
    Yi, Yf, S, dqa, bad = regressor_rows(params, qe, dqe, ddqe) if rows is None else rows
    if bad >= 0:
        raise LogError(
            f"sample at t = {t[bad]:.6g} s: qe = {qe[bad].round(6).tolist()} (m, m, rad) is "
            "outside the workspace of this mechanism (wrong mechanism or joint offsets?)"
        )
    pi_nom = nominal_platform_inertial(mechanism)
    usable = np.ones(N0, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    StTau = np.einsum("kia,ki->ka", S, tau)
    y = StTau - np.einsum("kap,p->ka", Yi, pi_nom)
    if prefilter is not None:
        y = prefilter(StTau) - (StTau - y)
        StTau = prefilter(StTau)
        Yf = prefilter(Yf)
        tau = prefilter(tau)
    db = deadbands(mechanism, deadband, linear_deadband)
    keep = select_samples(dqa, usable, db, True, rate_units(mechanism))
    base = Yb = None
    if inertial:
        base = find_platform_base_parameters(mechanism)
        Yb = Yi[keep][:, :, list(base.independent)]
    return fit(
        S,
        Yf,
        Yb,
        y,
        StTau,
        tau,
        t,
        keep,
        base=base,
        inertial_nominal=pi_nom if inertial else None,
        hac_lags=hac_lags,
        deadband=deadband,
        differentiator=differentiator,
        samples_total=int(samples_total if samples_total is not None else N0),
    )


def platform_task_motion(mechanism, log: Log, differentiator: Differentiator):
    """``(keep, qe, dqe, ddqe)`` of a platform log: least-squares forward kinematics
    from all encoders (previous pose as the guess, phi continuous), then
    ``differentiator``; ``keep`` drops the filter's edges."""
    N = len(log)
    qe = np.empty((N, 3))
    guess = mechanism.home.copy()
    for k in range(N):
        try:
            sol = mechanism.forward_kinematics_lsq(log.qa[k], guess, tol=1e-13)
        except RapmError as exc:
            raise LogError(
                f"{log.source}: row {k + 1}: the actuated coordinates "
                f"{np.round(log.qa[k], 6).tolist()} do not assemble for mechanism "
                f"'{mechanism.name}' ({exc}; wrong mechanism, units or joint offsets?)"
            ) from None
        if np.max(np.abs(sol.inconsistency)) > 1e-2:
            raise LogError(
                f"{log.source}: row {k + 1}: the encoders disagree by "
                f"{np.max(np.abs(sol.inconsistency)):.3g} (rad or m) about the platform pose "
                "(wrong mechanism, units or joint offsets?)"
            )
        qe[k] = sol.qe
        guess = sol.qe
    dt = log.dt
    qf, dq, ddq = differentiator.apply(qe, dt)
    trim = differentiator.trim(dt)
    keep = np.zeros(N, dtype=bool)
    keep[trim : N - trim] = True
    return keep, qf, dq, ddq


def platform_plausibility(mechanism, source, qe, dqe, ddqe, tau, usable, dt, rows=None):
    """:func:`rapm.identify.plausibility.check_plausibility` for a platform machine:
    the logged ``S^T tau`` against the file's ``Yi pi + Yf theta_f`` on the logged
    motion (magnitude ratio and time shift). ``rows`` as in :func:`estimate_platform`."""
    from .plausibility import judge

    if rows is None:
        rows = regressor_rows(mechanism.params, qe, dqe, ddqe)
    with np.errstate(all="ignore"):
        Yi, Yf, S, _, bad = rows
        use = np.asarray(usable, dtype=bool).copy()
        if bad >= 0:
            use[bad:] = False
        model = np.einsum("kap,p->ka", Yi, nominal_platform_inertial(mechanism))
        model += np.einsum("kap,p->ka", Yf, platform_friction_vector(mechanism.params))
        measured = np.einsum("kia,ki->ka", S, tau)
    return judge(mechanism.name, source, measured[use], model[use], dt)


def identify_platform_log(
    mechanism,
    log: Log,
    *,
    differentiator: Differentiator | None = None,
    inertial: bool = False,
    deadband: float = DEFAULT_DEADBAND,
    linear_deadband: float = DEFAULT_LINEAR_DEADBAND,
    hac_lags: int | None = None,
    parallel: bool = True,
    torque_timing: str = "sampled",
    plausibility: bool = True,
) -> Identification:
    """:func:`rapm.identify.friction.identify_point_log` for a platform machine (same options;
    ``linear_deadband`` [m/s] for prismatic chains)."""
    if log.n != mechanism.n:
        raise LogError(
            f"{log.source}: the log has {log.n} joints, mechanism '{mechanism.name}' has "
            f"{mechanism.n}"
        )
    d = differentiator or Differentiator()
    dt = log.dt
    if len(log) < d.min_samples(dt):
        raise LogError(
            f"{log.source}: too few samples: {len(log)} rows, the filter ({d.name}) and its "
            f"edge trimming need at least {d.min_samples(dt)}"
        )
    if torque_timing not in TORQUE_TIMINGS:
        raise ParameterError("torque_timing", torque_timing, f"must be one of {TORQUE_TIMINGS}")
    tau = log.tau
    if torque_timing == "zoh":
        tau = tau.copy()
        tau[1:] = 0.5 * (log.tau[1:] + log.tau[:-1])
    keep, qe, dqe, ddqe = platform_task_motion(mechanism, log, d)
    keep[0] = False
    check = None
    rows = regressor_rows(mechanism.params, qe, dqe, ddqe)
    if plausibility:
        check = platform_plausibility(mechanism, log.source, qe, dqe, ddqe, tau, keep, dt, rows)
    lags = d.correlation_samples(dt) if hac_lags is None else int(hac_lags)
    result = estimate_platform(
        mechanism,
        qe,
        dqe,
        ddqe,
        tau,
        t=log.t,
        inertial=inertial,
        deadband=deadband,
        linear_deadband=linear_deadband,
        hac_lags=lags,
        differentiator=d.name + ("; torques and regressor parallel-filtered" if parallel else ""),
        samples_total=len(log),
        prefilter=(lambda x: d.lowpass(x, dt)) if parallel else None,
        usable=keep,
        rows=rows,
    )
    if check is not None:
        result = replace(result, plausibility=check.to_dict())
    return result


def platform_units(mechanism, result: Identification) -> dict:
    """The units of every reported quantity of a platform identification."""
    kinds = mechanism.params.kinds
    out = {
        "coulomb": ["N m" if k == "RRR" else "N" for k in kinds],
        "viscous": ["N m s/rad" if k == "RRR" else "N s/m" for k in kinds],
        "residual_rms": "N m or N (joint efforts projected on the range of S)",
    }
    if result.base is not None:
        out["inertial_constants"] = {
            nm: UNITS[nm.rsplit("_", 1)[0]] for nm in inertial_names(mechanism.params)
        }
    return out


__all__ = [
    "PoseSumOfSines",
    "apply_platform_inertial",
    "check_pose_excitation",
    "estimate_platform",
    "find_platform_base_parameters",
    "friction_names",
    "identify_platform_log",
    "nominal_platform_inertial",
    "pose_excitation",
    "pose_synthetic_log",
]
