"""bench/float32_observer.py (what float32 costs the paper's PI-observers, docs/user_guide/cpp.rst):
its bank in double is the C++ controller's own, sample for sample; its other forms are the same
update; its float32 runs lose what float32 loses; its command line refuses what it cannot run. The
built-in ThreeMassChain only, so nothing is compiled."""

import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import pi_robust as pr

SCRIPT = Path(__file__).resolve().parent.parent / "bench" / "float32_observer.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("float32_observer", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


@pytest.fixture(scope="module")
def recorded(bench):
    ctrl, ys, ws = bench.recorded(0.02, 1e-4, 500.0)
    core = ctrl.to_core(1e-4)
    core.reset(ys[0])
    states = []
    for y in ys:
        core.step(y)
        states.append(np.array(core.observer_state))
    return ctrl, ys, ws, np.array(states)


def test_double_bank_is_the_cpp_controllers(bench, recorded):
    ctrl, ys, ws, cpp = recorded
    assert ys.shape == (200, 3) and ws.shape == (200, 3)
    z = bench.Bank(ctrl, 1e-4).run(ys, ws, np.float64, "direct")
    # the C++ step sums each row in another order; equal to rounding, and here to the bit
    np.testing.assert_array_equal(z, cpp)


@pytest.mark.parametrize("form", ["innovation", "delta", "delta-innovation"])
def test_forms_are_the_same_update(bench, recorded, form):
    ctrl, ys, ws, cpp = recorded
    z = bench.Bank(ctrl, 1e-4).run(ys, ws, np.float64, form)
    scale = np.abs(cpp).max(axis=0)
    err = np.abs(z - cpp).max(axis=0) / scale
    assert err.max() < 1e-10  # measured: 1.3e-12 (delta, x3's lumped input)
    assert err.max() > 0.0  # another order of the same sums: not the direct form again


def test_float32_loses_and_quantization_is_a_sensor(bench, recorded):
    ctrl, ys, ws, cpp = recorded
    bank = bench.Bank(ctrl, 1e-4)
    scale = np.abs(cpp).max(axis=0)
    f32 = bench.relative_errors(bank.run(ys, ws, np.float32, "direct"), cpp, bank.chains)
    # float32 keeps 24 bits: more than rounding of double, far less than the estimates themselves
    assert len(f32) == 3 and all(1e-8 < e < 1e-2 for e in f32), f32
    # the double bank fed positions on a grid of q metres: the error shrinks with q
    errs = []
    for bits in (12, 16, 20):
        q = 1.0 / 2.0 ** bits
        z = bank.run(np.round(ys / q) * q, ws, np.float64, "direct")
        errs.append(float((np.abs(z - cpp).max(axis=0) / scale).max()))
    assert errs[0] > errs[1] > errs[2] > 0.0, errs
    with pytest.raises(ValueError, match="form must be one of"):
        bank.run(ys, ws, np.float64, "fast")


def test_bank_refuses_another_controller(bench):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, [(-10, -10), (-50,) * 4], observer="luenberger",
                                      observer_bandwidth=500.0, reference=(0.25, 0.3))
    with pytest.raises(ValueError, match="the paper's PI-observers, this controller's observers are 'luenberger'"):
        bench.Bank(ctrl, 1e-4)
    # a PI bank of another layout (a generated model without the extra observer of x2, say)
    other = types.SimpleNamespace(observer="pi", observer_orders=(2, 4))
    with pytest.raises(ValueError, match=r"chains of \(3, 5, 3\) states, this controller's are \(3, 5\)"):
        bench.Bank(other, 1e-4)


@pytest.mark.parametrize("argv, message", [
    (["--t-final", "0"], "--t-final must be > 0, got 0.0"),
    (["--t-final", "nan"], "--t-final must be > 0, got nan"),
    (["--sample-time=-1e-4"], "--sample-time must be > 0, got -0.0001"),
    (["--window", "1e-5"], "--window must be at least --sample-time (0.0001), got 1e-05"),
    (["--t-final", "1e-4", "--sample-time", "1e-3"], "--sample-time (0.001) must not exceed --t-final (0.0001)"),
    (["--bits", "16", "60"], "--bits must be in 1..52, got [16, 60]"),
])
def test_command_line_refuses(bench, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        bench.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_command_line_runs(bench, capsys):
    r = bench.main(["--t-final", "0.005", "--bits", "16", "--window", "0.002"])
    out = capsys.readouterr().out
    assert r["chains"] == [3, 5, 3] and set(r["float32"]) == set(bench.FORMS)
    assert "float32, direct" in out and "16 bits over 1 m" in out
    assert r["t_final"] == pytest.approx(0.005)
    # windows of 20, 20 and 10 samples; the largest of them is the whole run's figure
    bounds = [b for w in r["windows"] for b in (w["from"], w["to"])]
    assert bounds == pytest.approx([0, 0.002, 0.002, 0.004, 0.004, 0.005])
    assert np.max([w["errors"] for w in r["windows"]], axis=0) == pytest.approx(r["float32"]["direct"], rel=0)
