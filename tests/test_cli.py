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
