"""Tests of pi_robust.signals."""

import numpy as np
import pytest
from scipy.interpolate import interp1d

from pi_robust.signals import (
    Constant,
    Signal,
    Sine,
    Sum,
    Table,
    as_signal,
    as_signals,
)

T = np.linspace(-3.0, 7.0, 41)


def test_constant_evaluates_to_value_everywhere():
    c = Constant(2.5)
    np.testing.assert_array_equal(c(T), np.full(T.shape, 2.5))
    assert c.value == 2.5
    assert c._components() == (2.5, [], [])


def test_sine_matches_numpy():
    s = Sine(0.3, omega=2.0, phase=0.5)
    np.testing.assert_allclose(s(T), 0.3 * np.sin(2.0 * T + 0.5), rtol=0, atol=1e-15)
    assert s._components() == (0.0, [(0.3, 2.0, 0.5)], [])


def test_sine_default_phase_is_zero():
    s = Sine(1.0, 3.0)
    assert s.phase == 0.0
    assert s(np.pi / 6) == pytest.approx(1.0, abs=1e-15)


def test_scalar_in_gives_float_out_and_shape_is_kept():
    for sig in (Constant(1.0), Sine(1.0, 1.0), Table([0.0, 1.0], [0.0, 2.0]), Sum([1.0, Sine(1, 2)])):
        out = sig(0.25)
        assert type(out) is float
        assert type(sig(np.float64(0.25))) is float
        grid = np.zeros((2, 3))
        arr = sig(grid)
        assert isinstance(arr, np.ndarray) and arr.shape == (2, 3)
        assert sig([0.0, 1.0]).shape == (2,)


def test_integer_time_is_accepted():
    assert Sine(2.0, 1.0)(1) == pytest.approx(2.0 * np.sin(1.0))


def test_sum_flattens_and_totals_components():
    a = Sine(1.0, 2.0)
    b = Sine(0.5, 3.0, 0.1)
    tab = Table([0.0, 1.0], [1.0, 3.0])
    s = (1.0 + a) + (Constant(2.0) + b) + tab + 0.25
    assert isinstance(s, Sum)
    assert all(not isinstance(term, Sum) for term in s.terms)
    assert len(s.terms) == 6
    constant, sines, tables = s._components()
    assert constant == pytest.approx(3.25)
    assert sines == [(1.0, 2.0, 0.0), (0.5, 3.0, 0.1)]
    assert len(tables) == 1
    np.testing.assert_array_equal(tables[0][0], [0.0, 1.0])
    np.testing.assert_array_equal(tables[0][1], [1.0, 3.0])
    expected = 3.25 + np.sin(2.0 * T) + 0.5 * np.sin(3.0 * T + 0.1) + np.interp(T, [0, 1], [1, 3])
    np.testing.assert_allclose(s(T), expected, rtol=0, atol=1e-14)


def test_sum_of_sums_is_one_sum():
    inner = Sum([Sum([Constant(1.0), Constant(2.0)]), Sine(1.0, 1.0)])
    outer = Sum([inner, inner])
    assert len(outer.terms) == 6
    assert outer._components()[0] == 6.0


def test_empty_sum_is_zero():
    np.testing.assert_array_equal(Sum([])(T), np.zeros_like(T))
    assert Sum([])._components() == (0.0, [], [])


def test_radd_with_number_and_numpy_scalar():
    s = np.float64(2.0) + Sine(1.0, 1.0)
    assert isinstance(s, Sum)
    assert s._components()[0] == 2.0
    assert (3 + Constant(1.0))(0.0) == 4.0


def test_negation_subtraction_and_scaling_keep_kind():
    sine = Sine(2.0, 1.5, 0.2)
    neg = -sine
    assert isinstance(neg, Sine) and neg.amplitude == -2.0 and neg.omega == 1.5
    scaled = 3 * sine
    assert isinstance(scaled, Sine) and scaled.amplitude == 6.0
    assert isinstance(Constant(2.0) * 0.5, Constant) and (Constant(2.0) * 0.5).value == 1.0
    tab = Table([0.0, 1.0], [1.0, -1.0]) * 2.0
    assert isinstance(tab, Table)
    np.testing.assert_array_equal(tab.values, [2.0, -2.0])
    halved = Sine(2.0, 1.0) / 4
    assert isinstance(halved, Sine) and halved.amplitude == 0.5
    diff = Sine(1.0, 1.0) - Constant(0.5) - 1.0
    np.testing.assert_allclose(diff(T), np.sin(T) - 1.5, atol=1e-15)
    rdiff = 1.0 - Sine(1.0, 1.0)
    np.testing.assert_allclose(rdiff(T), 1.0 - np.sin(T), atol=1e-15)
    summed = 2 * (Constant(1.0) + Sine(1.0, 1.0))
    assert isinstance(summed, Sum)
    np.testing.assert_allclose(summed(T), 2.0 + 2.0 * np.sin(T), atol=1e-15)
    npscaled = np.float64(2.0) * Sine(1.0, 1.0)
    assert isinstance(npscaled, Sine) and npscaled.amplitude == 2.0


