"""rapm animate: MP4 (imageio-ffmpeg), GIF (Pillow) and HTML, read back: frame count
and size."""

import imageio_ffmpeg
import pytest
from PIL import Image

from rapm.cli.main import main


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("anim")
    f = d / "e.toml"
    f.write_text(
        '[experiment]\nscenario = "ideal"\n[trajectory]\nkind = "circle"\nduration = 0.1\n'
        '[controller]\nkind = "apd"\n'
    )
    assert main(["simulate", str(f), "--out", str(d / "r")]) == 0
    return d / "r"


def test_gif_and_mp4_decode_with_the_asked_frames_and_size(results, tmp_path):
    args = ["animate", str(results), "--frames", "5", "--dpi", "40"]
    assert main([*args, "--out", str(tmp_path / "run.gif")]) == 0
    im = Image.open(tmp_path / "run.gif")
    assert im.n_frames == 5
    w, h = im.size
    assert (w, h) == (160, 304)  # 4.0 x 7.6 in at 40 dpi
    assert main([*args, "--out", str(tmp_path / "run.mp4")]) == 0
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "run.mp4"))
    meta = next(reader)
    assert tuple(meta["size"]) == (160, 304)
    frames = list(reader)
    assert len(frames) == 5 and len(frames[0]) == 160 * 304 * 3
    # frames differ (the machine moves)
    assert frames[0] != frames[-1]


def test_html_and_bad_arguments(results, tmp_path, capsys):
    out = tmp_path / "run.html"
    assert main(["animate", str(results), "--frames", "3", "--dpi", "30", "--out", str(out)]) == 0
    text = out.read_text()
    assert "<script" in text and text.count("data:image/png;base64") == 3
    assert main(["animate", str(results), "--out", str(tmp_path / "x.avi")]) == 2
    assert main(["animate", str(results), "--controller", "nope", "--out", str(out)]) == 2
    assert "--controller" in capsys.readouterr().err
    assert not list(tmp_path.glob(".*partial*"))


def test_two_controllers_side_by_side(results, tmp_path):
    """Two runs, two columns: the frame is twice as wide; a registered-law name works."""
    from rapm.results.load import load_runs
    from rapm.results.output import write_npz

    runs, settings = load_runs(results)
    (r,) = runs.values()
    d = tmp_path / "two"
    d.mkdir()
    write_npz(d / "results.npz", {"apd": r, "my_law": r}, settings)
    args = ["animate", str(d), "--controller", "apd", "--controller", "my_law"]
    assert main([*args, "--frames", "2", "--dpi", "40", "--out", str(tmp_path / "two.gif")]) == 0
    im = Image.open(tmp_path / "two.gif")
    assert im.n_frames == 2 and im.size == (320, 304)


def test_a_blitted_frame_is_the_full_redraw_and_the_figure_is_drawn_once(results, tmp_path):
    """Blitting: the figure is drawn in full once, whatever the number of frames (the
    old writer redrew it every frame), and a frame's pixels are those a full redraw of
    the same artists gives, to the bit."""
    from io import BytesIO

    import matplotlib.figure
    import numpy as np

    from rapm.mechanism import load_mechanism
    from rapm.plots import animation as anim
    from rapm.results.load import load_runs

    runs, _ = load_runs(results)
    mech = load_mechanism("shang2009")
    kept = []
    for dpi in (40, 100):  # at 40 dpi the legends touch the axes' frame
        fig, update, animated = anim._figure(runs, mech, "a title")
        fig.set_dpi(dpi)
        blit = anim._Blitter(fig, animated)
        r = next(iter(runs.values()))
        for t in (0.0, 0.5 * float(r.t[-1]), float(r.t[-1])):
            update(t)
            buf = BytesIO()
            fig.savefig(buf, format="rgba", dpi=dpi)  # a full draw, the animated artists too
            kept.append(blit._legends_clear())
            for clear in (kept[-1], False):  # legends kept, or redrawn
                blit._legends_clear = lambda clear=clear: clear
                blit.render()
                frame = np.array(fig.canvas.buffer_rgba())
                full = np.frombuffer(buf.getvalue(), dtype=np.uint8).reshape(frame.shape)
                assert np.array_equal(frame, full)
            del blit._legends_clear
        anim.plt.close(fig)
    assert any(kept) and not all(kept)  # both ways were taken

    draws = []
    real = matplotlib.figure.Figure.draw

    def counting(self, renderer):
        draws.append(1)
        return real(self, renderer)

    matplotlib.figure.Figure.draw = counting
    try:
        args = ["animate", str(results), "--frames", "6", "--dpi", "30"]
        assert main([*args, "--out", str(tmp_path / "run.gif")]) == 0
    finally:
        matplotlib.figure.Figure.draw = real
    assert len(draws) == 1
