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


# ---- the loop's and the controller's arguments, each checked at the call ----

_P, _C = pr.ThreeMassChain(), pr.paper_controller()
_POLES = [(-10, -10), (-50,) * 4]


def _sampled(**kw):
    return pr.simulate(_P, _C, t_final=0.01, dt=1e-4, **{"sample_time": 1e-4, **kw})


@pytest.mark.parametrize("call, error, match", [
    (lambda: pr.IoLinearizingController(pr.ThreeMassChain, _POLES), TypeError,
     r"^plant must be a model instance \(e\.g\. pi_robust\.ThreeMassChain\(\)\), got the class ThreeMassChain$"),
    (lambda: pr.IoLinearizingController(None, _POLES), TypeError, r"^plant must be a pi_robust model .*got None$"),
    (lambda: pr.IoLinearizingController(_P, _POLES, min_rcond=1.5), ValueError, r"^min_rcond must lie in \[0, 1\]"),
    (lambda: pr.IoLinearizingController(_P, _POLES, input_limits=[(True, 10), (-10, 10)]), TypeError,
     r"^input_limits must .*bool"),
    (lambda: pr.IoLinearizingController(_P, _POLES, input_limits=[("a", 10), (-10, 10)]), TypeError,
     r"^input_limits must"),
    (lambda: _C.reference_signals("ab"), TypeError, r"^initial_output must"),
    (lambda: _C.reference_signals([np.nan, 0.3]), ValueError, r"^initial_output must be finite, got nan at index 0$"),
    (lambda: _C.reference_signals([0.0] * 3), ValueError, r"^initial_output must have 2 entries, got 3$"),
    (lambda: _sampled(measurement_noise=True), TypeError, r"^measurement_noise must be .* got True of type bool$"),
    (lambda: _sampled(measurement_noise="a"), TypeError, r"^measurement_noise must be .* got 'a' of type str$"),
    (lambda: _sampled(measurement_noise=-1e-3), ValueError, r"^measurement_noise must be >= 0, got -0\.001$"),
    (lambda: _sampled(measurement_noise=[1e-3, -1e-3, 0.0]), ValueError, r"^measurement_noise must be >= 0"),
    (lambda: _sampled(measurement_noise=1e-3, noise_seed=2**64), ValueError,
     r"^noise_seed must be an integer in \[0, 18446744073709551615\], got 18446744073709551616$"),
    (lambda: _sampled(dropouts=0.05), TypeError, r"^dropouts must be a sequence of \(start, end, channel\) tuples, "
                                                 r"got 0\.05$"),
    (lambda: _sampled(dropouts="a"), TypeError, r"^dropouts must be a sequence"),
    (lambda: _sampled(dropouts=[(-1.0, 0.005, 0)]), ValueError, r"^dropouts\[0\] start must be >= 0, got -1\.0$"),
    (lambda: pr.simulate(_P, _C, t_final=0.01, dt=1e-4, record_every=101), ValueError,
     r"^record_every must be at most the run's number of steps \(100"),
    (lambda: pr.simulate(_P, _C, t_final=0.01, dt=1e-4, sample_time=0.02), ValueError,
     r"^sample_time must be at most t_final = 0\.01 .*got 0\.02$"),
    (lambda: pr.simulate_open_loop(None, t_final=0.01, dt=1e-4), TypeError, r"^plant must be a pi_robust model"),
    (lambda: pr.simulate_open_loop(pr.ThreeMassChain, t_final=0.01, dt=1e-4), TypeError,
     r"^plant must be a model instance"),
    (lambda: pr.design.integrator_chains(None, 2), TypeError,
     r"^integrators must be a sequence of \(input index, derivative order\) pairs, got None$"),
    (lambda: pr.design.observer_poles([True, 1.0]), TypeError, r"^gains must .*bool"),
    (lambda: pr.design.chain_closed_loop_matrix([1.0, False]), TypeError, r"^gains must .*bool"),
    (lambda: _C.with_reference([True, 0.0]), TypeError, r"^reference must .*bool"),
    (lambda: pr.IoLinearizingController(_P, _POLES, measured_states="x2"), TypeError,
     r"^measured_states must be a sequence of state names, got the str 'x2' \(one state: \['x2'\]\)$"),
])
def test_loop_and_controller_arguments_are_refused_at_the_call(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_a_symbolic_system_given_to_the_open_loop_is_told_to_compile():
    from pi_robust import systems

    with pytest.raises(TypeError, match=r"got ControlAffineSystem: call its \.compile\(\) first$"):
        pr.simulate_open_loop(systems.damped_two_mass(), t_final=0.01, dt=1e-4)


def test_the_boundaries_of_the_new_checks_are_accepted():
    # record_every = the number of steps keeps both ends; sample_time = t_final samples at t = 0 only
    assert pr.simulate(_P, _C, t_final=0.01, dt=1e-4, record_every=100).t.tolist() == [0.0, 0.01]
    assert pr.simulate(_P, _C, t_final=0.01, dt=1e-4, sample_time=0.01).t[-1] == pytest.approx(0.01)
    # a dropout starting at 0, the largest seed, a 0-d noise level and infinite input limits
    assert _sampled(dropouts=[(0.0, 0.005, 0)], measurement_noise=np.array(1e-3), noise_seed=2**64 - 1).x.shape == (6, 101)
    lim = pr.IoLinearizingController(_P, _POLES, input_limits=[(-np.inf, 10), (-10, np.inf)]).input_limits
    assert lim.tolist() == [[-np.inf, 10.0], [-10.0, np.inf]]
    # the noise of a scalar is the same on every measurement as the list of that value
    a = _sampled(measurement_noise=1e-3, noise_seed=3)
    b = _sampled(measurement_noise=[1e-3] * 3, noise_seed=3)
    np.testing.assert_array_equal(a.x, b.x)


def test_dynamics_not_finite_at_the_initial_state_is_refused_before_the_loop(compiled):
    plant = compiled["quadruple_tank"]  # sqrt(2 g h) of every level: no real derivative below an empty tank
    ctrl = pr.IoLinearizingController(plant, [(-0.05,), (-0.05,)], observer_bandwidth=0.5,
                                      reference=plant.operating_point[:2])
    x0 = np.array(plant.default_state, dtype=float)
    x0[2] = -1.0  # h3, which drives h1 and itself
    with pytest.raises(ValueError, match=r"^x0: the plant's dynamics f\(x0\) \+ g\(x0\) u are not finite at the "
                                         r"initial state x0 = \[.*\] \(the derivatives of h1, h3\)"):
        pr.simulate(plant, ctrl, t_final=1.0, dt=0.01, x0=x0)
    # from the operating point the run goes on
    assert np.all(np.isfinite(pr.simulate(plant, ctrl, t_final=1.0, dt=0.01).x))
