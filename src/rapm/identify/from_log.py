"""Identification from a log for either machine class: :func:`identify_log` hands a
point machine to :func:`rapm.identify.friction.identify_point_log` and a platform machine
(``mechanism.task == "platform"``) to :func:`rapm.identify.platform.identify_platform_log`.
It sits above both, so that neither imports the other back.
"""

from __future__ import annotations

from .differentiate import Differentiator
from .friction import DEFAULT_DEADBAND, Identification, identify_point_log
from .logs import Log
from .platform import identify_platform_log


def identify_log(
    mechanism,
    log: Log,
    *,
    differentiator: Differentiator | None = None,
    inertial: bool = False,
    deadband: float = DEFAULT_DEADBAND,
    hac_lags: int | None = None,
    parallel: bool = True,
    torque_timing: str = "sampled",
    plausibility: bool = True,
) -> Identification:
    """Identify friction (and with ``inertial`` the base inertial parameters) of
    ``mechanism`` from an encoder/torque ``log``; the options as
    :func:`rapm.identify.friction.identify_point_log` documents them."""
    fit = (
        identify_platform_log
        if getattr(mechanism, "task", "point") == "platform"
        else identify_point_log
    )
    return fit(
        mechanism,
        log,
        differentiator=differentiator,
        inertial=inertial,
        deadband=deadband,
        hac_lags=hac_lags,
        parallel=parallel,
        torque_timing=torque_timing,
        plausibility=plausibility,
    )
