"""The paper's protocol on a platform machine (issue 22 items 3 and 4): ``rapm reproduce
--mechanism 4rrr`` on the machine's own circle (its metrics equal the same experiments
run alone; fig7 shows the angle), ``rapm stability --mechanism 4rrr`` (a cell equals its
run alone), ``rapm animate`` drawing the platform (the drawing closes every chain on
the platform: the links keep their lengths), and the refusals in one line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import rapm
from rapm.cli.main import main
from rapm.experiments.run import Experiment, run
from rapm.plots.animation import _platform_points
from rapm.simulation.result import metrics
from rapm.simulation.scenario import from_spec
from rapm.studies.reproduce import PAPER_CONTROLLERS, study_circle
from rapm.trajectories import Circle


def _err(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    return [e for e in err if not e.startswith("rapm: compiling")]  # once per process


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("preproduce") / "r"
    argv = ["reproduce", "--mechanism", "4rrr", "--phi-amplitude", "0.2", "--no-ablation"]
    rc = main([*argv, "--scenario", "realistic", "--out", str(out)])
    return rc, out


def test_the_machines_own_circle():
    m = rapm.load_mechanism("4rrr", task="any")
    c = study_circle(m, 0.002, 0.0, 0.2)
    assert c.center == tuple(m.home) and c.radius == 0.04 and c.speed == 0.2  # the paper's
    assert c.phi_amplitude == 0.2 and c.ramp == 0.0  # printed velocity step
    # the paper's circle itself on the point machine, whatever is asked of a platform
    assert study_circle(rapm.load_mechanism("shang2009"), 0.002) == Circle()


def test_reproduce_on_a_platform_writes_its_files(reproduced):
    rc, out = reproduced
    assert rc == 0
    for name in ("fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig7.png", "metrics.md"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    md = (out / "metrics.md").read_text()
    assert "orientation err" in md and "platform machine" in md


def test_reproduce_metrics_equal_the_runs_alone(reproduced):
    _, out = reproduced
    d = json.loads((out / "metrics.json").read_text())
    e = d["experiment"]
    m = rapm.load_mechanism("4rrr", task="any")
    traj = Circle(center=tuple(m.home), radius=0.04, speed=0.2, phi_amplitude=0.2)
    assert e["trajectory"] == traj.settings() and e["sample_time"] == 0.002
    for name, (kind, opts) in PAPER_CONTROLLERS.items():
        exp = Experiment(
            mechanism="4rrr",
            trajectory=traj,
            scenario=from_spec("realistic"),
            seed=0,
            controller=kind,
            controller_options=dict(opts),
        )
        alone = metrics(run(exp), after=0.3)
        got = d["controllers_steady_state"][name]
        assert got["verdict"] == alone["verdict"]
        for key in ("rms_orientation_error_rad", "max_orientation_error_rad", "rms_task_error_m"):
            a, b = got.get(key), alone.get(key)  # absent: diverged before the window
            assert (a is None and b is None) or math.isclose(a, b, rel_tol=1e-12), (name, key)
    # the finding this machine gives: the literal S^T map with R = 30 diverges at 2 ms
    assert not d["controllers"]["coordination_transpose"]["stable"]
    assert d["controllers"]["coordination_pinv"]["stable"] and d["controllers"]["apd"]["stable"]


def test_the_platform_drawing_keeps_every_link_length(reproduced):
    """The animation's chains, drawn from the pose alone, close on the platform: each
    RRR chain's elbow is l1 from its base and l2 from its attachment, and the
    attachments keep the platform's shape (their distances in the platform frame)."""
    from rapm.results.load import load_runs

    _, out = reproduced
    runs, _ = load_runs(out)
    m = rapm.load_mechanism("4rrr", task="any")
    r = runs["apd"]
    mid, att = _platform_points(m, r.qe)
    A = np.array([c.base for c in m.params.chains])
    l1 = np.array([c.active_length for c in m.params.chains])
    l2 = np.array([c.passive_length for c in m.params.chains])
    shape = mid.shape[:2]
    np.testing.assert_allclose(np.linalg.norm(mid - A, axis=2), np.broadcast_to(l1, shape))
    np.testing.assert_allclose(np.linalg.norm(att - mid, axis=2), np.broadcast_to(l2, shape))
    c = np.array([ch.attachment for ch in m.params.chains])
    d0 = np.linalg.norm(c[:, None] - c[None], axis=2)
    d = np.linalg.norm(att[:, :, None] - att[:, None], axis=3)
    np.testing.assert_allclose(d, np.broadcast_to(d0, d.shape), atol=1e-12)
    # the outline's centre is the pose's origin (a centred square platform)
    np.testing.assert_allclose(att.mean(axis=1), r.qe[:, :2], atol=1e-12)


