"""The machine moving: links, joints and the end-effector's trail over the desired path,
beside live joint and coordination errors, one column per controller.

:func:`animate` writes an MP4 (H.264 through the ffmpeg of ``imageio-ffmpeg``, extra
``rapm[animate]``), a GIF (Pillow) or an HTML file (matplotlib's JavaScript player),
chosen by the file's suffix, atomically. It reads only run results and the mechanism's
geometry (bases and active link lengths: the elbow of chain ``i`` is
``A_i + l1_i (cos qa_i, sin qa_i)``, drawn from the encoder angles; the end effector
is the true ``qe``). A platform machine (pose ``[px, py, phi]``) is drawn at its true
pose: the platform as an outline through its attachments ``C_i = p + R(phi) c_i``, each
chain from its base through its middle joint (the mechanism's inverse kinematics at
that pose) to its attachment, the trail of the platform frame's origin.

Frames are blitted (:class:`_Blitter`): the figure is drawn in full once, then each frame
redraws only the moving artists onto that background, and the writers take the
canvas' pixels (the same pixels as a full redraw, a few hundredths of a second of CPU
per frame instead of about a second).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from matplotlib.legend import Legend

from ..errors import ParameterError, RapmError
from .style import controller_style, wrap_title

SUFFIXES = (".mp4", ".gif", ".html")


class AnimationWriterError(RapmError, RuntimeError):
    """The movie writer is not available (e.g. the ``animate`` extra is missing)."""


def frame_count(duration: float, fps: float, frames: int | None, speed: float) -> int:
    """How many frames :func:`frame_times` gives (computed without overflow)."""
    if frames is not None:
        return int(frames)
    return max(2, round(min(duration / speed * fps, 1e18)) + 1)


def frame_times(duration: float, fps: float, frames: int | None, speed: float) -> np.ndarray:
    """The run times [s] of the frames: ``frames`` evenly over the run, or (default)
    real time divided by ``speed`` at ``fps`` frames per second."""
    return np.linspace(0.0, duration, frame_count(duration, fps, frames, speed))


def _geometry(mechanism):
    bases = np.array([c.base for c in mechanism.params.chains], dtype=float)
    l1 = np.array([c.active_length for c in mechanism.params.chains], dtype=float)
    return bases, l1


def _platform_points(mechanism, qe) -> tuple[np.ndarray, np.ndarray]:
    """A platform machine's drawing at the poses ``qe`` (N, 3): the chains' middle
    joints (N, n, 2) [m] -- an RRR chain's elbow ``A_i + l1 u(theta_i)``, a PRR chain's
    slider ``A_i + s_i u(axis_i)``, an RPR leg's none (its base: the leg is drawn
    straight) -- and the attachments ``C_i = p + R(phi) c_i`` (N, n, 2), from the
    mechanism's own inverse kinematics at each pose (NaN where it has none, e.g. a
    diverged run's last samples)."""
    chains = mechanism.params.chains
    n, N = len(chains), len(qe)
    mid = np.full((N, n, 2), np.nan)
    att = np.full((N, n, 2), np.nan)
    for k in range(N):
        x = qe[k]
        if not np.all(np.isfinite(x)):
            continue
        try:
            theta = mechanism.chain_coordinates(x)
        except RapmError:
            continue
        att[k] = mechanism.attachment_points(x)
        for i, c in enumerate(chains):
            A = np.asarray(c.base, dtype=float)
            a = theta[i, 0]
            if c.kind == "RRR":
                mid[k, i] = A + c.active_length * np.array([np.cos(a), np.sin(a)])
            elif c.kind == "PRR":
                mid[k, i] = A + a * np.array([np.cos(c.axis_angle), np.sin(c.axis_angle)])
            else:
                mid[k, i] = A
    return mid, att


