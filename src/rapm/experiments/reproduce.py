"""The paper's experiment (Section IV, Figs. 3-5), reproduced in simulation.

APD (eq. 24, paper gains), the coordination controller with the literal map
``eps_e = S^T eps_a`` (eq. 8) and with ``eps_e = S^+ eps_a``, on the paper's circle
at T_s = 2 ms, on one plant drawn from a scenario and a seed. With ``ablation`` the
APD and coordination runs are repeated on the ideal plant with one realistic effect at
a time, to say which mismatch any difference comes from.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from ..mechanism import load_mechanism
from ..simulation.result import RunResult, metrics
from ..simulation.scenario import PARTS, Scenario, only
from ..trajectories import paper_circle
from .run import Experiment, run

#: The three controllers of the reproduction: name -> (kind, options).
PAPER_CONTROLLERS = {
    "apd": ("apd", {"Kp": 35000.0, "Kv": 300.0}),
    "coordination_transpose": (
        "coordination",
        {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "transpose"},
    ),
    "coordination_pinv": ("coordination", {"R": 30.0, "P": 100.0, "Kd": 210.0, "map": "pinv"}),
}

#: Metrics are also reported after the start-up transient of the velocity step [s].
STEADY_AFTER = 0.3


@dataclass
class Reproduction:
    experiment: dict
    runs: dict[str, RunResult]
    metrics: dict[str, dict]
    steady: dict[str, dict]
    ablation: dict[str, dict[str, dict]] = field(default_factory=dict)


def reproduce(
    scenario: Scenario,
    plant: str = "rigid",
    seed: int = 0,
    sample_time: float = 0.002,
    mechanism: str = "shang2009",
    ablation: bool = True,
    substeps: int = 10,
    progress=None,
) -> Reproduction:
    model = load_mechanism(mechanism)
    traj = paper_circle()
    base = Experiment(
        mechanism=mechanism,
        trajectory=traj,
        scenario=scenario,
        seed=seed,
        sample_time=sample_time,
        plant=plant,
        substeps=substeps,
    )
    runs, mets, steady = {}, {}, {}
    for name, (kind, opts) in PAPER_CONTROLLERS.items():
        exp = replace(base, controller=kind, controller_options=dict(opts))
        r = run(exp, model, progress=progress)
        r.controller = name
        runs[name] = r
        mets[name] = metrics(r, model.P)
        steady[name] = metrics(r, model.P, after=STEADY_AFTER)
    settings = base.settings()
    settings.pop("controller")
    settings.pop("controller_options")
    settings["controllers"] = {k: {"kind": v[0], **v[1]} for k, v in PAPER_CONTROLLERS.items()}
    settings["steady_state_after_s"] = STEADY_AFTER
    out = Reproduction(settings, runs, mets, steady)
    if ablation:
        for part in ("ideal", *PARTS):
            sc = Scenario() if part == "ideal" else only(part)
            out.ablation[part] = {}
            for name, (kind, opts) in PAPER_CONTROLLERS.items():
                exp = replace(base, controller=kind, controller_options=dict(opts), scenario=sc)
                out.ablation[part][name] = metrics(run(exp, model, progress=progress), model.P)
    return out
