import json

import pytest

from pi_robust.cli import main


def test_paper_command_writes_figures_and_metrics(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path)]) == 0
    for name in ("fig3_tracking.png", "fig4_disturbances.png", "fig_velocities.png", "metrics.json",
                 "result_pi.npz", "result_luenberger.npz"):
        assert (tmp_path / name).stat().st_size > 1000 or name == "metrics.json"
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    pi = metrics["runs"]["PI-observer (proposed)"]
    classical = metrics["runs"]["Luenberger (classical)"]
    assert max(pi["max_abs_tracking_error"]) < 1e-3
    assert classical["max_abs_tracking_error"][0] > 0.1
    checks = metrics["analytic_checks"]
    assert checks["classical_x1_steady_error_simulated"] == pytest.approx(
        checks["classical_x1_steady_error_predicted"], rel=1e-6)
    assert "max |e|" in capsys.readouterr().out


def test_paper_command_reports_divergence(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path), "--sample-time", "1e-3"]) == 2
    assert "diverged at t =" in capsys.readouterr().err


def test_paper_command_reports_bad_argument(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path), "--t-final", "-1"]) == 2
    assert "t_final" in capsys.readouterr().err


def test_version_and_help(capsys):
    import pi_robust

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"pi-robust {pi_robust.__version__}"
    with pytest.raises(SystemExit):
        main(["paper", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    assert "``" not in text and ":func:" not in text  # no reST markup
    assert "(default: 500.0)" in text and "(default: 2.0)" in text
    assert "(default: None)" not in text and "(default: False)" not in text


def test_failed_run_leaves_no_output_folder(tmp_path, capsys):
    out = tmp_path / "new" / "results"
    assert main(["paper", "--out", str(out), "--sample-time", "1e-3", "--t-final", "0.3"]) == 2
    assert "diverged" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
    existing = tmp_path / "existing"
    existing.mkdir()
    assert main(["paper", "--out", str(existing), "--t-final", "-1"]) == 2
    assert existing.is_dir()  # a folder that was there stays


def test_t_final_not_a_multiple_of_the_step(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["paper", "--out", str(out), "--t-final", "0.10004"]) == 2
    err = capsys.readouterr().err
    assert "use --t-final 0.1 (1000 steps) or --t-final 0.1001 (1001 steps), or add --round-to-step" in err
    assert not out.exists()
    assert main(["paper", "--out", str(out), "--t-final", "0.10004", "--round-to-step"]) == 0
    assert "rounded to the nearest step, t_final = 0.1 s" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["t_final"] == pytest.approx(0.1) and metrics["t_final_requested"] == 0.10004
    from pi_robust import SimulationResult

    assert SimulationResult.load(out / "result_pi.npz").t[-1] == pytest.approx(0.1)


def test_run_paper_validates_out():
    from pi_robust.cli import run_paper

    with pytest.raises(TypeError, match=r"out must be a path"):
        run_paper(3)


def test_no_command_shows_the_help(capsys):
    import subprocess
    import sys

    assert main([]) == 2
    err = capsys.readouterr().err
    assert "usage: pi-robust" in err and "paper" in err and "analyze" in err
    out = subprocess.run([sys.executable, "-m", "pi_robust"], capture_output=True, text=True)
    assert out.returncode == 2 and "--cmakedir" in out.stderr and "directory of pi_robustConfig.cmake" in out.stderr


def test_analyze_help_explains_every_option(capsys):
    from pi_robust.analysis import main_analyze

    with pytest.raises(SystemExit):
        main_analyze(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "the proposed design (PI-observers) or the classical one" in text
    assert "OBSERVER_BANDWIDTH" not in text and "SAMPLE_TIME" not in text and "--observer-bandwidth W" in text


def test_analyze_command_is_dispatched_and_validates(capsys):
    from pi_robust.cli import main

    assert main(["analyze", "--sample-time=-1e-4"]) == 2
    assert "sample_time" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    assert "analyze" in capsys.readouterr().out
