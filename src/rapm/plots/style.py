"""One colour and one label per controller, the same in every figure; titles that wrap.

:func:`controller_style` gives ``(color, label)`` for a controller's name (its
``name`` attribute, the key of a run in a results folder): a built-in law's own
``color``/``label``/``linestyle`` (its class attributes, :func:`rapm.control.registry.look`),
a run's recorded ones (any law's class attributes, recorded by the loop), an installed
law's class attributes (by its entry-point name), and for any other name a colour
derived from the name alone, so it is the same in every figure,
every run and every session, and kept away from the built-ins' hues.
:func:`register_style` overrides any of them (call it where the law is defined)::

    from rapm.plots.style import register_style
    register_style("my_sliding_mode", color="#e377c2", label="Sliding mode")

:func:`line_kwargs` adds the line style and marks an unstable run.
"""

from __future__ import annotations

import colorsys
import hashlib
import textwrap
from functools import cache

from ..errors import ParameterError


def builtin_look(name: str):
    """``(color, label, linestyle)`` of a built-in law's row ``name``, or None: read from
    the law's class attributes through the registry (:func:`rapm.control.registry.look`;
    importing it loads the laws)."""
    from ..control.registry import look

    return look(name)


def installed_look(name: str):
    """``(color, label, linestyle)`` of an installed law (its entry-point name), or None
    (:func:`rapm.control.registry.installed_look`)."""
    from ..control.registry import installed_look as look

    return look(name)


@cache
def builtin_colors() -> tuple[str, ...]:
    """Every colour the built-in laws (and their rows) declare, as hex."""
    from matplotlib.colors import to_hex

    from ..control.registry import BUILTINS, resolve

    out = []
    for kind in BUILTINS:
        cls = resolve(kind)
        looks = [cls.color, *(v.get("color") for v in cls.variant_looks.values())]
        out += [to_hex(c) for c in looks if c]
    return tuple(dict.fromkeys(out))


_registered: dict[str, tuple[str | None, str | None]] = {}


def register_style(name: str, color=None, label: str | None = None) -> None:
    """Give the controller ``name`` its own colour (any matplotlib colour) and/or label
    in every figure; ``None`` keeps the default one."""
    from matplotlib.colors import is_color_like, to_hex

    if not isinstance(name, str) or not name:
        raise ParameterError("name", name, "must be a non-empty controller name")
    if color is not None and not is_color_like(color):
        raise ParameterError("color", color, "must be a matplotlib colour (e.g. '#e377c2')")
    if label is not None and not isinstance(label, str):
        raise ParameterError("label", label, "must be a string")
    _registered[name] = (None if color is None else to_hex(color), label)


def _hue(hex_color: str) -> float:
    r, g, b = (int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5))
    return colorsys.rgb_to_hsv(r, g, b)[0]


def _derived_color(name: str) -> str:
    """A colour from the name's SHA-256: a hue at least 0.04 from every built-in's."""
    hues = [_hue(c) for c in builtin_colors()]
    d = hashlib.sha256(name.encode()).digest()
    h = int.from_bytes(d[:8], "big") / 2**64
    for _ in range(50):
        if all(min(abs(h - b), 1 - abs(h - b)) >= 0.04 for b in hues):
            break
        h = (h + 0.618033988749895) % 1.0
    s = 0.55 + 0.35 * d[8] / 255
    v = 0.55 + 0.3 * d[9] / 255
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return "#{:02x}{:02x}{:02x}".format(*(round(255 * x) for x in (r, g, b)))


def controller_style(name: str, color=None, label=None) -> tuple[str, str]:
    """``(color, label)`` of the controller ``name`` (see the module docstring); a run's
    own ``color``/``label`` (a law's class attributes, recorded by the loop) come first
    for a name that is not built in."""
    rc, rl = _registered.get(name, (None, None))
    if rc and rl:
        return rc, rl
    found = builtin_look(name)
    if found is not None:
        color, label = found[0] or color, found[1] or label
    elif not (color and label) and (own := installed_look(name)) is not None:
        color, label = color or own[0], label or own[1]
    color = rc or color or _derived_color(name)
    return color, rl or label or name.replace("_", " ")


