"""Figures for papers: one colour and label per controller, formats and dpi, legends
outside the data, wrapped titles, str paths, and rapm plot re-drawing a folder."""

from pathlib import Path

import numpy as np
import pytest

from rapm.cli.main import main
from rapm.errors import ParameterError
from rapm.plots.save import parse_formats
from rapm.plots.style import builtin_colors, controller_style, register_style, wrap_title


def test_controller_styles_are_stable_and_distinct():
    assert controller_style("apd") == ("#1f77b4", "APD")
    assert controller_style("coordination_pinv")[1] == "Coordination (S⁺)"
    a, b = controller_style("my_law"), controller_style("other_law")
    assert a == controller_style("my_law")  # deterministic
    assert a[0] != b[0] and a[1] == "my law"
    names = [f"law{i}" for i in range(40)]
    colors = [controller_style(n)[0] for n in names]
    assert not set(builtin_colors()) & set(colors) and len(set(colors)) == len(colors)
    register_style("my_law", color="tab:pink", label="My law")
    assert controller_style("my_law") == ("#e377c2", "My law")
    with pytest.raises(ParameterError):
        register_style("x", color="not-a-colour")


def test_formats_and_titles():
    assert parse_formats("png, PDF,svg") == ("png", "pdf", "svg")
    for bad in ("jpg", ""):
        with pytest.raises(ParameterError):
            parse_formats(bad)
    long = "word " * 60
    lines = wrap_title(long, 7).split("\n")
    assert len(lines) > 1 and all(len(x) <= 100 for x in lines)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    return _sim(tmp_path_factory.mktemp("sim"))


def _sim(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text(
        '[experiment]\nscenario = "ideal"\n[trajectory]\nkind = "circle"\nduration = 0.2\n'
        '[controller]\nkind = "apd"\n'
    )
    out = tmp_path / "sim"
    assert main(["simulate", str(f), "--out", str(out)]) == 0
    return out


def test_paper_figures_str_path_pdf_svg_and_legend_outside(tmp_path, sim_dir):
    import matplotlib.pyplot as plt

    from rapm.plots import paper
    from rapm.results.load import load_runs

    runs, _ = load_runs(sim_dir)
    out = tmp_path / "figs"
    out.mkdir()
    names = paper.paper_figures(runs, str(out), "t " * 80, formats=("pdf", "svg"), dpi=100)
    assert sorted(names) == sorted(f"fig{i}.{s}" for i in (3, 4, 5, 6) for s in ("pdf", "svg"))
    assert (out / "fig3.pdf").read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in (out / "fig4.svg").read_bytes()[:2000]
    # the legend is below every axes: no overlap with the data area
    saved = {}
    orig = paper.save_figure

    def grab(fig, *a, **k):
        fig.canvas.draw()
        saved["fig"] = fig
        saved["boxes"] = [ax.get_window_extent() for ax in fig.axes]
        saved["legend"] = fig.legends[0].get_window_extent()
        return orig(fig, *a, **k)

    paper.save_figure = grab
    try:
        paper.fig_paths(runs, "title", out / "x")
    finally:
        paper.save_figure = orig
    leg = saved["legend"]
    assert all(leg.y1 <= b.y0 + 1e-6 for b in saved["boxes"])
    plt.close("all")


def test_rapm_plot_redraws_simulate_and_stability(tmp_path, sim_dir):
    import shutil

    sim = tmp_path / "sim"
    shutil.copytree(sim_dir, sim)
    for f in sim.glob("fig*.png"):
        f.unlink()
    assert main(["plot", str(sim), "--format", "png,svg", "--dpi", "72"]) == 0
    assert {p.name for p in sim.glob("fig*")} == {
        f"fig{i}.{s}" for i in (3, 4, 5, 6) for s in ("png", "svg")
    }
    from PIL import Image

    w, _ = Image.open(sim / "fig4.png").size
    assert 300 < w < 700  # 7 in at 72 dpi, tight bounding box
    st = tmp_path / "st"
    args = ["stability", "--R", "0,30", "--Ts", "2", "--map", "pinv", "--out", str(st)]
    assert main(args) == 0
    (st / "stability.png").unlink()
    assert main(["plot", str(st), "--out", str(tmp_path / "re"), "--format", "pdf"]) == 0
    assert (tmp_path / "re" / "stability.pdf").is_file()
    assert main(["plot", str(tmp_path)]) == 2  # nothing to draw: one line, status 2


def test_bad_figure_options_exit_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path), "--format", "bmp"]) == 2
    assert "--format" in capsys.readouterr().err
    assert main(["plot", str(tmp_path), "--dpi", "zero"]) == 2


def test_plot_identification_folder(tmp_path):
    from rapm.cli.cmd_plot import redraw

    n, T = 3, 50
    t = np.arange(T) * 0.002
    rng = np.random.default_rng(0)
    np.savez(
        tmp_path / "torques.npz",
        t=t,
        tau=rng.normal(size=(T, n)),
        tau_predicted=rng.normal(size=(T, n)),
        measured=rng.normal(size=(T, 2)),
        predicted=rng.normal(size=(T, 2)),
        residual_rms=np.float64(0.1),
        condition_number_scaled=np.float64(3.0),
        title=np.array("shang2009: a log"),
    )
    assert redraw(Path(tmp_path), Path(tmp_path), ("svg",), 100) == ["torques.svg"]


def test_str_paths_everywhere(tmp_path, sim_dir):
    """Every writer and reader of results takes a str as well as a Path."""
    from rapm.plots.paper import fig_panels
    from rapm.results.load import load_runs
    from rapm.results.output import ResultDir, write_json, write_npz

    runs, settings = load_runs(str(sim_dir))
    d = str(tmp_path)
    write_json(d + "/a.json", {"x": 1})
    write_npz(d + "/r.npz", runs, settings)
    assert load_runs(d + "/r.npz")[0].keys() == runs.keys()
    with ResultDir(d + "/rd") as rd:
        (rd.path("f.txt")).write_text("x")
        rd.commit()
    assert fig_panels(runs, "e_a", "e{i}", "c{i}", "t", d + "/p.png", dpi=50) == ["p.png"]