def test_animate_draws_the_platform(reproduced, tmp_path):
    _, out = reproduced
    gif = tmp_path / "run.gif"
    assert main(["animate", str(out), "--out", str(gif), "--frames", "3"]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 3


def test_animate_refuses_a_point_machine_for_platform_runs(reproduced, tmp_path, capsys):
    _, out = reproduced
    gif = tmp_path / "run.gif"
    argv = ["animate", str(out), "--out", str(gif), "--mechanism", "fourchain", "--frames", "2"]
    assert main(argv) == 2
    err = _err(capsys)
    assert len(err) == 1 and err[0].startswith("rapm animate: error: --mechanism ="), err
    assert not gif.exists()


def test_phi_swing_on_a_point_machine_is_refused(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["reproduce", "--phi-amplitude", "0.1", "--out", str(out)]) == 2
    err = _err(capsys)
    assert len(err) == 1 and err[0].startswith("rapm reproduce: error: --phi-amplitude ="), err
    assert not out.exists()


def test_stability_on_a_platform_cell_equals_its_run(tmp_path):
    out = tmp_path / "s"
    argv = ["stability", "--mechanism", "4rrr", "--R", "5", "--Ts", "2", "--map", "pinv"]
    assert main([*argv, "--out", str(out)]) == 0
    d = json.loads((out / "stability.json").read_text())
    cell = d["maps"]["pinv"]
    assert cell["stable"] == [[True]]
    m = rapm.load_mechanism("4rrr", task="any")
    exp = Experiment(
        mechanism="4rrr",
        trajectory=study_circle(m, 0.002),
        controller="coordination",
        controller_options={"R": 5.0, "P": 100.0, "Kd": 210.0, "map": "pinv"},
        integrator="rk4",
        sample_time=0.002,
        substeps=10,
    )
    alone = metrics(run(exp), after=0.3)
    assert math.isclose(
        cell["rms_tracking_error_rad"][0][0],
        float(np.mean(alone["rms_tracking_error_rad"])),
        rel_tol=1e-12,
    )
    assert math.isclose(
        cell["rms_orientation_error_rad"][0][0], alone["rms_orientation_error_rad"], rel_tol=1e-12
    )
    assert (out / "stability.png").is_file()


def _fake_runs(m: int, seed: int = 0):
    """Two runs' series (seeded), with the attributes the paper figures read."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    N, n = 101, 4
    t = np.arange(N) * 0.002
    out = {}
    for name in ("apd", "coordination_pinv"):
        qe_d = np.column_stack([0.3 + 0.04 * np.cos(5 * t), 0.3 + 0.04 * np.sin(5 * t)])
        if m == 3:
            qe_d = np.column_stack([qe_d, 0.2 * np.sin(5 * t)])
        qe = qe_d + 1e-4 * rng.standard_normal((N, m))
        out[name] = SimpleNamespace(
            t=t,
            qe=qe,
            qe_d=qe_d,
            e_task=qe_d - qe,
            e_a=1e-4 * rng.standard_normal((N, n)),
            eps_a=1e-4 * rng.standard_normal((N, n)),
            tau=rng.standard_normal((N, n)),
            stable=True,
            controller=name,
            color="",
            label="",
        )
    return out


def test_the_figures_plot_position_and_angle_apart(tmp_path, monkeypatch):
    """fig3's error is the position's on a platform (the old figure took the norm of
    [ex, ey, ephi], metres and radians together); fig7 plots phi and its error; a point
    machine's runs get no fig7."""
    import rapm.plots.paper as paper

    figs = {}

    def capture(fig, path, formats=None, dpi=None):
        figs[Path(path).name] = fig
        return [Path(path).name + ".png"]

    monkeypatch.setattr(paper, "save_figure", capture)
    runs = _fake_runs(3)
    names = paper.paper_figures(runs, tmp_path, "t")
    assert names == ["fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig7.png"]
    err_ax = figs["fig3"].axes[1]
    for line, r in zip(err_ax.lines, runs.values(), strict=True):
        np.testing.assert_array_equal(
            line.get_ydata(), 1e3 * np.linalg.norm(r.e_task[:, :2], axis=1)
        )
    phi_ax, ephi_ax = figs["fig7"].axes[:2]
    np.testing.assert_array_equal(phi_ax.lines[0].get_ydata(), runs["apd"].qe_d[:, 2])
    for line, r in zip(ephi_ax.lines, runs.values(), strict=True):
        np.testing.assert_array_equal(line.get_ydata(), 1e3 * r.e_task[:, 2])
    figs.clear()
    assert paper.paper_figures(_fake_runs(2), tmp_path, "t") == [
        "fig3.png",
        "fig4.png",
        "fig5.png",
        "fig6.png",
    ]


STUDY = Path(__file__).resolve().parents[1] / "docs" / "platform_study"


def test_the_committed_study_is_what_its_commands_say():
    """docs/platform_study: every tuning's settings are run.sh's (trials, budget,
    objective, draws), its tuned file holds tune.json's options, summary.json scored
    those options, and the page carries summary.md as it is."""
    from rapm.experiments.run import load_experiment

    summary = json.loads((STUDY / "summary.json").read_text())
    page = (STUDY.parent / "platform_study.md").read_text()
    assert (STUDY / "summary.md").read_text() in page
    run_sh = (STUDY / "run.sh").read_text()
    assert "--trials 40" in run_sh and "peak_torque<=apd-paper" in run_sh
    for case, got in summary["cases"].items():
        plant = case.split("_")[0]
        for law, e in got["laws"].items():
            d = json.loads((STUDY / case / law / "tune.json").read_text())
            s = d["settings"]
            assert s["trials"] == 40 and s["budget"] == "peak_torque<=apd-paper"
            assert s["objective"] == "rms_e_a" and s["margin"] == 0
            assert (s["seeds"], s["heldout"]) == ((1, 1) if plant == "ideal" else (4, 10))
            assert s["base_experiment"]["scenario"]["name"] == plant
            assert s["heldout_seed_values"] == got["heldout_seeds"]
            tuned = load_experiment(STUDY / case / law / "tuned.toml")
            assert tuned.controller_options == {**tuned.controller_options, **d["tuned_options"]}
            assert e["tuned_options"] == d["tuned_options"]


def test_internal_torque_through_the_interface():
    """The interface's internal torque (studies.internal_torque) equals the point
    machine's compiled kernel on shang2009, and on the 4-RRR (n - m = 1) the component
    of tau along the unit null vector of S^T (from the SVD): |N tau| = |v . tau|; a
    torque S (S^T S)^-1 f has none."""
    from rapm.simulation.result import internal_torque
    from rapm.studies.internal_torque import internal_torque_norms

    rng = np.random.default_rng(7)
    point = rapm.load_mechanism("shang2009")
    qe = np.array([0.29, 0.25]) + 0.03 * rng.uniform(-1, 1, (20, 2))
    tau = rng.standard_normal((20, 3))
    np.testing.assert_allclose(
        internal_torque_norms(point, qe, tau), internal_torque(point.P, qe, tau), rtol=1e-10
    )
    m = rapm.load_mechanism("4rrr", task="any")
    poses = np.array([0.3, 0.3, 0.0]) + np.array([0.03, 0.03, 0.2]) * rng.uniform(-1, 1, (20, 3))
    tau = rng.standard_normal((20, 4))
    got = internal_torque_norms(m, poses, tau)
    for k, x in enumerate(poses):
        S = m.jacobian(x)
        v = np.linalg.svd(S.T)[2][-1]  # the null direction of S^T (4 x 3 -> one)
        np.testing.assert_allclose(S.T @ v, 0.0, atol=1e-12)
        np.testing.assert_allclose(got[k], abs(v @ tau[k]), rtol=1e-10)
        f = rng.standard_normal(3)
        ranged = S @ np.linalg.solve(S.T @ S, f)
        assert internal_torque_norms(m, x[None], ranged[None])[0] < 1e-12 * np.linalg.norm(ranged)