def test_product_of_signals_is_unsupported():
    with pytest.raises(TypeError):
        Sine(1.0, 1.0) * Sine(1.0, 2.0)
    with pytest.raises(TypeError):
        Sine(1.0, 1.0) + "1"


def test_table_matches_interp1d_inside_and_outside():
    rng = np.random.default_rng(12345)
    tt = np.cumsum(rng.uniform(0.1, 1.0, size=15))
    vv = rng.normal(size=15)
    tab = Table(tt, vv)
    ref = interp1d(tt, vv, kind="linear", bounds_error=False, fill_value=(vv[0], vv[-1]))
    points = rng.uniform(tt[0] - 5.0, tt[-1] + 5.0, size=500)
    assert (points < tt[0]).any() and (points > tt[-1]).any()
    np.testing.assert_allclose(tab(points), ref(points), rtol=0, atol=1e-12)
    np.testing.assert_allclose(tab(tt), vv, rtol=0, atol=1e-15)
    assert tab(tt[0] - 100.0) == vv[0]
    assert tab(tt[-1] + 100.0) == vv[-1]


def test_table_single_sample_is_constant():
    tab = Table([2.0], [-1.5])
    np.testing.assert_array_equal(tab(T), np.full(T.shape, -1.5))


def test_table_stores_read_only_copies():
    tt = np.array([0.0, 1.0, 2.0])
    vv = np.array([1.0, 2.0, 0.0])
    tab = Table(tt, vv)
    tt[1] = 0.5
    vv[:] = 9.0
    np.testing.assert_array_equal(tab.t, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(tab.values, [1.0, 2.0, 0.0])
    assert tab.t.dtype == np.float64
    with pytest.raises(ValueError):
        tab.t[0] = 3.0
    with pytest.raises(ValueError):
        tab._components()[2][0][1][0] = 3.0


def test_table_accepts_integer_lists():
    tab = Table([0, 1, 2], [0, 10, 20])
    assert tab(1.5) == 15.0


@pytest.mark.parametrize(
    ("factory", "exc", "pattern"),
    [
        (lambda: Constant(float("nan")), ValueError, r"Constant: value must be finite, got nan"),
        (lambda: Constant(True), TypeError, r"Constant: value .*True"),
        (lambda: Constant("1"), TypeError, r"Constant: value must be a finite real number"),
        (lambda: Constant(1j), TypeError, r"Constant: value"),
        (lambda: Sine(1.0, float("inf")), ValueError, r"Sine: omega must be finite, got inf"),
        (lambda: Sine(np.inf, 1.0), ValueError, r"Sine: amplitude must be finite, got inf"),
        (lambda: Sine(1.0, 1.0, -np.inf), ValueError, r"Sine: phase must be finite, got -inf"),
        (lambda: Sine(1.0, False), TypeError, r"Sine: omega .*False"),
        (lambda: Sine(None, 1.0), TypeError, r"Sine: amplitude .*None"),
        (lambda: Table([], []), ValueError, r"Table: t must have at least 1 sample"),
        (lambda: Table([0.0, 1.0], [1.0]), ValueError, r"Table: values must have the same length as t \(2\), got 1"),
        (lambda: Table([0.0, 1.0, 1.0], [1.0, 2.0, 3.0]), ValueError, r"Table: t must be strictly increasing.*t\[1\]=1\.0"),
        (lambda: Table([1.0, 0.0], [1.0, 2.0]), ValueError, r"Table: t must be strictly increasing"),
        (lambda: Table([0.0, np.nan], [1.0, 2.0]), ValueError, r"Table: t must be finite, got nan at index 1"),
        (lambda: Table([0.0, 1.0], [1.0, np.inf]), ValueError, r"Table: values must be finite, got inf at index 1"),
        (lambda: Table([[0.0, 1.0]], [[1.0, 2.0]]), ValueError, r"Table: t must be 1-D, got an array of shape \(1, 2\)"),
        (lambda: Table(["a", "b"], [1.0, 2.0]), TypeError, r"Table: t must be a 1-D array of real numbers"),
        (lambda: Table([0.0, 1.0], [True, False]), TypeError, r"Table: values must be a 1-D array of real numbers"),
        (lambda: Sum([Constant(1.0), "x"]), TypeError, r"Sum: terms\[1\] must be a Signal"),
        (lambda: Sum(Constant(1.0)), TypeError, r"Sum: terms must be an iterable"),
        (lambda: Sine(1.0, 1.0) * np.nan, ValueError, r"factor must be finite, got nan"),
        (lambda: Sine(1.0, 1.0) + np.inf, ValueError, r"number must be finite, got inf"),
        (lambda: Sine(1.0, 1.0)("now"), TypeError, r"t must be"),
    ],
)
def test_validation_errors_name_the_argument(factory, exc, pattern):
    with pytest.raises(exc, match=pattern):
        factory()


def test_numpy_scalars_are_accepted():
    s = Sine(np.float32(0.5), np.int64(2), np.float64(0.0))
    assert s.amplitude == 0.5 and s.omega == 2.0
    assert isinstance(s.omega, float)


def test_as_signal():
    sig = Sine(1.0, 1.0)
    assert as_signal(sig, "ref") is sig
    c = as_signal(3, "ref")
    assert isinstance(c, Constant) and c.value == 3.0
    with pytest.raises(TypeError, match=r"reference must be a Signal or a finite real number"):
        as_signal("3", "reference")
    with pytest.raises(TypeError, match=r"reference"):
        as_signal(True, "reference")
    with pytest.raises(ValueError, match=r"reference must be finite, got nan"):
        as_signal(float("nan"), "reference")


def test_as_signals_none_gives_zero_constants():
    sigs = as_signals(None, 3, "disturbance")
    assert len(sigs) == 3
    assert all(isinstance(s, Constant) and s.value == 0.0 for s in sigs)
    assert as_signals(None, 0, "disturbance") == []


def test_as_signals_converts_items():
    sine = Sine(1.0, 2.0)
    sigs = as_signals([0.5, sine, np.float64(2.0)], 3, "disturbance")
    assert sigs[1] is sine
    assert sigs[0].value == 0.5 and sigs[2].value == 2.0
    assert [s(0.0) for s in as_signals(np.array([1.0, 2.0]), 2, "reference")] == [1.0, 2.0]


def test_as_signals_wrong_length_and_bad_items():
    with pytest.raises(ValueError, match=r"disturbance must have exactly 3 items, got 2"):
        as_signals([0.0, 1.0], 3, "disturbance")
    with pytest.raises(TypeError, match=r"disturbance\[2\] must be a Signal"):
        as_signals([0.0, 1.0, "x"], 3, "disturbance")
    with pytest.raises(ValueError, match=r"disturbance\[1\] must be finite"):
        as_signals([0.0, np.inf, 1.0], 3, "disturbance")
    with pytest.raises(TypeError, match=r"reference must be None or a sequence of 2"):
        as_signals(Sine(1.0, 1.0), 2, "reference")
    with pytest.raises(TypeError, match=r"reference must be None or a sequence"):
        as_signals(1.0, 1, "reference")


def test_reprs_are_informative():
    assert repr(Constant(1.5)) == "Constant(1.5)"
    assert repr(Sine(1.0, 2.0, 0.5)) == "Sine(amplitude=1.0, omega=2.0, phase=0.5)"
    assert repr(Table([0.0, 1.0], [2.0, 3.0])) == "Table(t=[0., 1.], values=[2., 3.])"
    assert repr(Constant(1.0) + Sine(1.0, 1.0)).startswith("Sum([Constant(1.0), Sine(")
    long_repr = repr(Table(np.arange(1000.0), np.zeros(1000)))
    assert "..." in long_repr and len(long_repr) < 200


def test_signal_base_is_not_usable_directly():
    assert issubclass(Sum, Signal)
    with pytest.raises(NotImplementedError):
        Signal()(0.0)
