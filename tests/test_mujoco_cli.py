"""``rapm export-mjcf`` and the bad-input paths of rapm.mujoco: an unassemblable
keyframe and a missing MuJoCo each end with one clear message, never a traceback."""

import sys

import numpy as np
import pytest

import rapm
import rapm.cli.main as cli
from rapm.model.loading import dumps
from rapm.mujoco import INSTALL_HINT, MujocoNotInstalledError, MujocoPlant, mechanism_to_mjcf
from rapm.mujoco.mjcf import compile_mjcf


@pytest.fixture
def run_cli(monkeypatch):
    """``rapm`` with only this subcommand registered (the others are not under test)."""
    monkeypatch.setattr(cli, "COMMANDS", ("export_mjcf",))

    def run(*argv):
        return cli.main(list(argv))

    return run


@pytest.fixture
def no_mujoco(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises


def test_export_loads_untouched_in_mujoco(run_cli, tmp_path, capsys):
    mujoco = pytest.importorskip("mujoco")
    out = tmp_path / "shang.xml"
    assert run_cli("export-mjcf", "shang2009", "-o", str(out)) == 0
    assert "wrote" in capsys.readouterr().out
    model = mujoco.MjModel.from_xml_path(str(out))  # as MuJoCo's viewer loads it
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tips = [model.site(f"chain{i}_tip").id for i in (1, 2, 3)]
    assert np.ptp(data.site_xpos[tips], axis=0).max() < 1e-12  # closed at qpos0
    np.testing.assert_allclose(model.dof_frictionloss[0::2], 0.35)  # native friction
    data.ctrl[:] = [0.8, -0.6, 0.2]
    for _ in range(1000):  # 0.2 s driven in MuJoCo alone: the loop stays closed
        mujoco.mj_step(model, data)
    assert np.ptp(data.site_xpos[tips], axis=0).max() < 1e-8
    assert np.linalg.norm(data.site_xpos[tips[0], :2] - [0.29, 0.25]) > 1e-3  # it moved


def test_export_options(run_cli, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    out = tmp_path / "four.xml"
    assert (
        run_cli(
            "export-mjcf",
            "fourchain",
            "-o",
            str(out),
            "--at",
            "0.27",
            "0.24",
            "--timestep",
            "1e-4",
            "--integrator",
            "implicitfast",
            "--closure-timeconst",
            "0.02",
            "--friction",
            "none",
        )
        == 0
    )
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.opt.timestep == 1e-4 and model.neq == 3
    np.testing.assert_allclose(model.eq_solref[:, 0], 0.02)
    assert np.all(model.dof_frictionloss == 0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(
        data.site_xpos[model.site("effector").id, :2], [0.27, 0.24], atol=1e-12
    )


def test_unassemblable_keyframe_is_one_line(run_cli, tmp_path, capsys):
    pytest.importorskip("mujoco")
    out = tmp_path / "x.xml"
    assert run_cli("export-mjcf", "shang2009", "-o", str(out), "--at", "1", "1") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be assembled at its keyframe" in err
    assert "Traceback" not in err and not out.exists()


def test_unassemblable_home_in_a_file(run_cli, tmp_path, capsys):
    text = dumps(rapm.load_mechanism("fivebar").params)
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("home = [0.0, 0.3]", "home = [3.0, 3.0]"))
    assert "home = [3.0, 3.0]" in bad.read_text()
    assert run_cli("export-mjcf", str(bad), "-o", str(tmp_path / "y.xml")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be assembled" in err


def test_missing_mujoco_is_one_clear_message(run_cli, no_mujoco, tmp_path, capsys):
    assert run_cli("export-mjcf", "shang2009", "-o", str(tmp_path / "z.xml")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "MuJoCo is not installed" in err and "pip install 'rapm[mujoco]'" in err


def test_missing_mujoco_in_the_api(no_mujoco):
    m = rapm.load_mechanism("shang2009")
    with pytest.raises(MujocoNotInstalledError, match=INSTALL_HINT.replace("[", "\\[")):
        MujocoPlant(m)
    with pytest.raises(MujocoNotInstalledError):
        compile_mjcf("<mujoco/>")
    assert isinstance(MujocoNotInstalledError(), rapm.RapmError)
    assert "<connect" in mechanism_to_mjcf(m)  # generating the text needs no MuJoCo


@pytest.mark.parametrize("preset", ["4rrr", "3rrr", "3prr", "4rpr"])
def test_export_of_a_platform_loads_in_mujoco_at_its_home_pose(run_cli, tmp_path, preset):
    """A platform's file: the pose on the first three joints, two joints and one motor per
    chain, one closure per chain, the keyframe at the home pose; the file is the text
    compile_mechanism checked assembled."""
    mujoco = pytest.importorskip("mujoco")
    from rapm.mechanism import load_mechanism
    from rapm.mujoco import compile_mechanism

    m = load_mechanism(preset, task="any")
    out = tmp_path / f"{preset}.xml"
    assert run_cli("export-mjcf", preset, "-o", str(out)) == 0
    model = mujoco.MjModel.from_xml_path(str(out))  # as MuJoCo's viewer loads it
    assert (model.nq, model.nu, model.neq) == (3 + 2 * m.n, m.n, m.n)
    key = model.key("assembled").id
    np.testing.assert_allclose(model.key_qpos[key][:3], m.home, atol=1e-12)
    assert out.read_text() == compile_mechanism(m, joint_friction="native")[1]


@pytest.mark.parametrize(
    ("args", "field"),
    [(["--at", "0.3", "0.3"], "--at"), (["--at", "0.3", "0.3", "0.0", "1"], "--at")],
)
def test_export_of_a_platform_refuses_a_point_pose(run_cli, tmp_path, capsys, args, field):
    out = tmp_path / "x.xml"
    assert run_cli("export-mjcf", "4rrr", "-o", str(out), *args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"rapm export-mjcf: error: {field} = "), err
    assert not out.exists()


def test_export_of_a_point_machine_refuses_a_pose(run_cli, tmp_path, capsys):
    assert (
        run_cli("export-mjcf", "shang2009", "-o", str(tmp_path / "x.xml"), "--at", "1", "2", "3")
        == 2
    )
    assert "--at = [1.0, 2.0, 3.0]: must be 2 numbers" in capsys.readouterr().err
