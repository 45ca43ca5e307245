"""A map of closed-loop stability of the coordination controller over (R, T_s, map).

Each cell is one nonlinear closed-loop run of the paper's experiment (on another
mechanism: the same circle about its home point, :func:`rapm.trajectories.
workspace_circle`) (encoder-only
feedback, backward-difference velocities, the chosen scenario). A cell is *stable* when
the run completes its 1.4 s without diverging (task error below
``max_task_error``); for stable cells the RMS joint tracking error after the start-up
transient is recorded. The RK4 step of the plant is kept at <= 0.2 ms.

On a platform machine (pose ``[px, py, phi]``) the same map on its circle about the
home pose, the angle held; ``R``, ``P`` and ``Kd`` given as one number act as
``diag(k, k, s k)`` (:mod:`rapm.control.platform_laws`: ``R``'s ``s`` is 1 with the
``pinv`` map and ``1/L^2`` with ``transpose``); the RMS orientation error of each
stable cell is recorded too (``rms_orientation_error``, NaN on a point machine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..experiments.run import Experiment, run
from ..mechanism import load_mechanism
from ..simulation.result import metrics
from ..simulation.scenario import Scenario
from ..trajectories import workspace_circle

DEFAULT_R = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 50.0)
DEFAULT_TS = (0.00025, 0.0005, 0.001, 0.002, 0.004)
MAX_RK4_STEP = 2e-4


@dataclass
class StabilityMap:
    R: list[float]
    Ts: list[float]
    maps: list[str]
    stable: dict[str, np.ndarray]  # map -> (len(R), len(Ts)) bool
    rms_error: dict[str, np.ndarray]  # map -> mean RMS e_a after the transient [rad]
    failure: dict[str, list[list[str]]]
    settings: dict
    #: map -> mean RMS orientation error after the transient [rad] (a platform's; NaN
    #: on a point machine)
    rms_orientation_error: dict[str, np.ndarray] | None = None


def stability_map(
    R=DEFAULT_R,
    Ts=DEFAULT_TS,
    maps=("transpose", "pinv"),
    scenario: Scenario | None = None,
    seed: int = 0,
    mechanism: str = "shang2009",
    P: float = 100.0,
    Kd: float = 210.0,
    after: float = 0.3,
    progress=None,
) -> StabilityMap:
    model = load_mechanism(mechanism, task="any")  # a platform: its circle about home
    sc = scenario or Scenario()
    base = Experiment(
        mechanism=mechanism,
        trajectory=workspace_circle(model, min(Ts)),
        controller="coordination",
        scenario=sc,
        seed=seed,
        integrator="rk4",  # fixed steps of at most MAX_RK4_STEP at every sample time
    )
    stable, rms, fail, ori = {}, {}, {}, {}
    for mp in maps:
        st = np.zeros((len(R), len(Ts)), dtype=bool)
        er = np.full((len(R), len(Ts)), np.nan)
        eo = np.full((len(R), len(Ts)), np.nan)
        fl = [["" for _ in Ts] for _ in R]
        for i, r_gain in enumerate(R):
            for j, ts in enumerate(Ts):
                exp = replace(
                    base,
                    sample_time=float(ts),
                    substeps=max(1, math.ceil(ts / MAX_RK4_STEP - 1e-9)),
                    controller_options={"R": float(r_gain), "P": P, "Kd": Kd, "map": mp},
                )
                res = run(exp, model)
                st[i, j] = res.stable
                fl[i][j] = res.failure
                if res.stable:
                    m = metrics(res, after=after)
                    er[i, j] = float(np.mean(m["rms_tracking_error_rad"]))
                    eo[i, j] = m.get("rms_orientation_error_rad", np.nan)
                if progress is not None:
                    progress(1)
        stable[mp], rms[mp], fail[mp], ori[mp] = st, er, fl, eo
    settings = {
        **base.settings(),
        "P": P,
        "Kd": Kd,
        "steady_state_after_s": after,
        "max_rk4_step_s": MAX_RK4_STEP,
    }
    for k in ("sample_time", "substeps", "controller_options"):
        settings.pop(k)
    return StabilityMap(
        list(map(float, R)), list(map(float, Ts)), list(maps), stable, rms, fail, settings, ori
    )


def stability_table(sm: StabilityMap) -> str:
    rows = []
    for mp in sm.maps:
        rows += [
            f"map = {mp}: cell = RMS e_a after the transient (10⁻³ rad), or UNSTABLE",
            "",
            "| R \\ T_s | " + " | ".join(f"{t * 1e3:g} ms" for t in sm.Ts) + " |",
            "|---|" + "---|" * len(sm.Ts),
        ]
        for i, r in enumerate(sm.R):
            cells = [
                f"{1e3 * sm.rms_error[mp][i, j]:.3f}" if sm.stable[mp][i, j] else "UNSTABLE"
                for j in range(len(sm.Ts))
            ]
            rows.append(f"| {r:g} | " + " | ".join(cells) + " |")
        rows.append("")
    return "\n".join(rows)
