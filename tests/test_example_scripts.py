"""The scripts under examples/ run and show what their docstrings claim (the quadrotor's and the
unicycle's: test_example_scripts_extended.py)."""

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("script", ["flexible_joint_arm.py", "two_link_manipulator.py", "damped_two_mass.py"])
def test_system_scripts_show_the_pi_advantage(compiled, script, capsys):
    module = runpy.run_path(str(EXAMPLES / script), run_name="example")
    rows = module["run"]()
    pi = max(rows["pi"]["max_abs_tracking_error"])
    classical = max(rows["luenberger"]["max_abs_tracking_error"])
    assert classical > 5 * pi
    assert "PI-observer" in capsys.readouterr().out


def test_walkthrough(tmp_path, capsys):
    module = runpy.run_path(str(EXAMPLES / "walkthrough.py"), run_name="example")
    metrics = module["main"](tmp_path)
    pi = metrics["PI-observer"]["max_abs_tracking_error"][0]
    classical = metrics["classical"]["max_abs_tracking_error"][0]
    assert pi < 1e-2 < classical
    assert (tmp_path / "walkthrough_tracking.png").stat().st_size > 1000
    assert "relative degree: (2,)" in capsys.readouterr().out


@pytest.mark.parametrize("script", ["magnetic_levitation.py", "quadruple_tank.py", "dc_motor.py"])
def test_general_class_scripts_write_their_figure(compiled, script, tmp_path, capsys, monkeypatch):
    """Run as a user would (the command line, --out DIR): the table and the figure."""
    monkeypatch.setattr("sys.argv", [script, "--out", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    out = capsys.readouterr().out
    assert "PI-observer" in out and "classical" in out
    figures = list(tmp_path.glob("*.png"))
    assert len(figures) == 1 and figures[0].stat().st_size > 10000


def test_fault_detection_script_detects_and_isolates(tmp_path, capsys, monkeypatch):
    """The FDI study on few runs (the README's numbers come from --runs 200 --faulty 20)."""
    import json

    monkeypatch.setattr("sys.argv", ["fault_detection.py", "--out", str(tmp_path), "--runs", "20", "--faulty", "2",
                                     "--false-alarm-rate", "0.1"])
    runpy.run_path(str(EXAMPLES / "fault_detection.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "false alarms on 20 new fault-free runs" in out
    data = json.loads((tmp_path / "fdi_three_mass_chain.json").read_text())
    glr = data["detectors"]["glr"]["faults"]
    assert all(f["detected"] == 2 and f["alarm_before_fault"] == 0 for f in glr.values())
    assert glr["1 mm bias of the x3 sensor"]["isolated_correctly"] == 2
    assert glr["20 % stiffness loss"]["parameter_isolated_correctly"] == 2
    assert (tmp_path / "fdi_three_mass_chain.png").stat().st_size > 10000
