"""``rapm simulate EXPERIMENT.toml``: one controller, one plant, one trajectory."""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from ..experiments.report import metrics_table
from ..experiments.run import load_experiment, run
from ..mechanism import load_mechanism
from ..simulation.result import metrics
from ._results import write_result_set

STEADY_AFTER = 0.3


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one experiment described in a TOML file",
        description="Runs the experiment of FILE ([experiment] mechanism, duration, "
        "sample_time, scenario, seed, plant; [trajectory] kind and parameters; [controller] "
        "kind (apd, coordination, computed_torque, pd), gains and options) and writes "
        "fig3-5.png, results.npz, metrics.json and metrics.md into DIR.",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.set_defaults(func=run_cmd)


def run_cmd(args) -> int:
    exp = load_experiment(args.experiment)
    model = load_mechanism(exp.model or exp.mechanism)
    T = exp.duration or exp.trajectory.duration
    with tqdm(
        total=round(T / exp.sample_time) + 1,
        unit="sample",
        desc="simulate",
        disable=None,
        file=sys.stderr,
        leave=False,
    ) as bar:
        r = run(exp, model, progress=bar.update)
    name = r.controller
    m = metrics(r, model.P)
    ms = metrics(r, model.P, after=STEADY_AFTER)
    title = (
        f"{Path(args.experiment).name}: {exp.mechanism}, {exp.trajectory.kind}, {name}, "
        f"T_s = {exp.sample_time * 1e3:g} ms, scenario {exp.scenario.name}, "
        f"plant {exp.plant}, seed {exp.seed}"
    )
    text = (
        "\n".join(
            [
                f"# {title}",
                "",
                metrics_table({name: m}),
                "",
                f"After t ≥ {STEADY_AFTER} s:",
                "",
                metrics_table({name: ms}),
                "",
                f"Verdict: {m['verdict']} (whole run); {ms['verdict']} (t ≥ {STEADY_AFTER} s).",
                "",
                *([f"UNSTABLE: {r.failure}"] if not r.stable else []),
            ]
        )
        + "\n"
    )
    files = write_result_set(
        args.out,
        {name: r},
        {
            **r.settings["experiment"],
            "title": title,
            "controller_settings": r.settings["controller"],
        },
        {"controllers": {name: m}, "controllers_steady_state": {name: ms}},
        text,
    )
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0 if r.stable else 1
