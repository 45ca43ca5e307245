"""The figure options every drawing command shares: ``--format``, ``--dpi`` and
``--style`` (the last for every command that draws: :func:`add_style_arg`)."""

from __future__ import annotations

from ..errors import ParameterError

DEFAULT_FORMAT = "png"
DEFAULT_DPI = 150


#: rapm.plots.style.FIGURE_STYLES (copied: the parsers import no plotting)
STYLES = ("screen", "paper")


def add_style_arg(p) -> None:
    p.add_argument(
        "--style",
        default="screen",
        choices=STYLES,
        help="figure style: screen (default) or paper (no title, single-column width, "
        "8 pt fonts, for a publication)",
    )


def add_figure_args(p) -> None:
    add_style_arg(p)
    p.add_argument(
        "--format",
        default=DEFAULT_FORMAT,
        metavar="png,pdf,svg",
        help=f"figure formats, a comma list of png, pdf, svg (default: {DEFAULT_FORMAT})",
    )
    p.add_argument(
        "--dpi",
        default=str(DEFAULT_DPI),
        metavar="D",
        help=f"resolution of raster figures [dots per inch] (default: {DEFAULT_DPI})",
    )


def figure_options(args) -> tuple[tuple[str, ...], float]:
    """``(formats, dpi)`` from the parsed arguments, checked (ParameterError if bad)."""
    from ..plots.save import check_dpi, parse_formats  # here: --help imports no plots module

    formats = parse_formats(args.format)
    try:
        dpi = float(args.dpi)
    except ValueError:
        raise ParameterError("--dpi", args.dpi, "must be a number in [10, 2400]") from None
    return formats, check_dpi(dpi)