def line_kwargs(
    name: str, stable: bool = True, stopped_at: float | None = None, color=None, label=None
) -> dict:
    """Keyword arguments of ``Axes.plot`` for the controller ``name``'s curve."""
    color, label = controller_style(name, color, label)
    ls = (builtin_look(name) or installed_look(name) or (None, None, "-"))[2]
    kw = {"color": color, "ls": ls, "label": label}
    if not stable:
        kw["label"] = f"{label} — unstable" + (
            f", stopped at {stopped_at:.3f} s" if stopped_at is not None else ""
        )
        kw["alpha"] = 0.6
    return kw


def wrap_title(text: str, fig_width_in: float, fontsize: float = 9) -> str:
    """``text`` broken into lines that fit a figure ``fig_width_in`` inches wide."""
    chars = max(30, int(fig_width_in * 72 / (0.55 * fontsize)))
    return "\n".join(textwrap.wrap(text, chars)) if text else ""


def legend_below(fig, axes, ncol: int | None = None, fontsize: float = 8):
    """One legend for the figure, below every axes (outside the data)."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if not handles:
        return None
    ncol = ncol or min(len(labels), 3)
    return fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncol=ncol,
        fontsize=fontsize,
        frameon=False,
    )


def spread_note(values) -> str:
    """How far apart the finite ``values`` a colour scale spans are, in words: a colour
    map paints any spread as its full range, so a 0.1 % spread looks as large as a
    factor of ten unless the scale says so. ``"spread 0.1 % (max/min 1.001)"``; ``""``
    for fewer than two finite values."""
    import numpy as np

    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size < 2:
        return ""
    lo, hi = float(v.min()), float(v.max())
    mean = float(np.mean(np.abs(v)))
    pct = 100.0 * (hi - lo) / mean if mean > 0 else 0.0
    ratio = f", max/min {hi / lo:.4g}" if lo > 0 else ""
    return f"spread {pct:.3g} % of the mean{ratio}"


# ----------------------------------------------------------------- figure styles
#: ``screen`` (the default: titles, the figures' own sizes) or ``paper``: a publication
#: style, no figure title (the caption is the paper's), single-column width
#: (:data:`COLUMN_WIDTH_IN`; figures wider than 8 in: double column), fonts at most
#: :data:`PAPER_FONT_PT` (ticks and legends one point smaller), thinner lines.
FIGURE_STYLES = ("screen", "paper")
COLUMN_WIDTH_IN = 3.5  # IEEE single column [in]
DOUBLE_COLUMN_IN = 7.16
PAPER_FONT_PT = 8.0
_style = ["screen"]


def current_style() -> str:
    return _style[0]


class figure_style:
    """``with figure_style("paper"): ...``: the style every figure saved inside uses."""

    def __init__(self, name: str):
        from ..errors import ParameterError

        if name not in FIGURE_STYLES:
            raise ParameterError("--style", name, f"must be one of {', '.join(FIGURE_STYLES)}")
        self.name = name

    def __enter__(self):
        self.saved = _style[0]
        _style[0] = self.name
        return self

    def __exit__(self, *exc):
        _style[0] = self.saved
        return False


def finish_figure(fig) -> None:
    """Apply the style in force to ``fig`` just before it is saved (``paper``: see
    :data:`FIGURE_STYLES`; ``screen``: nothing)."""
    if _style[0] != "paper":
        return
    from matplotlib.lines import Line2D
    from matplotlib.text import Text

    if fig.get_suptitle():
        fig.suptitle("")
    w, h = fig.get_size_inches()
    width = COLUMN_WIDTH_IN if w <= 8.0 else DOUBLE_COLUMN_IN
    fig.set_size_inches(width, max(1.6, h * width / w))
    for t in fig.findobj(Text):
        size = PAPER_FONT_PT
        parent = getattr(t, "axes", None)
        if parent is not None and t in parent.get_xticklabels() + parent.get_yticklabels():
            size -= 1
        t.set_fontsize(min(t.get_fontsize(), size))
    for ax in fig.axes:
        ax.tick_params(labelsize=PAPER_FONT_PT - 1)
        leg = ax.get_legend()
        if leg is not None:
            for t in leg.get_texts():
                t.set_fontsize(PAPER_FONT_PT - 1)
    for ln in fig.findobj(Line2D):
        ln.set_linewidth(min(ln.get_linewidth(), 1.0))