def _polygon_order(mechanism) -> np.ndarray:
    """The attachments' order around the platform (by angle about their centroid in
    the platform frame), closed: the outline drawn through them."""
    c = np.array([ch.attachment for ch in mechanism.params.chains], dtype=float)
    d = c - c.mean(axis=0)
    order = np.argsort(np.arctan2(d[:, 1], d[:, 0]))
    return np.append(order, order[0])


def animate(
    runs: dict,
    mechanism,
    path,
    *,
    fps: float = 25.0,
    frames: int | None = None,
    speed: float = 1.0,
    dpi: float = 100.0,
    title: str = "",
) -> int:
    """Write the animation of ``runs`` (name -> RunResult, one column each) to ``path``
    (str or Path; ``.mp4``, ``.gif`` or ``.html``); returns the number of frames."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ParameterError("--out", str(path), f"must end in one of {', '.join(SUFFIXES)}")
    if not runs:
        raise ParameterError("controllers", [], "need at least one run")
    for name, v in (("fps", fps), ("speed", speed), ("dpi", dpi)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ParameterError(f"--{name}", v, "must be a number > 0")
    if frames is not None and (not isinstance(frames, int) or frames < 2):
        raise ParameterError("--frames", frames, "must be an integer >= 2")
    T = max(float(r.t[-1]) for r in runs.values())
    times = frame_times(T, fps, frames, speed)
    fig, update, animated = _figure(runs, mechanism, title)
    fig.set_dpi(dpi)
    tmp = path.with_name(f".{path.stem}.partial{suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        if suffix == ".html":
            writer = _BlitHTML(fps=fps, embed_frames=True, default_mode="once")
        elif suffix == ".gif":
            writer = _BlitPillow(fps=fps)
        else:
            writer = _ffmpeg(fps)
        blit = _Blitter(fig, animated)
        with writer.saving(fig, tmp, dpi):
            for t in times:
                update(t)
                blit.render()
                writer.grab_frame()
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return len(times)


class _Blitter:
    """Blitting onto the Agg canvas: the figure is drawn once without the ``animated``
    artists (laid out once, then the layout is frozen) and kept as the background; a
    frame restores it and draws only the animated artists, axes by axes in the order a
    full draw uses (z-order, then insertion), so a frame's pixels are those a full
    redraw of the same artists gives.

    Legends (animated, as they sit above the error lines) cost most of a frame's
    drawing (their layout); while no other animated artist of their axes reaches their
    box, a second background with the legends already drawn is restored instead and
    they are not redrawn (the pixels are the same: nothing under them changed)."""

    def __init__(self, fig, animated):
        for a in animated:
            a.set_animated(True)
        fig.canvas.draw()
        fig.set_layout_engine("none")  # the positions of the first draw, for every frame
        self.fig = fig
        canvas = fig.canvas
        self.background = canvas.copy_from_bbox(fig.bbox)
        order, legends = {}, []
        for ax in fig.axes:
            mine = [a for a in ax.get_children() if a.get_animated()]
            order[ax] = sorted(mine, key=lambda a: a.get_zorder())
            legends += [(ax, a) for a in mine if isinstance(a, Legend)]
        self.order = order
        renderer = canvas.get_renderer()
        # a legend's box, padded by its antialiased edge (2 px)
        self.legends = [(ax, lg, lg.get_window_extent(renderer).padded(2)) for ax, lg in legends]
        for ax, lg, _ in self.legends:
            ax.draw_artist(lg)
        self.with_legends = canvas.copy_from_bbox(fig.bbox)

    def _legends_clear(self) -> bool:
        """No animated artist (but the legends) reaches a legend's box (the spines
        count: at a low dpi a legend can touch its axes' frame)."""
        renderer = self.fig.canvas.get_renderer()
        for ax, lg, box in self.legends:
            for a in self.order[ax]:
                if a is not lg:
                    if a.get_window_extent(renderer).overlaps(box):
                        return False
        return True

    def render(self) -> None:
        canvas = self.fig.canvas
        clear = self._legends_clear()
        canvas.restore_region(self.with_legends if clear else self.background)
        for ax, artists in self.order.items():
            for a in artists:
                if not (clear and isinstance(a, Legend)):
                    ax.draw_artist(a)


