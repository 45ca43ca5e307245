"""Is a log plausible for this mechanism? Checked before fitting anything to it.

A log can parse and still be wrong: torques in mN m or N cm instead of N m, torques
shifted in time against the angles, absurd magnitudes. Fitting such a log gives
confident nonsense, so :func:`check_plausibility` compares the logged torques with the
nominal model's inverse dynamics *on the logged motion* (task space,
``S^T tau`` against ``Me ddqe + Ce dqe + S^T f_a(dqa)`` with the model's nominal
friction), and refuses, in one line (:class:`~rapm.identify.logs.LogError`):

* a magnitude ratio (RMS over the usable samples) outside ``[1/max_ratio, max_ratio]``
  (default 10: a model whose friction or inertia is off by a few times passes, a unit
  error of 100 or 1000 does not), or a non-finite one;
* a time shift: the normalised cross-correlation of the two, summed over both task
  components, peaks at a lag of more than ``max_shift_samples`` (default 2: the
  skew of a zero-order hold and a one-sample actuator delay are allowed) and is
  higher there than at zero lag by more than :data:`SHIFT_MARGIN`, removing most of
  the mismatch (:data:`SHIFT_EXPLAINS`). Measured on a
  synthetic log (2 ms sampling, 0.05 N m torque noise, 17-bit encoders): shifts of
  2 and 4 ms pass, 10 ms and 100 ms are refused.

The ratio and the lag are reported in :class:`Plausibility` (written beside the
identification). Turn the check off only for a log you know to be right
(``rapm identify --no-plausibility-check``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.layout import FC, FV
from .inertial import nominal_inertial
from .logs import LogError
from .regressor import regressor_rows

DEFAULT_MAX_RATIO = 10.0
DEFAULT_MAX_SHIFT_SAMPLES = 2
#: To call it a shift, the correlation at the best lag must beat zero lag by this much,
#: and shifting must remove more than 1 - 1/SHIFT_EXPLAINS of the mismatch ``1 - c``:
#: the disagreement is then mostly a time shift, not a model difference (a closed-loop
#: MuJoCo log peaks 3 samples late at 0.977 against 0.970: a model difference, kept).
SHIFT_MARGIN = 0.005
SHIFT_EXPLAINS = 2.0


@dataclass(frozen=True)
class Plausibility:
    """``ratio`` = RMS(S^T tau logged) / RMS(model); ``lag_samples`` where the
    cross-correlation peaks (> 0: the torques come later than the motion needs them),
    ``correlation`` there and ``correlation_at_zero``."""

    ratio: float
    lag_samples: int
    lag_s: float
    correlation: float
    correlation_at_zero: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _xcorr(a: np.ndarray, b: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised cross-correlation of ``a`` (N, 2) against ``b`` (N, 2) at lags
    ``-max_lag..max_lag``: ``c[L]`` pairs ``a[k + L]`` with ``b[k]``."""
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    lags = np.arange(-max_lag, max_lag + 1)
    c = np.empty(lags.size)
    for j, L in enumerate(lags):
        if L >= 0:
            x, y = a[L:], b[: len(b) - L]
        else:
            x, y = a[: len(a) + L], b[-L:]
        den = np.sqrt(np.sum(x * x) * np.sum(y * y))
        c[j] = np.sum(x * y) / den if den > 0 else 0.0
    return lags, c


def check_plausibility(
    mechanism,
    source: str,
    qe: np.ndarray,
    dqe: np.ndarray,
    ddqe: np.ndarray,
    tau: np.ndarray,
    usable: np.ndarray,
    dt: float,
    max_ratio: float = DEFAULT_MAX_RATIO,
    max_shift_samples: int = DEFAULT_MAX_SHIFT_SAMPLES,
) -> Plausibility:
    """Compare the logged torques with the model on the logged motion (module
    docstring); :class:`LogError` if implausible."""
    with np.errstate(all="ignore"):
        y, Yf, Yi, _, _, bad = regressor_rows(mechanism.P, mechanism.me, qe, dqe, ddqe, tau)
        use = np.asarray(usable, dtype=bool).copy()
        if bad >= 0:
            use[bad:] = False
        P = mechanism.P
        theta = np.concatenate([P[:, FC], P[:, FV]])
        rigid = np.einsum("kap,p->ka", Yi, nominal_inertial(mechanism))
        model = rigid + np.einsum("kap,p->ka", Yf, theta)
        measured = y + rigid
    return judge(
        mechanism.name, source, measured[use], model[use], dt, max_ratio, max_shift_samples
    )


def judge(
    name: str,
    source: str,
    m: np.ndarray,
    p: np.ndarray,
    dt: float,
    max_ratio: float = DEFAULT_MAX_RATIO,
    max_shift_samples: int = DEFAULT_MAX_SHIFT_SAMPLES,
) -> Plausibility:
    """The verdict of :func:`check_plausibility` on the logged task-space efforts ``m``
    (N, m_task) against the model's ``p`` (N, m_task) over the usable samples, for any
    task dimension; ``name`` the mechanism's."""
    with np.errstate(all="ignore"):
        rms_m = float(np.sqrt(np.mean(m * m))) if m.size else float("nan")
        rms_p = float(np.sqrt(np.mean(p * p))) if p.size else float("nan")
        ratio = rms_m / rms_p if rms_p > 0 else float("inf")
    if not np.isfinite(ratio) or not (1 / max_ratio <= ratio <= max_ratio):
        raise LogError(
            f"{source}: columns 'tau*': the logged torques are {ratio:.3g} x what the "
            f"model '{name}' needs for the logged motion (RMS of S^T tau "
            f"{rms_m:.3g} N against {rms_p:.3g} N; allowed 1/{max_ratio:g}..{max_ratio:g}): "
            "wrong unit (torques must be in N m, angles in rad) or wrong mechanism?"
        )
    max_lag = int(min(len(m) // 4, round(0.5 / dt)))
    lags, c = _xcorr(m, p, max(max_lag, 1))
    j = int(np.argmax(c))
    c0 = float(c[lags == 0][0])
    lag, best = int(lags[j]), float(c[j])
    shift_explains = (1.0 - c0) > SHIFT_EXPLAINS * (1.0 - best)
    if abs(lag) > max_shift_samples and best > c0 + SHIFT_MARGIN and shift_explains:
        direction = "later" if lag > 0 else "earlier"
        raise LogError(
            f"{source}: column 't': the torques come {abs(lag) * dt * 1e3:.4g} ms "
            f"({abs(lag)} samples) {direction} than the logged motion needs them "
            f"(cross-correlation with the model {best:.3f} at that shift, {c0:.3f} at zero); "
            "align the torques and the angles in time"
        )
    return Plausibility(ratio, lag, lag * dt, best, c0)
