"""A user's compiled law in its own package, named by ``module:Class``, runs on a platform
machine through ``rapm simulate``, ``rapm sweep --grid`` and ``rapm tune`` (issue 22,
"Done when"). The package is examples/platform_law (``rapm_joint_pid``, not installed:
put on ``sys.path`` here as a user's own source folder would be); its law registers a
platform kernel with ``rapm.control.platform_laws.register_platform_kernel``.

What is checked beyond "it ran": the law's own platform kernel is the one that runs
(its torques equal the closed form ``Kp e + Ki z + Kd de + f_a`` recomputed from the
logged estimate and reference), a slider's error is not wrapped where an angle's is,
and the result files carry its signal with the task dimension 3.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import rapm
from rapm.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PKG_SRC = ROOT / "examples" / "platform_law" / "src"
KIND = "rapm_joint_pid.law:JointPID"
TS = 0.002


@pytest.fixture(scope="module", autouse=True)
def _user_package_on_the_path():
    sys.path.insert(0, str(PKG_SRC))
    yield
    sys.path.remove(str(PKG_SRC))


def _experiment(tmp_path: Path, name: str = "4rrr", extra: str = "") -> Path:
    m = rapm.load_mechanism(name, task="any")
    x, y, phi = (float(v) for v in m.home)
    p = tmp_path / f"{name}_pid.toml"
    p.write_text(f"""
[experiment]
mechanism = "{name}"
sample_time = {TS}
scenario = "ideal"
seed = 0

[trajectory]
kind = "circle"
center = [{x}, {y}, {phi}]
radius = 0.01
speed = 0.1
duration = 0.3
ramp = 0.1
phi_amplitude = 0.05

[controller]
kind = "{KIND}"
{extra}
""")
    return p


def test_the_users_law_has_its_platform_kernel_registered():
    from rapm_joint_pid.law import JointPID, joint_pid_platform_step

    from rapm.control.platform_laws import platform_entry

    entry = platform_entry(JointPID)
    assert entry is not None and entry[0] is joint_pid_platform_step


@pytest.mark.parametrize("name", ["4rrr", "3prr"])
def test_simulate_runs_the_users_platform_kernel(name, tmp_path):
    """The torques the loop applied are the law's closed form, recomputed here from what
    the run logged (so the user's platform kernel ran, not a built-in's):
    ``z_k = clip(z_{k-1} + T_s e_k, +-z_max)``, ``tau = Kp e + Ki z + Kd (dqa_d - dqa_hat)``
    with ``e = qa_d - qa`` (ideal encoders: the reading is the plant's joint),
    ``dqa_d = S(qe_d) dqe_d``, no friction compensation; the clamp is hit."""
    kp, ki, kd, zmax = 1500.0, 5000.0, 13.0, 5e-6
    extra = f'Kp = {kp}\nKi = {ki}\nKd = {kd}\nz_max = {zmax}\nfriction_velocity = "none"'
    exp = _experiment(tmp_path, name, extra=extra)
    out = tmp_path / "sim"
    assert main(["simulate", str(exp), "--out", str(out)]) == 0
    d = json.loads((out / "metrics.json").read_text())
    (m,) = d["controllers"].values()
    assert d["experiment"]["controller_settings"]["Ki"] == ki
    # it tracks (within the circle's radius); how well is not what is tested here
    assert m["stable"] is True and m["max_task_error_m"] < 0.01
    assert 0 <= m["max_orientation_error_rad"] < 0.1
    with np.load(out / "results.npz") as z:
        key = next(k.split("/")[0] for k in z.files if k.endswith("/qe"))
        qa, qa_d, tau = z[f"{key}/qa"], z[f"{key}/qa_d"], z[f"{key}/tau"]
        qe_d, dqe_d = z[f"{key}/qe_d"], z[f"{key}/dqe_d"]
        dqa_hat, zint = z[f"{key}/signal/dqa_hat"], z[f"{key}/signal/z"]
        units = json.loads(str(z[f"{key}/signal_units_json"]))
    model = rapm.load_mechanism(name, task="any")
    n = model.n
    assert qe_d.shape == (151, 3) and tau.shape == zint.shape == (151, n)
    assert units["z"] == "rad s"
    e = qa_d - qa
    rrr = np.array([k == "RRR" for k in model.kinds])  # only these joints are angles
    e[:, rrr] = np.arctan2(np.sin(e[:, rrr]), np.cos(e[:, rrr]))
    zr = np.empty_like(e)
    prev = np.zeros(n)
    for k in range(len(e)):
        prev = np.clip(prev + TS * e[k], -zmax, zmax)
        zr[k] = prev
    np.testing.assert_allclose(zint, zr, rtol=0, atol=1e-15)
    assert np.isclose(np.max(np.abs(zint)), zmax, rtol=0, atol=1e-18)  # the clamp acted
    dqa_d = np.array([model.jacobian(q) @ v for q, v in zip(qe_d, dqe_d, strict=True)])
    closed = kp * e + ki * zint + kd * (dqa_d - dqa_hat)
    np.testing.assert_allclose(tau, closed, rtol=1e-9, atol=1e-9 * np.max(np.abs(tau)))


def test_sweep_grids_the_users_law_on_a_platform(tmp_path):
    exp = _experiment(tmp_path)
    out = tmp_path / "sw"
    argv = ["sweep", str(exp), "--grid", f"kind={KIND}", "--grid", "Kp=1000,2000"]
    argv += ["--scenario", "ideal", "--seeds", "1", "--after", "0.1", "--workers", "1"]
    argv += ["--out", str(out)]
    assert main(argv) == 0
    cells = json.loads((out / "sweep.json").read_text())["cells"]
    assert len(cells) == 2 and all(c["n_runs"] == 1 and c["n_stable"] == 1 for c in cells)
    assert {c["kind"] for c in cells} == {KIND} and {c["Kp"] for c in cells} == {1000.0, 2000.0}
    import pandas as pd

    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 2 and (runs["rms_orientation_error_rad"] >= 0).all()


def test_tune_tunes_the_users_law_on_a_platform(tmp_path):
    exp = _experiment(tmp_path)
    out = tmp_path / "t"
    argv = ["tune", str(exp), "--params", "Kp,Kd", "--scenario", "ideal", "--seeds", "1"]
    argv += ["--heldout", "1", "--trials", "2", "--after", "0.1", "--workers", "1"]
    argv += ["--out", str(out)]
    assert main(argv) == 0
    from rapm.experiments.run import load_experiment

    d = json.loads((out / "tune.json").read_text())
    assert d["n_trials"] == 2 and set(d["tuned_options"]) == {"Kp", "Kd"}
    tuned = load_experiment(out / "tuned.toml")
    assert tuned.mechanism == "4rrr" and KIND in (out / "tuned.toml").read_text()