def _rgba(fig) -> memoryview:
    """The canvas' current pixels (RGBA, rows from the top), without a redraw."""
    return fig.canvas.buffer_rgba()


class _BlitPillow(animation.PillowWriter):
    """matplotlib's GIF writer, taking the blitted canvas instead of a full redraw."""

    def grab_frame(self, **savefig_kwargs):
        from PIL import Image

        im = Image.frombuffer("RGBA", self.frame_size, _rgba(self.fig), "raw", "RGBA", 0, 1)
        self._frames.append(im.copy() if im.getextrema()[3][0] < 255 else im.convert("RGB"))


class _BlitHTML(animation.HTMLWriter):
    """matplotlib's JavaScript-player writer (frames embedded as PNG), taking the
    blitted canvas instead of a full redraw."""

    def grab_frame(self, **savefig_kwargs):
        import base64
        from io import BytesIO

        from matplotlib import image

        f = BytesIO()
        image.imsave(f, np.asarray(_rgba(self.fig)), format="png", dpi=self.dpi)
        data = base64.encodebytes(f.getvalue()).decode("ascii")
        self._total_bytes += len(data)
        if self._total_bytes >= self._bytes_limit:  # as matplotlib's writer: drop the rest
            if not self._hit_limit:
                warnings.warn(
                    f"the HTML animation reached matplotlib's animation.embed_limit "
                    f"({self._bytes_limit / 2**20:g} MB): later frames are dropped",
                    stacklevel=2,
                )
            self._hit_limit = True
            return
        self._saved_frames.append(data)


class _BlitFFMpeg(animation.FFMpegWriter):
    """matplotlib's ffmpeg pipe writer (raw RGBA frames), taking the blitted canvas
    instead of a full redraw."""

    def grab_frame(self, **savefig_kwargs):
        self._proc.stdin.write(_rgba(self.fig))


def _ffmpeg(fps):
    try:
        import imageio_ffmpeg
    except ImportError:
        raise AnimationWriterError(
            "MP4 needs ffmpeg from the optional extra: pip install 'rapm[animate]' "
            "(or write .gif or .html)"
        ) from None
    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return _BlitFFMpeg(
        fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"], metadata={"title": "rapm"}
    )


