"""Writing one result set (figures, series, metrics) the same way for every command."""

from __future__ import annotations

from pathlib import Path

from ..experiments.output import ResultDir, provenance, write_json, write_npz
from ..plots.paper import paper_figures
from ..simulation.verdicts import summary
from ..simulation.verdicts import verdicts as verdicts_of


def write_result_set(out, runs: dict, experiment: dict, body: dict, markdown: str) -> list[str]:
    """Write fig3-5.png, results.npz, metrics.md and metrics.json (last) into ``out``
    atomically; ``body`` is merged into metrics.json beside ``experiment`` and the
    provenance. The figures' titles end with each run's verdicts (whole run)."""
    title = experiment.get("title", "")
    verdicts = "; ".join(f"{name}: {summary(verdicts_of(r))}" for name, r in runs.items())
    with ResultDir(Path(out)) as rd:
        paper_figures(runs, rd.tmp, f"{title}\nverdicts: {verdicts}" if title else verdicts)
        write_npz(rd.path("results.npz"), runs, experiment)
        rd.path("metrics.md").write_text(markdown)
        write_json(
            rd.path("metrics.json"), {"experiment": experiment, "provenance": provenance(), **body}
        )
        return rd.commit()
