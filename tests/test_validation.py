"""The one validation layer (pi_robust._validation): the inputs on which design, signals, result
and simulate used to disagree now get the same answer everywhere."""

import decimal
import fractions
import os
import stat

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import _validation as v
from pi_robust.design import discretize_observer, pi_observer_gains
from pi_robust.result import SimulationResult
from pi_robust.signals import Constant, Sine, Table


def _metrics_settling(value):
    res = SimulationResult(t=[0.0, 1.0, 2.0], x=np.zeros((1, 3)), u=np.zeros((1, 3)), y=np.zeros((1, 3)),
                           x_hat=np.zeros((1, 3)), d=np.zeros((1, 3)), d_hat=np.zeros((1, 3)),
                           z=np.zeros((1, 3)), output=np.zeros((1, 3)), reference=np.zeros((1, 3)))
    return res.metrics(settling_time=value)["settling_time"]


# One scalar argument of each module that used to have its own check.
SCALAR_TAKERS = {
    "validation.real": lambda x: v.real(x, "value", positive=True),
    "design.pi_observer_gains(bandwidth)": lambda x: pi_observer_gains(2, bandwidth=x)[0] ** 0 * float(x),
    "design.discretize_observer(sample_time)": lambda x: discretize_observer([2.0, 1.0], x)[0][0, 0] ** 0 * float(x),
    "signals.Constant": lambda x: Constant(x).value,
    "signals.Sine(omega)": lambda x: Sine(1.0, x).omega,
    "result.metrics(settling_time)": _metrics_settling,
    # one step from rest stays below 0.5 in every state: the run passes whenever the check does
    "simulate(max_abs_state)": lambda x: (pr.simulate(pr.ThreeMassChain(), pr.paper_controller(), t_final=1e-4,
                                                      dt=1e-4, max_abs_state=x), 0.5)[1],
}


@pytest.mark.parametrize("taker", list(SCALAR_TAKERS.values()), ids=list(SCALAR_TAKERS))
@pytest.mark.parametrize("shape_error", [[1.0], (0.5,), np.array([1.0]), [[1.0]], []])
def test_an_array_as_a_number_is_a_value_error_everywhere(taker, shape_error):
    # was: TypeError in _validation, signals and result, ValueError in design
    with pytest.raises(ValueError, match=r"got an array of shape"):
        taker(shape_error)


@pytest.mark.parametrize("taker", list(SCALAR_TAKERS.values()), ids=list(SCALAR_TAKERS))
@pytest.mark.parametrize("number", [decimal.Decimal("0.5"), fractions.Fraction(1, 2), np.float32(0.5),
                                    np.array(0.5)])
def test_decimal_and_fraction_are_numbers_everywhere(taker, number):
    # was: Decimal accepted by design only
    assert taker(number) == 0.5


@pytest.mark.parametrize("taker", list(SCALAR_TAKERS.values()), ids=list(SCALAR_TAKERS))
@pytest.mark.parametrize("not_a_number", [True, np.bool_(False), "0.5", 0.5 + 0j, object(), decimal.Decimal("NaN")])
def test_non_numbers_are_refused_everywhere(taker, not_a_number):
    exc = ValueError if isinstance(not_a_number, decimal.Decimal) else TypeError
    with pytest.raises(exc):
        taker(not_a_number)


def test_messages_name_the_argument_and_what_is_valid():
    with pytest.raises(TypeError, match=r"^bandwidth must be a finite real number > 0, got True of type bool$"):
        v.real(True, "bandwidth", positive=True)
    with pytest.raises(ValueError, match=r"^bandwidth must be > 0, got -1.0$"):
        v.real(-1, "bandwidth", positive=True)
    with pytest.raises(ValueError, match=r"^t must be >= 0, got -0.5$"):
        v.real(-0.5, "t", nonnegative=True)
    with pytest.raises(ValueError, match=r"^x must be a real number \(a scalar\), got an array of shape \(1,\)$"):
        v.real([1.0], "x")
    with pytest.raises(ValueError, match=r"^n must be an integer in \[1, 3\], got 4$"):
        v.integer(4, "n", minimum=1, maximum=3)
    with pytest.raises(TypeError, match=r"^n must be an integer >= 1, got the bool True$"):
        v.integer(True, "n", minimum=1)
    with pytest.raises(TypeError, match=r"^flag must be True or False, got 'yes'$"):
        v.boolean("yes", "flag")


def test_arrays_accept_decimal_entries_and_refuse_bools_strings_complex():
    np.testing.assert_array_equal(v.vector([decimal.Decimal("1.5"), fractions.Fraction(1, 4), 2], "a"),
                                  [1.5, 0.25, 2.0])
    np.testing.assert_array_equal(Table([0, decimal.Decimal(1)], [0.0, 2.0])(0.5), 1.0)
    for bad in ([True, False], ["a", "b"], [1.0, 1j], [decimal.Decimal(1), None], "12"):
        with pytest.raises(TypeError, match="a"):
            v.vector(bad, "a")
    with pytest.raises(ValueError, match=r"a must be 1-D, got an array of shape \(1, 2\)"):
        v.vector([[1.0, 2.0]], "a")
    with pytest.raises(ValueError, match=r"a must be finite, got inf at index 1"):
        v.vector([0.0, np.inf], "a")
    with pytest.raises(ValueError, match=r"a must have 3 entries, got 2"):
        v.vector([0.0, 1.0], "a", 3)
    with pytest.raises(ValueError, match=r"rectangular"):
        v.real_array([[1.0], [1.0, 2.0]], "a")


def test_multiple_of_names_the_nearest_multiples_or_rounds():
    assert v.multiple_of(0.3, 1e-4, "t_final", "dt") == 3000
    with pytest.raises(ValueError, match=r"use t_final=0\.1 \(1000 steps\) or t_final=0\.1001 \(1001 steps\)"):
        v.multiple_of(0.10004, 1e-4, "t_final", "dt")
    assert v.multiple_of(0.10004, 1e-4, "t_final", "dt", rounding=True) == 1000
    assert v.multiple_of(0.10006, 1e-4, "t_final", "dt", rounding=True) == 1001
    assert v.multiple_of(1e-5, 1e-4, "t_final", "dt", rounding=True) == 1  # at least one step
    with pytest.raises(ValueError, match=r"^t_final = 0\.00015 must be .* use t_final=0\.0001 \(1 steps\) or "
                                         r"t_final=0\.0002 \(2 steps\), or pass round_to_step=True to take the "
                                         r"nearest$"):
        pr.simulate(pr.ThreeMassChain(), pr.paper_controller(), t_final=1.5e-4, dt=1e-4)


def test_write_atomic_replaces_completely_or_not_at_all(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    v.write_atomic(target, lambda fh: fh.write("new"), binary=False)
    assert target.read_text() == "new"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask

    def failing(fh):
        fh.write(b"partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        v.write_atomic(target, failing)
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]  # no temporary file left
    def by_path(p):
        with open(p, "wb") as fh:
            fh.write(b"\x00\x01")

    v.write_atomic(tmp_path / "g.bin", by_path, use_path=True)
    assert (tmp_path / "g.bin").read_bytes() == b"\x00\x01"