def _figure(runs, mechanism, title):
    names = list(runs)
    k = len(names)
    n = next(iter(runs.values())).qa.shape[1]
    fig = plt.figure(figsize=(4.0 * k, 7.6), layout="constrained")
    gs = fig.add_gridspec(3, k, height_ratios=[2.2, 1, 1])
    platform = getattr(mechanism, "task_dim", 2) == 3
    first = runs[names[0]]
    if platform:  # the chains to the attachments, the platform an outline through them
        bases = np.array([c.base for c in mechanism.params.chains], dtype=float)
        drawn = {name: _platform_points(mechanism, r.qe) for name, r in runs.items()}
        outline = _polygon_order(mechanism)
        elbows = [np.vstack([m.reshape(-1, 2), a.reshape(-1, 2)]) for m, a in drawn.values()]
    else:
        bases, l1 = _geometry(mechanism)
        # every point drawn sets the limits: the elbows too (links reaching out right of
        # the bases were clipped when only the bases and the paths counted)
        elbows = [
            (
                bases[None, :, :] + l1[None, :, None] * np.stack([np.cos(r.qa), np.sin(r.qa)], -1)
            ).reshape(-1, 2)
            for r in runs.values()
        ]
    pts = np.vstack([bases, first.qe_d[:, :2], *[r.qe[:, :2] for r in runs.values()], *elbows])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.08 * max(hi - lo) + 0.02
    ea_lim = 1.15 * max(
        (1e3 * np.max(np.abs(r.e_a)) for r in runs.values() if r.stable), default=1.0
    )
    ep_lim = 1.15 * max(
        (1e3 * np.max(np.abs(r.eps_a)) for r in runs.values() if r.stable), default=1.0
    )
    T = max(float(r.t[-1]) for r in runs.values())
    artists = []
    animated = []
    for j, name in enumerate(names):
        r = runs[name]
        color, label = controller_style(
            name, getattr(r, "color", "") or None, getattr(r, "label", "") or None
        )
        ax = fig.add_subplot(gs[0, j])
        ax.set_aspect("equal")
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.plot(r.qe_d[:, 0], r.qe_d[:, 1], "k:", lw=1.2, label="desired")
        ax.plot(bases[:, 0], bases[:, 1], "ks", ms=6)
        links = [ax.plot([], [], "-o", color="0.35", lw=2.5, ms=4)[0] for _ in range(n)]
        if platform:
            body = ax.plot([], [], "-", color=color, lw=2.0, alpha=0.8)[0]
            links.append(body)  # drawn last: the platform over the chains' ends
        trail = ax.plot([], [], color=color, lw=1.2, label=label)[0]
        tip = ax.plot([], [], "o", color=color, ms=6)[0]
        clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
        ax.set_title(label + ("" if r.stable else " — unstable"), fontsize=9, color=color)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        err_lines = []
        for row, key, lim, lab in ((1, "e_a", ea_lim, "e_a"), (2, "eps_a", ep_lim, "ε_a")):
            a = fig.add_subplot(gs[row, j])
            a.set_xlim(0, T)
            a.set_ylim(-lim, lim)
            a.grid(alpha=0.3)
            a.tick_params(labelsize=7)
            a.set_ylabel(f"{lab} (10⁻³ rad)", fontsize=8)
            if row == 2:
                a.set_xlabel("time (s)", fontsize=8)
            cmap = plt.get_cmap("tab10")
            err_lines.append(
                (
                    1e3 * getattr(r, key),
                    [
                        a.plot([], [], lw=0.9, color=cmap(i), label=f"{lab}{i + 1}")[0]
                        for i in range(n)
                    ],
                )
            )
            if j == 0:
                animated.append(a.legend(fontsize=6, loc="upper right", ncol=n))
            animated += [ln for ln in err_lines[-1][1]] + list(a.spines.values())
        artists.append((name, r, links, trail, tip, clock, err_lines))
        animated += [*links, trail, tip, clock, *ax.spines.values()]
    if title:
        fig.suptitle(wrap_title(title, 4.0 * k), fontsize=9)

    def update(t):
        for name, r, links, trail, tip, clock, err_lines in artists:
            kk = int(min(np.searchsorted(r.t, t + 1e-12, side="right") - 1, len(r.t) - 1))
            kk = max(kk, 0)
            qe = r.qe[kk]
            if platform:
                mid, att = drawn[name][0][kk], drawn[name][1][kk]
                for i in range(n):
                    links[i].set_data(
                        [bases[i, 0], mid[i, 0], att[i, 0]], [bases[i, 1], mid[i, 1], att[i, 1]]
                    )
                links[n].set_data(att[outline, 0], att[outline, 1])
            else:
                elbows = bases + l1[:, None] * np.column_stack([np.cos(r.qa[kk]), np.sin(r.qa[kk])])
                for i, ln in enumerate(links):
                    ln.set_data(
                        [bases[i, 0], elbows[i, 0], qe[0]], [bases[i, 1], elbows[i, 1], qe[1]]
                    )
            trail.set_data(r.qe[: kk + 1, 0], r.qe[: kk + 1, 1])
            tip.set_data([qe[0]], [qe[1]])
            clock.set_text(f"t = {r.t[kk]:.3f} s")
            for e, lines in err_lines:
                for i, ln in enumerate(lines):
                    ln.set_data(r.t[: kk + 1], e[: kk + 1, i])

    return fig, update, animated
