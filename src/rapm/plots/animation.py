"""The machine moving: links, joints and the end-effector's trail over the desired path,
beside live joint and coordination errors, one column per controller.

:func:`animate` writes an MP4 (H.264 through the ffmpeg of ``imageio-ffmpeg``, extra
``rapm[animate]``), a GIF (Pillow) or an HTML file (matplotlib's JavaScript player),
chosen by the file's suffix, atomically. It reads only run results and the mechanism's
geometry (bases and active link lengths: the elbow of chain ``i`` is
``A_i + l1_i (cos qa_i, sin qa_i)``, drawn from the encoder angles; the end effector
is the true ``qe``).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation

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
    fig, update = _figure(runs, mechanism, title)
    fig.set_dpi(dpi)
    anim = animation.FuncAnimation(fig, update, frames=times, blit=False, repeat=False)
    tmp = path.with_name(f".{path.stem}.partial{suffix}")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        if suffix == ".html":
            tmp.write_text(anim.to_jshtml(fps=fps, embed_frames=True, default_mode="once"))
        elif suffix == ".gif":
            anim.save(tmp, writer=animation.PillowWriter(fps=fps), dpi=dpi)
        else:
            anim.save(tmp, writer=_ffmpeg(fps), dpi=dpi)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return len(times)


def _ffmpeg(fps):
    try:
        import imageio_ffmpeg
    except ImportError:
        raise AnimationWriterError(
            "MP4 needs ffmpeg from the optional extra: pip install 'rapm[animate]' "
            "(or write .gif or .html)"
        ) from None
    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return animation.FFMpegWriter(
        fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"], metadata={"title": "rapm"}
    )


def _figure(runs, mechanism, title):
    names = list(runs)
    k = len(names)
    n = next(iter(runs.values())).qa.shape[1]
    fig = plt.figure(figsize=(4.0 * k, 7.6), layout="constrained")
    gs = fig.add_gridspec(3, k, height_ratios=[2.2, 1, 1])
    bases, l1 = _geometry(mechanism)
    first = runs[names[0]]
    # every point drawn sets the limits: the elbows too (links reaching out right of
    # the bases were clipped when only the bases and the paths counted)
    elbows = [
        (
            bases[None, :, :] + l1[None, :, None] * np.stack([np.cos(r.qa), np.sin(r.qa)], -1)
        ).reshape(-1, 2)
        for r in runs.values()
    ]
    pts = np.vstack([bases, first.qe_d, *[r.qe for r in runs.values()], *elbows])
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
                a.legend(fontsize=6, loc="upper right", ncol=n)
        artists.append((r, links, trail, tip, clock, err_lines))
    if title:
        fig.suptitle(wrap_title(title, 4.0 * k), fontsize=9)

    def update(t):
        for r, links, trail, tip, clock, err_lines in artists:
            kk = int(min(np.searchsorted(r.t, t + 1e-12, side="right") - 1, len(r.t) - 1))
            kk = max(kk, 0)
            qe = r.qe[kk]
            elbows = bases + l1[:, None] * np.column_stack([np.cos(r.qa[kk]), np.sin(r.qa[kk])])
            for i, ln in enumerate(links):
                ln.set_data([bases[i, 0], elbows[i, 0], qe[0]], [bases[i, 1], elbows[i, 1], qe[1]])
            trail.set_data(r.qe[: kk + 1, 0], r.qe[: kk + 1, 1])
            tip.set_data([qe[0]], [qe[1]])
            clock.set_text(f"t = {r.t[kk]:.3f} s")
            for e, lines in err_lines:
                for i, ln in enumerate(lines):
                    ln.set_data(r.t[: kk + 1], e[: kk + 1, i])
        return []

    return fig, update
