"""bench/peers_adrc.py (pi_robust against pyadrc): its command line, the reference derivatives it
feeds forward, and its shared plant loop against pi_robust.simulate. pyadrc comes with the test
extra (pip install ".[test]"); without it these tests fail, they do not skip. The built-in
ThreeMassChain only, so nothing is compiled."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import pyadrc  # noqa: F401  (a missing peer fails here)

import pi_robust as pr

SCRIPT = Path(__file__).resolve().parent.parent / "bench" / "peers_adrc.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("peers_adrc", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


def test_command_line(bench, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--help"])
    assert exc.value.code == 0 and "--out" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        bench.main(["--repeat", "0"])
    assert exc.value.code == 2 and "--repeat must be >= 1, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        bench.main(["--out", str(tmp_path / "missing" / "table.md")])
    assert exc.value.code == 2 and "does not exist" in capsys.readouterr().err


def test_reference_derivatives_match_finite_differences(bench):
    ref = pr.Constant(0.01) + pr.Step(-0.005, 0.5, omega=20.0, order=4) + pr.Sine(0.3, 2.0, 0.4)
    t, h = 0.61, 1e-4
    d = bench.signal_derivatives(ref, t, 3)
    assert d[0] == pytest.approx(float(ref(t)), abs=1e-15)
    lower = [bench.signal_derivatives(ref, t + s * h, 2) for s in (-1, 1)]
    for j in range(1, 4):  # central differences of the next lower derivative
        assert d[j] == pytest.approx((lower[1][j - 1] - lower[0][j - 1]) / (2 * h), rel=1e-6)


def test_shared_loop_equals_pi_robust_simulate(bench):
    sc = bench.chain_scenario(0.2)
    err = bench.check_loop(sc, sc.make_pi())
    assert err < 1e-12


def test_pyadrc_runs_in_the_shared_loop(bench):
    sc = bench.chain_scenario(0.1)
    n = int(round(sc.t_final / bench.TS)) + 1
    step = sc.make_adrc[0][1]()
    run = bench.closed_loop(sc.true_plant, sc.x0, step, t_final=sc.t_final, dt=sc.dt,
                            disturbance=bench._grid(sc.disturbance, sc.t_final, sc.dt), references=sc.references,
                            noise=np.zeros((3, n)))
    assert run.diverged_at is None and run.u.shape == (2, n) and np.all(np.isfinite(run.u))
    assert len(step.calls) == 2 * n  # one call per channel and sample, recorded for the timing replay
