"""Saving a figure in every format asked for (PNG, PDF, SVG) at a chosen resolution."""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError

FORMATS = ("png", "pdf", "svg")
DEFAULT_DPI = 150


def parse_formats(text) -> tuple[str, ...]:
    """``"png,pdf"`` (or a sequence) -> ``("png", "pdf")``, each one of :data:`FORMATS`."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for f in items:
        f = str(f).strip().lower().lstrip(".")
        if f not in FORMATS:
            raise ParameterError("--format", text, f"must be a comma list of {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    if not out:
        raise ParameterError("--format", text, f"must name at least one of {', '.join(FORMATS)}")
    return tuple(out)


def check_dpi(dpi) -> float:
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not (10 <= dpi <= 2400):
        raise ParameterError("--dpi", dpi, "must be a number in [10, 2400]")
    return float(dpi)


def save_figure(fig, path, formats=None, dpi=DEFAULT_DPI) -> list[str]:
    """Save ``fig`` as ``path`` (str or Path) with each suffix of ``formats`` (default:
    ``path``'s own suffix, else PNG), close it, and return the file names written.
    Vector formats ignore ``dpi`` except for embedded images."""
    import matplotlib.pyplot as plt

    path = Path(path)
    if formats is None:
        formats = (path.suffix.lstrip(".") or "png",)
    formats = parse_formats(formats)
    dpi = check_dpi(dpi)
    from .style import finish_figure

    finish_figure(fig)
    names = []
    try:
        for f in formats:
            p = path.with_suffix("." + f)
            p.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(p, dpi=dpi, bbox_inches="tight", metadata=_metadata(f))
            names.append(p.name)
    finally:
        plt.close(fig)
    return names


def _metadata(fmt: str) -> dict:
    # no creation date in PDF/SVG: the same data give byte-identical vector files
    if fmt == "pdf":
        return {"CreationDate": None, "Creator": "rapm"}
    if fmt == "svg":
        return {"Date": None, "Creator": "rapm"}
    return {"Software": "rapm"}
