"""What every writing command does first and last: claim its output, write one result set.

:func:`claim_output` is called before any computation: it checks the output folder
and locks it (:class:`rapm.results.output.ResultDir`), so a bad ``--out`` or a
second writer is refused before the work starts. :func:`write_result_set` writes the
paper-style set (figures, series, metrics) into the claimed folder and commits it.
"""

from __future__ import annotations


def claim_output(out, field: str = "--out"):
    """A :class:`~rapm.results.output.ResultDir` for ``out`` (checked and locked)."""
    from .output import ResultDir

    return ResultDir(out, field=field)


def claim_output_file(path, field: str):
    """The checked absolute path of a single output file (written atomically later)."""
    from .outpaths import check_output_file

    return check_output_file(path, field)


def write_result_set(
    rd, runs: dict, experiment: dict, body: dict, markdown: str, formats=("png",), dpi=None
) -> list[str]:
    """Write fig3-5 (in each of ``formats``), results.npz, runs.parquet (one row per
    run, the whole-run metrics), metrics.md and metrics.json into the claimed folder
    ``rd`` and commit it; ``body`` is merged into metrics.json beside ``experiment`` and
    the provenance."""
    from ..plots.paper import paper_figures
    from ..plots.save import DEFAULT_DPI
    from ..simulation.verdicts import summary
    from ..simulation.verdicts import verdicts as verdicts_of
    from .output import provenance, write_json, write_npz
    from .tables import TABLE, write_runs

    title = experiment.get("title", "")
    verdicts = "; ".join(f"{name}: {summary(verdicts_of(r))}" for name, r in runs.items())
    title = f"{title}\nverdicts: {verdicts}" if title else verdicts
    paper_figures(runs, rd.tmp, title, formats, DEFAULT_DPI if dpi is None else dpi)
    write_npz(rd.path("results.npz"), runs, experiment)
    whole = body.get("controllers") or {}
    names = [n for n in runs if n in whole and "experiment" in runs[n].settings]
    if names:
        write_runs(
            rd.path(TABLE),
            [runs[n].settings["experiment"] for n in names],
            [{"index": i, **whole[n]} for i, n in enumerate(names)],
            {"experiment": experiment, "provenance": provenance()},
            extra=[{"run": n, "controller_name": runs[n].controller} for n in names],
        )
    rd.path("metrics.md").write_text(markdown)
    write_json(
        rd.path("metrics.json"), {"experiment": experiment, "provenance": provenance(), **body}
    )
    return rd.commit()
