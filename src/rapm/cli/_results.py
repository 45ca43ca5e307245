"""Writing one result set (figures, series, metrics) the same way for every command."""

from __future__ import annotations

from pathlib import Path

from ..experiments.output import ResultDir, provenance, write_json, write_npz
from ..experiments.tables import TABLE, write_runs
from ..plots.paper import paper_figures
from ..plots.save import DEFAULT_DPI


def write_result_set(
    out, runs: dict, experiment: dict, body: dict, markdown: str, formats=("png",), dpi=DEFAULT_DPI
) -> list[str]:
    """Write fig3-5 (in each of ``formats``), results.npz, runs.parquet (one row per
    run, the whole-run metrics), metrics.md and metrics.json (last) into ``out``
    atomically; ``body`` is merged into metrics.json beside ``experiment`` and the
    provenance."""
    title = experiment.get("title", "")
    with ResultDir(Path(out)) as rd:
        paper_figures(runs, rd.tmp, title, formats, dpi)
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
