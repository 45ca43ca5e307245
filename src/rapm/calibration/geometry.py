"""The geometric error model: per chain ``theta_i = (x_Ai, y_Ai, l1_i, l2_i, o_i)``.

``o_i`` is the encoder zero offset (``qa_i = link angle + o_i``, see
:mod:`rapm.model.layout`). The vector ``theta`` (5n,) is chain-major; the metric the
identifiability analysis uses is ``u = W theta`` with ``W = diag(1, 1, 1, 1, L)`` per
chain, ``L`` the mean active link length: an offset is weighed by the arc it moves
the elbow through, so every component of ``u`` is in metres.

Derivatives (closed form, checked against finite differences in the tests). With the
tip ``O`` held fixed, ``A + l1 u(t) + l2 u(phi) = O`` (``u(a) = [cos a, sin a]``,
``t`` the link angle) differentiated and projected on ``u(phi)`` gives

    d t = -(u(phi) . dA + cos(phi - t) d l1 + d l2) / (l1 sin(phi - t)),

so ``dIK_i/d theta_i = [-cos phi, -sin phi, -cos(phi - t), -1] / (l1 sin(phi - t))``
and ``dIK_i/d o_i = 1``; the rows of ``S`` are ``u(phi) / (l1 sin(phi - t))``.

Gauge (derived in docs/calibration.md, verified by the SVD): encoder readings do not
change under (i, ii) a common translation of every base, (iii) a common scale of every
base coordinate and length about the origin, and (iv) a rotation of every base about
the origin by ``a`` with every offset changed by ``-a``. :func:`gauge_directions`
gives these four directions at ``theta``; :func:`apply_gauge` the finite transform.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.parameters import MechanismParameters

NPAR = 5  # per chain
FIELDS = ("base_x", "base_y", "active_length", "passive_length", "encoder_offset")
UNITS = ("m", "m", "m", "m", "rad")
GAUGE_NAMES = ("translation_x", "translation_y", "scale", "rotation_with_common_offset")


def names(n: int) -> list[str]:
    """Parameter names ``chain{i}.{field}`` in the order of ``theta``."""
    return [f"chain{i + 1}.{f}" for i in range(n) for f in FIELDS]


def vector(params: MechanismParameters) -> np.ndarray:
    """``theta`` (5n,) of a mechanism [m, m, m, m, rad per chain]."""
    return np.array(
        [
            v
            for c in params.chains
            for v in (c.base[0], c.base[1], c.active_length, c.passive_length, c.encoder_offset)
        ]
    )


def with_vector(params: MechanismParameters, theta, name: str | None = None) -> MechanismParameters:
    """``params`` with the geometry ``theta`` (validated again by the records)."""
    th = np.asarray(theta, dtype=float).reshape(params.n, NPAR)
    chains = tuple(
        c.replace(
            base=(float(t[0]), float(t[1])),
            active_length=float(t[2]),
            passive_length=float(t[3]),
            encoder_offset=float(math.atan2(math.sin(t[4]), math.cos(t[4]))),
            active_com=min(c.active_com, float(t[2])),
            passive_com=min(c.passive_com, float(t[3])),
        )
        for c, t in zip(params.chains, th, strict=True)
    )
    out = params.replace(chains=chains)
    return out.replace(name=name) if name else out


def packed_with(P: np.ndarray, theta) -> np.ndarray:
    """A writable copy of the packed array ``P`` with the geometry ``theta`` (no record
    validation: for the optimiser's inner loop)."""
    from ..model.layout import AX, AY, L1, L2, OFF

    Q = np.array(P, dtype=float, copy=True)
    th = np.asarray(theta, dtype=float).reshape(P.shape[0], NPAR)
    Q[:, AX], Q[:, AY], Q[:, L1], Q[:, L2], Q[:, OFF] = th.T
    return Q


def metric(params: MechanismParameters) -> np.ndarray:
    """The diagonal of ``W`` (5n,): 1 for lengths, the mean active length for offsets."""
    L = float(np.mean([c.active_length for c in params.chains]))
    return np.tile([1.0, 1.0, 1.0, 1.0, L], params.n)


def gauge_directions(theta) -> np.ndarray:
    """The four gauge directions (5n, 4) in ``theta`` coordinates at ``theta``: columns
    translation x, translation y, scale (``d theta = theta`` on positions and lengths),
    rotation (``dA = J A``, ``d o = -1``)."""
    th = np.asarray(theta, dtype=float).reshape(-1, NPAR)
    n = th.shape[0]
    G = np.zeros((n, NPAR, 4))
    G[:, 0, 0] = 1.0
    G[:, 1, 1] = 1.0
    G[:, :4, 2] = th[:, :4]
    G[:, 0, 3] = -th[:, 1]
    G[:, 1, 3] = th[:, 0]
    G[:, 4, 3] = -1.0
    return G.reshape(n * NPAR, 4)


def apply_gauge(theta, g) -> np.ndarray:
    """The finite gauge transform ``g = (tx, ty, log_scale, angle)`` of ``theta``:
    ``A -> s R(a) A + t``, ``l -> s l``, ``o -> o - a``. Encoder readings of every
    pose are the same for both (at the transformed pose ``s R(a) O + t``)."""
    th = np.array(theta, dtype=float).reshape(-1, NPAR)
    tx, ty, ls, a = g
    s = math.exp(ls)
    c, sn = math.cos(a), math.sin(a)
    x, y = th[:, 0].copy(), th[:, 1].copy()
    th[:, 0] = s * (c * x - sn * y) + tx
    th[:, 1] = s * (sn * x + c * y) + ty
    th[:, 2:4] *= s
    th[:, 4] -= a
    return th.reshape(-1)


def align_gauge(theta_from, theta_to, w) -> tuple[np.ndarray, np.ndarray]:
    """The gauge transform of ``theta_from`` closest to ``theta_to`` in the metric ``w``
    (Gauss-Newton on the 4 gauge parameters); returns ``(transformed, g)``."""
    from scipy.optimize import least_squares

    def res(g):
        d = apply_gauge(theta_from, g) - theta_to
        d[4::NPAR] = np.arctan2(np.sin(d[4::NPAR]), np.cos(d[4::NPAR]))
        return w * d

    sol = least_squares(res, np.zeros(4), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return apply_gauge(theta_from, sol.x), sol.x
