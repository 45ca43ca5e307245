"""``rapm learn EXPERIMENT.toml --trials N``: iterative learning over repeated trials."""

from __future__ import annotations

from pathlib import Path

from ._figargs import add_figure_args, figure_options
from ._light import command_parser


def register(sub) -> None:
    p = command_parser(
        sub,
        "learn",
        description="Runs the experiment of FILE N times on the same plant draw, its law "
        "wrapped by iterative learning control (kind = 'ilc' in FILE to set the learning "
        "options; any other kind is wrapped with the default ones), and writes the learning "
        "curve (learning_curve.csv, learn.json, learn.md, learning_curve.png), the learned "
        "feed-forward (feedforward.csv) and the first and last trials (results.npz) into DIR.",
    )
    p.add_argument("experiment", help="experiment TOML file (see examples/)")
    p.add_argument("--trials", default="5", help="number of trials (default: 5)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    add_figure_args(p)
    p.set_defaults(func=run_cmd)


def _trials(text) -> int:
    from ..errors import ParameterError

    try:
        n = int(text)
    except (TypeError, ValueError):
        raise ParameterError("--trials", text, "must be an integer in [1, 1000]") from None
    if not 1 <= n <= 1000:
        raise ParameterError("--trials", text, "must be an integer in [1, 1000]")
    return n


def run_cmd(args) -> int:
    from ..results.writing import claim_output

    trials = _trials(args.trials)
    figure_options(args)
    with claim_output(args.out) as rd:
        return _run(args, rd, trials)


def _run(args, rd, trials) -> int:
    from ..experiments.budget import check_experiment_work
    from ..experiments.run import load_experiment
    from ..plots.save import save_figure
    from ..results.output import atomic_write_text, provenance, write_json, write_npz
    from ..studies.learn import learn, learning_table
    from ._progress import progress

    formats, dpi = figure_options(args)
    exp = load_experiment(args.experiment)
    check_experiment_work(exp, trials, "--trials", trials)
    with progress(trials, "learn", "trial") as update:
        res = learn(exp, trials, progress=update)
    title = (
        f"{Path(args.experiment).name}: ILC over {trials} trials, {exp.trajectory.kind}, "
        f"scenario {exp.scenario.name}, seed {exp.seed}"
    )
    rows = res.rows()
    keys = list(rows[0])
    csv = "\n".join([",".join(keys)] + [",".join(str(r[k]) for k in keys) for r in rows]) + "\n"
    atomic_write_text(rd.path("learning_curve.csv"), csv)
    n = res.feedforward.shape[1]
    ff_lines = ["t_s," + ",".join(f"u_ff{i + 1}_Nm" for i in range(n))]
    for k, row in enumerate(res.feedforward):
        ff_lines.append(f"{k * res.sample_time:.6g}," + ",".join(f"{v:.9g}" for v in row))
    atomic_write_text(rd.path("feedforward.csv"), "\n".join(ff_lines) + "\n")
    first, last = res.runs[0], res.runs[-1]
    write_npz(
        rd.path("results.npz"),
        {"trial_1": first, f"trial_{trials}": last} if trials > 1 else {"trial_1": first},
        res.settings,
    )
    ratio = res.rms_joint_error_rad[-1] / res.rms_joint_error_rad[0]
    text = "\n".join(
        [
            f"# {title}",
            "",
            learning_table(res),
            "",
            f"RMS joint error, trial {trials} / trial 1: {ratio:.3f}; "
            f"converged: {'yes' if res.converged else 'no'}.",
            "",
        ]
    )
    rd.path("learn.md").write_text(text)
    write_json(
        rd.path("learn.json"),
        {
            "title": title,
            "experiment": res.settings["experiment"],
            "provenance": provenance(),
            "trials": rows,
            "rms_ratio_last_first": ratio,
            "converged": res.converged,
        },
    )
    save_figure(_figure(res, title), rd.path("learning_curve"), formats, dpi)
    files = rd.commit()
    print(text)
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0 if all(res.stable) else 1


def _figure(res, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    trials = range(1, len(res.stable) + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.semilogy(trials, [v * 1e3 for v in res.rms_joint_error_rad], "o-", label="RMS e_a")
    ax.semilogy(trials, [v * 1e3 for v in res.max_joint_error_rad], "s--", label="max |e_a|")
    ax.semilogy(
        trials, [v * 1e3 for v in res.rms_range_error_rad], "^-", label="RMS e_a in range(S)"
    )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel("joint error [mrad]")
    ax.set_title(title, fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig
