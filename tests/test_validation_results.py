"""Input checks of results, batches, signals, faults and the file writer: each argument checked at the call."""

import math
import os

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import _validation as V
from pi_robust import faults as F
from pi_robust import signals as S
from pi_robust.batch import Scenario, simulate_batch


@pytest.fixture(scope="module")
def result():
    return pr.simulate(pr.ThreeMassChain(), pr.paper_controller(), t_final=0.01, dt=1e-4)


# ---- simulate_batch: the default settling time -----------------------------------------------

def test_batch_default_settling_time_is_half_the_run_as_in_metrics():
    plant, ctrl = pr.ThreeMassChain(), pr.paper_controller()
    out = simulate_batch([Scenario(plant, ctrl, disturbance=[5, 0, 0])], t_final=0.01, dt=1e-4, progress=False)
    assert out.info["settling_time"] == 0.005
    m = pr.simulate(plant, ctrl, t_final=0.01, dt=1e-4, disturbance=[5, 0, 0]).metrics()
    assert m["settling_time"] == pytest.approx(0.005)
    np.testing.assert_allclose(out.table["max_abs_tracking_error_x1"], m["max_abs_tracking_error"][0], rtol=1e-12)
    with pytest.raises(ValueError, match=r"settling_time must lie in \[0, t_final"):
        simulate_batch([Scenario(plant, ctrl)], t_final=0.01, dt=1e-4, settling_time=0.02, progress=False)


# ---- SimulationResult ------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["labels", "names", "units"])
@pytest.mark.parametrize("field", [["x"], 5, None])
def test_field_must_be_a_str(result, method, field):
    with pytest.raises(TypeError, match=r"field must be a str, one of \['x'"):
        getattr(result, method)(field)


def test_labels_still_work(result):
    assert result.labels("x")[0] == "x1 [m]"


def test_to_pandas_needs_at_least_one_field(result):
    pytest.importorskip("pandas")
    with pytest.raises(ValueError, match="fields must name at least one field"):
        result.to_pandas([])
    assert list(result.to_pandas(["u"]).columns.get_level_values(0).unique()) == ["u"]


def test_save_to_a_missing_directory_names_the_path(result, tmp_path):
    dest = tmp_path / "missing" / "r.npz"
    with pytest.raises(FileNotFoundError, match=r"path '.*missing/r\.npz': the directory '.*missing' does not exist") as exc:
        result.save(dest)
    assert ".tmp" not in str(exc.value)
    assert result.save(str(tmp_path / "r.npz")) == tmp_path / "r.npz"
    assert pr.SimulationResult.load(tmp_path / "r.npz").t.size == result.t.size


@pytest.mark.parametrize("path", [None, 5, b"r.npz", ["r.npz"]])
def test_save_path_of_wrong_type(result, path):
    with pytest.raises(TypeError, match=r"path must be a path \(str or os\.PathLike\)"):
        result.save(path)


def test_plot_to_a_missing_directory(result, tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with pytest.raises(FileNotFoundError, match=r"path '.*nowhere/p\.png': the directory"):
        result.plot(path=tmp_path / "nowhere" / "p.png")
    plt.close("all")


def test_write_atomic_destination_checks(tmp_path):
    afile = tmp_path / "a.txt"
    V.write_atomic(afile, lambda fh: fh.write("x"), binary=False)
    assert afile.read_text() == "x"
    with pytest.raises(NotADirectoryError, match=r"path '.*a\.txt/b\.txt': '.*a\.txt' is not a directory"):
        V.write_atomic(afile / "b.txt", lambda fh: fh.write("y"), binary=False)
    with pytest.raises(IsADirectoryError, match=r"path '.*' is a directory"):
        V.write_atomic(tmp_path, lambda fh: fh.write("y"), binary=False)
    with pytest.raises(TypeError, match=r"^path must be a path \(str or os\.PathLike\), got None of type NoneType$"):
        V.write_atomic(None, lambda fh: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]  # no temporary file left


# ---- signals -----------------------------------------------------------------------------------

SIGNALS = [S.Constant(1.0), S.Step(1.0, 0.5), S.Step(1.0, 0.0, omega=5.0, order=3), S.Sine(1.0, 5.0),
           S.Table([0, 1], [0, 1]), S.Sum([S.Constant(1), S.Sine(1, 2)])]


@pytest.mark.parametrize("signal", SIGNALS, ids=repr)
@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf, np.float64("nan"), np.array(math.nan),
                               np.float32("inf"), [0.0, math.nan], np.array([[0.0], [math.inf]])],
                         ids=repr)
def test_signal_time_must_be_finite(signal, t):
    with pytest.raises(ValueError, match="t must be finite"):
        signal(t)


@pytest.mark.parametrize("signal", SIGNALS, ids=repr)
def test_signal_finite_times_still_evaluate(signal):
    t = np.array([[0.0, 0.25], [0.5, 1.0]])
    values = signal(t)
    assert values.shape == (2, 2)
    assert values[1, 0] == signal(0.5) == signal(np.float64(0.5)) == signal(np.array(0.5))
    assert signal(1) == signal(1.0)


def test_step_order_as_0d_integer_array():
    step = S.Step(1.0, 0.0, omega=5.0, order=np.array(3))
    assert step.order == 3 and type(step.order) is int
    assert step(0.4) == S.Step(1.0, 0.0, omega=5.0, order=3)(0.4)


@pytest.mark.parametrize("order, exc", [(np.array(3.0), TypeError), (2.5, TypeError), (True, TypeError),
                                        ("3", TypeError), (13, ValueError), (np.array(0), ValueError)])
def test_step_order_rejected(order, exc):
    with pytest.raises(exc, match=r"Step: order must be an integer in \[1, 12\]"):
        S.Step(1.0, 0.0, omega=5.0, order=order)


def test_step_at_a_negative_time_has_begun_at_zero():
    assert S.Step(2.0, -1.0)(0.0) == 2.0
    shaped = S.Step(1.0, -0.1, omega=10.0, order=1)
    assert shaped(0.0) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-14)


@pytest.mark.parametrize("call", [lambda: S.as_signals([1.0, 2.0], 2, 5),
                                  lambda: S.as_signals([S.Constant(1.0)], 1, None),
                                  lambda: S.as_signal(1.0, ["d"])])
def test_as_signals_name_must_be_a_str(call):
    with pytest.raises(TypeError, match=r"as_signals?: name must be a str"):
        call()


def test_as_signals_with_a_name_still_converts():
    out = S.as_signals([1.0, S.Sine(1, 2)], 2, "disturbance")
    assert out[0].value == 1.0 and isinstance(out[1], S.Sine)


@pytest.mark.parametrize("call, match", [
    (lambda: S.Constant(1.0) * S.Sine(1.0, 2.0), r"multiplied by a real number only.*Constant \* Sine"),
    (lambda: S.Sine(1.0, 2.0) / S.Constant(1.0), r"divided by a real number only.*Sine / Constant"),
    (lambda: S.Constant(1.0) + "a", r"unsupported operand type\(s\) for \+: 'Constant' and 'str'"),
])
def test_unsupported_signal_arithmetic(call, match):
    with pytest.raises(TypeError, match=match):
        call()


# ---- faults --------------------------------------------------------------------------------------

@pytest.mark.parametrize("make, exc, match", [
    (lambda: F.ActuatorBias(None, 1.0, 0.0), TypeError, r"ActuatorBias: input must be an input name"),
    (lambda: F.ActuatorBias("", 1.0, 0.0), ValueError, r"ActuatorBias: input must be .* got the empty str"),
    (lambda: F.ActuatorGain(1.5, 0.5, 0.0), TypeError, r"ActuatorGain: input must be an input name"),
    (lambda: F.SensorBias(None, 1.0, 0.0), TypeError, r"SensorBias: output must be a measured signal's name"),
    (lambda: F.SensorDrift("", 1.0, 0.0), ValueError, r"SensorDrift: output must be .* got the empty str"),
    (lambda: F.SensorDrift(-1, 1.0, 0.0), ValueError, r"SensorDrift: output must be an integer >= 0"),
    (lambda: F.ParameterChange("", 1.0, 0.0), ValueError, r"ParameterChange: name must be a parameter name"),
    (lambda: F.ParameterChange(None, 1.0, 0.0), TypeError, r"ParameterChange: name must be a parameter name"),
])
def test_fault_target_checked_when_built(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_fault_targets_accepted():
    assert F.ActuatorGain("u1", -1.0, 0.0).factor == -1.0  # a reversed sign is allowed (documented)
    assert F.SensorBias(np.int64(1), 0.5, 0.0).output == 1
    assert F.ParameterChange("m", 0.4, 0.1).name == "m"


# ---- _validation: bools inside lists, 0-d integer arrays ----------------------------------------

@pytest.mark.parametrize("value, where", [([True, 1.0], "True at index 0"), ([1.0, np.False_], "False_ at index 1"),
                                          ([(1.0, 10), (-10, True)], r"True at index \(1, 1\)"),
                                          ([np.array([True]), np.array([1.0])], "at index 0")])
def test_real_array_rejects_bools_among_numbers(value, where):
    with pytest.raises(TypeError, match=f"gains must hold real numbers, not bools, got the bool .*{where}"):
        V.real_array(value, "gains")
    with pytest.raises(TypeError, match=f"reference must hold real numbers, not bools, got the bool .*{where}"):
        V.vector(value, "reference")


def test_real_array_still_takes_numbers():
    np.testing.assert_array_equal(V.real_array([1, 2.0, np.int64(3)], "x"), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(V.real_array(((1.0, 2.0), [3, 4]), "x"), [[1.0, 2.0], [3.0, 4.0]])


def test_integer_accepts_0d_integer_arrays_only():
    assert V.integer(np.array(3), "n", minimum=0) == 3
    with pytest.raises(TypeError, match="n must be an integer >= 0"):
        V.integer(np.array(3.0), "n", minimum=0)
