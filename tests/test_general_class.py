"""The method on the whole class of eq. 1 (issue 11): systems outside the mechanical class,
relative degree 1, measured states, zero dynamics the controller integrates, the state
reconstruction in closed form and by Newton's method, each against an independent computation."""

import runpy
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import sympy as sp

import pi_robust as pr
from pi_robust import systems
from pi_robust.symbolic import ControlAffineSystem

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
RECONSTRUCTION_FAILED = 32


def example(name):
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="example")


def chains_of(system, x):
    """The true output chains (y_i, y_i', ..., y_i^(r_i - 1)) at state x, by sympy."""
    exprs = [e for i in range(system.n_outputs) for e in system.output_chain(i)]
    return np.array([float(e.subs(dict(zip(system.states, x)))) for e in exprs])


# ---- magnetic levitation: r = n = 3, only the gap measured ------------------------------------

def test_maglev_analysis_matches_the_textbook():
    system = systems.magnetic_levitation()
    y, v, i = system.states
    m, k, L = 0.05, 4.905e-5, 0.1
    assert system.relative_degree == (3,) and system.zero_dynamics_dimension == 0
    gamma = sp.lambdify([y, i], system.decoupling_matrix[0, 0])
    for yy, ii in [(0.01, 1.0), (0.004, 0.3), (0.02, 2.5)]:
        assert gamma(yy, ii) == pytest.approx(-2 * k * ii / (m * L * yy**2), rel=1e-13)
    rec = system.reconstruction()
    assert rec.method == "closed form" and rec.unknowns == (0, 1, 2) and rec.zero_coordinates == ()
    # the branch i > 0 of y'' = g - k i^2 / (m y^2), checked at random states
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.array([rng.uniform(0.005, 0.02), rng.uniform(-0.1, 0.1), rng.uniform(0.2, 2.0)])
        chi = chains_of(system, x)
        known = {sp.Symbol(f"chi_0_{j}"): chi[j] for j in range(3)}
        solved = {}
        for idx, expr in rec.solution:
            solved[system.states[idx]] = float(sp.sympify(expr).subs({**known, **solved, **system.params}))
        np.testing.assert_allclose([solved[s] for s in system.states], x, rtol=1e-10)


def test_maglev_closed_form_and_newton_reconstructions_agree(compiled):
    closed, newton = compiled["magnetic_levitation"], compiled["magnetic_levitation_newton"]
    assert closed.reconstruction.method == "closed form" and newton.reconstruction.method == "newton"
    rng = np.random.default_rng(5)
    for _ in range(50):
        x = np.array([rng.uniform(0.005, 0.02), rng.uniform(-0.1, 0.1), rng.uniform(0.3, 2.0)])
        chi = chains_of(closed.system, x)
        y = closed.measure(x)
        start = x * rng.uniform(0.9, 1.1, size=3)  # a warm start near the answer
        xa, ok_a = closed._core.reconstruct(y, chi, np.zeros(0), start)
        xb, ok_b = newton._core.reconstruct(y, chi, np.zeros(0), start)
        assert ok_a and ok_b
        np.testing.assert_allclose(xa, x, rtol=1e-10)
        np.testing.assert_allclose(xb, x, rtol=1e-10)
    # no current can make y'' exceed g (the magnet only pulls): both say they cannot
    chi = np.array([0.01, 0.0, 9.81 + 5.0])
    assert not closed._core.reconstruct(np.array([0.01]), chi, np.zeros(0), closed.operating_point)[1]
    assert not newton._core.reconstruct(np.array([0.01]), chi, np.zeros(0), closed.operating_point)[1]


@pytest.mark.parametrize("sample_time", [None, 1e-4])
def test_maglev_pi_design_is_ten_times_better_than_classical(compiled, sample_time):
    """An unknown constant force on the ball and a 20 % heavier ball (examples/magnetic_levitation.py)."""
    ex = example("magnetic_levitation")
    out = ex["_compare"].compare_general(compiled["magnetic_levitation"], **ex["CASE"], sample_time=sample_time)
    e_pi = out["metrics"]["pi"]["max_abs_tracking_error"][0]
    e_cl = out["metrics"]["luenberger"]["max_abs_tracking_error"][0]
    assert e_pi < 2e-5 and e_cl > 10 * e_pi, (e_pi, e_cl)


def test_maglev_newton_loop_equals_closed_form_loop(compiled):
    ex = example("magnetic_levitation")
    res = []
    for name in ("magnetic_levitation", "magnetic_levitation_newton"):
        plant = compiled[name]
        ctrl = pr.IoLinearizingController(plant, [(-30,) * 3], observer_bandwidth=300.0, reference=(0.008,),
                                          reference_shaper=20.0)
        res.append(pr.simulate(plant.with_parameters(m=0.06), ctrl, t_final=0.5, dt=1e-4,
                               disturbance=ex["CASE"]["disturbance"], record_every=50))
    np.testing.assert_allclose(res[0].x, res[1].x, rtol=0, atol=1e-9)


def test_maglev_reconstruction_failure_holds_the_input_and_is_flagged(compiled):
    plant = compiled["magnetic_levitation"]
    ctrl = pr.IoLinearizingController(plant, [(-30,) * 3], observer_bandwidth=300.0, reference=(0.01,))
    core = ctrl.to_core(sample_time=1e-4)
    y0 = plant.measure(plant.operating_point)
    core.reset(y0)
    for _ in range(5):
        u_prev = core.step(y0)
    z = np.array(core.observer_state)
    z[2] = 9.81 + 5.0  # the y'' estimate beyond what any current can give
    core.observer_state = z
    u = core.step(y0)
    assert core.last_evaluation()["status"] & RECONSTRUCTION_FAILED
    np.testing.assert_array_equal(u, u_prev)
    assert np.all(np.isfinite(u))


def test_maglev_a_push_too_strong_to_reconstruct_stops_the_simulation(compiled):
    """A downward force of 8 m g: the observers' y'' leaves the range of the chain map, the law
    holds its input, and simulate says so instead of returning NaNs."""
    plant = compiled["magnetic_levitation"]
    ctrl = pr.IoLinearizingController(plant, [(-30,) * 3], observer_bandwidth=300.0, reference=(0.01,))
    with pytest.raises(pr.SimulationDiverged, match="reconstruction"):
        pr.simulate(plant, ctrl, t_final=0.2, dt=1e-4, disturbance=[pr.Step(8 * 0.05 * 9.81, 0.05)])


def test_maglev_bad_initial_state_is_refused_before_the_loop(compiled):
    plant = compiled["magnetic_levitation"]
    ctrl = pr.IoLinearizingController(plant, [(-30,) * 3], observer_bandwidth=300.0, reference=(0.01,))
    with pytest.raises(ValueError, match="x0: the decoupling matrix Gamma"):
        pr.simulate(plant, ctrl, t_final=0.1, dt=1e-4, x0=[0.0, 0.0, 1.0])  # y = 0: Gamma undefined


# ---- the quadruple-tank process: r = (1, 1), zero dynamics integrated -------------------------

def test_quadruple_tank_zero_dynamics_are_the_transmission_zeros():
    """Against the invariant zeros of the linearization (generalized eigenvalues of the
    Rosenbrock pencil, scipy), and minimum phase in Johansson's setting gamma = (0.70, 0.60)."""
    system = systems.quadruple_tank()
    x = sp.Matrix(system.states)
    at = dict(zip(system.states, system.operating_point))
    A = np.array((system.f.subs(system.params)).jacobian(x).subs(at).evalf(), dtype=float)
    B = np.array(system.g.subs(system.params).subs(at).evalf(), dtype=float)
    C = np.array(system.h.jacobian(x).evalf(), dtype=float)
    n, m = B.shape
    pencil_a = np.block([[A, B], [C, np.zeros((m, m))]])
    pencil_b = np.block([[np.eye(n), np.zeros((n, m))], [np.zeros((m, n)), np.zeros((m, m))]])
    zeros = scipy.linalg.eigvals(pencil_a, pencil_b)
    zeros = np.sort_complex(zeros[np.isfinite(zeros)])
    zd = system.zero_dynamics()
    assert zd.dimension == 2 and zd.verdict == "stable"
    np.testing.assert_allclose(np.sort_complex(zd.eigenvalues), zeros, rtol=1e-8)
    assert np.all(zeros.real < 0)
    # the non-minimum-phase setting of the paper (gamma1 + gamma2 < 1) is refused for integration
    nmp = systems.quadruple_tank(gamma1=0.43, gamma2=0.34)
    assert nmp.zero_dynamics().verdict == "unstable"
    with pytest.raises(ValueError, match="zero dynamics are unstable"):
        nmp.reconstruction()


def test_quadruple_tank_operating_point_is_an_equilibrium():
    system = systems.quadruple_tank()
    field = (system.f + system.g * sp.Matrix([3.0, 3.0])).subs(system.params)
    value = np.array(field.subs(dict(zip(system.states, system.operating_point))).evalf(), dtype=float)
    np.testing.assert_allclose(value, 0.0, atol=1e-12)
    # close to Johansson's P- (12.4, 12.7, 1.8, 1.4) cm, from rounded published values
    np.testing.assert_allclose(system.operating_point, [12.4, 12.7, 1.8, 1.4], atol=0.2)


@pytest.mark.parametrize("sample_time", [None, 0.1])
def test_quadruple_tank_pi_design_is_ten_times_better_than_classical(compiled, sample_time):
    ex = example("quadruple_tank")
    plant = compiled["quadruple_tank"]
    assert plant.zero_coordinates == ("h3", "h4") and plant.measurement_names == ("h1", "h2")
    out = ex["_compare"].compare_general(plant, **ex["CASE"], sample_time=sample_time)
    e_pi = max(out["metrics"]["pi"]["max_abs_tracking_error"])
    e_cl = min(out["metrics"]["luenberger"]["max_abs_tracking_error"])
    assert e_pi < 1e-4 and e_cl > 10 * e_pi, (e_pi, e_cl)


def test_quadruple_tank_upper_levels_are_estimated_at_the_error_dynamics_rate(compiled):
    """The upper tanks start 0.3 cm above the controller's estimate (the operating point): the
    integrated estimate converges, at the rate of its linearized error dynamics."""
    plant = compiled["quadruple_tank"]
    op = plant.operating_point
    ctrl = pr.IoLinearizingController(plant, [(-0.05,), (-0.05,)], observer_bandwidth=0.5, reference=op[:2])
    x0 = op + np.array([0.0, 0.0, 0.3, 0.3])
    res = pr.simulate(plant, ctrl, t_final=200.0, dt=0.01, x0=x0, record_every=100)
    err = np.abs(res.x_hat[2:] - res.x[2:])
    np.testing.assert_allclose(err[:, 0], 0.3, rtol=1e-9)
    rates = np.sort(-plant.reconstruction.error_dynamics.real)  # [0.033, 0.044] 1/s, the upper tanks
    t = res.t
    for row, rate in zip(err, rates[::-1]):  # h3 decays with a3's outflow, h4 with a4's
        i50, i150 = np.searchsorted(t, 50.0), np.searchsorted(t, 150.0)
        observed = np.log(row[i50] / row[i150]) / 100.0
        assert observed == pytest.approx(rate, rel=0.15), (observed, rates)
    assert err[:, -1].max() < 0.3 * np.exp(-rates.min() * 160)


# ---- the field-controlled DC motor: r = 2 < n = 3, a measured state ---------------------------

def test_dc_motor_measured_current_replaces_the_zero_dynamics(compiled):
    plain, measured = compiled["dc_motor"], compiled["dc_motor_measured"]
    assert plain.zero_coordinates == ("i_a",) and plain.measurement_names == ("w",)
    assert measured.zero_coordinates == () and measured.measurement_names == ("w", "i_a")
    assert measured.reconstruction.method == "closed form"
    x = measured.operating_point * np.array([1.2, 0.9, 1.05])
    np.testing.assert_allclose(measured.measure(x), [x[2], x[1]])
    # the controller's measured_states rebuilds the plant with that sensor vector
    ctrl = pr.IoLinearizingController(plain, [(-20, -20)], observer_bandwidth=200.0,
                                      reference=(plain.operating_point[2],), measured_states=["i_a"])
    assert ctrl.plant.measurement_names == ("w", "i_a") and ctrl.measured_states == ("i_a",)
    res = pr.simulate(plain, ctrl, t_final=0.5, dt=1e-4, disturbance=[pr.Constant(0.05)], record_every=10)
    assert res.y.shape[0] == 2  # the true plant ran with the controller's sensors
    np.testing.assert_allclose(res.x_hat[1], res.x[1], rtol=1e-12)  # i_a read, not estimated


@pytest.mark.parametrize("sample_time", [None, 1e-4])
def test_dc_motor_pi_design_is_ten_times_better_than_classical(compiled, sample_time):
    ex = example("dc_motor")
    out = ex["_compare"].compare_general(compiled["dc_motor_measured"], **ex["CASE"], sample_time=sample_time)
    e_pi = out["metrics"]["pi"]["max_abs_tracking_error"][0]
    e_cl = out["metrics"]["luenberger"]["max_abs_tracking_error"][0]
    assert e_pi < 1e-3 and e_cl > 10 * e_pi, (e_pi, e_cl)


def test_dc_motor_without_the_current_sensor_integrates_it(compiled):
    """The zero dynamics (in i_a) are stable, so the controller can do without the sensor: its
    estimate of i_a converges to the truth from a wrong start."""
    plant = compiled["dc_motor"]
    op = plant.operating_point
    ctrl = pr.IoLinearizingController(plant, [(-20, -20)], observer_bandwidth=200.0, reference=(op[2],))
    x0 = op + np.array([0.0, 0.5, 0.0])
    res = pr.simulate(plant, ctrl, t_final=0.5, dt=1e-4, x0=x0, record_every=10)
    assert abs(res.x_hat[1, 0] - res.x[1, 0]) == pytest.approx(0.5, rel=1e-9)
    assert abs(res.x_hat[1, -1] - res.x[1, -1]) < 1e-3


# ---- the paper's system through the general path ---------------------------------------------

def test_three_mass_chain_through_the_general_class(compiled):
    """r = (2, 4) with x2 measured and no extra observer: x2' comes from the x3 chain's third
    derivative (closed form). The paper's scenario is still tracked; the mechanical structure
    (extra observer, eq. 30) is what the paper uses."""
    plant = compiled["three_mass_chain_general"]
    assert plant.structure == "general" and plant.measurement_names == ("x1", "x3", "x2")
    assert plant.reconstruction.method == "closed form"
    assert plant.reconstruction.equations == ((0, 0), (1, 0), (0, 1), (1, 1), (1, 3))
    ctrl = pr.IoLinearizingController(plant, [(-10, -10), (-50,) * 4], observer_bandwidth=500.0,
                                      reference=(0.25, 0.3))
    res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4, disturbance=[pr.Constant(5), pr.Sine(10, 5),
                                                                      pr.Sine(20, 10)], record_every=10)
    assert max(res.metrics(settling_time=1.0)["max_abs_tracking_error"]) < 2e-3


# ---- bad input ---------------------------------------------------------------------------------

def _nmp_system():
    """y = x1 with x1' = x1 + x2 + u, x2' = 2 x2 + x1: zero dynamics x2' = 2 x2, unstable."""
    x1, x2, u = sp.symbols("x1 x2 u")
    return ControlAffineSystem([x1, x2], [u], [x1 + x2, 2 * x2 + x1], [[1], [0]], [x1], name="Nmp")


def test_unstable_zero_dynamics_with_nothing_measured_are_refused():
    system = _nmp_system()
    with pytest.raises(ValueError, match=r"zero dynamics are unstable .*eigenvalues \[2\.0"):
        system.reconstruction()
    with pytest.raises(ValueError, match="zero dynamics are unstable"):
        system.compile()
    rec = system.reconstruction(measured_states=["x2"])  # measured: nothing to integrate
    assert rec.zero_coordinates == () and rec.measured == (1,)


def test_bad_reconstruction_arguments_are_named():
    system = systems.magnetic_levitation()
    with pytest.raises(ValueError, match="measured_states: 'current' is not a state"):
        system.reconstruction(measured_states=["current"])
    with pytest.raises(ValueError, match="measured_states: 'i' is given twice"):
        system.reconstruction(measured_states=["i", "i"])
    with pytest.raises(ValueError, match="method must be"):
        system.reconstruction(method="bisection")
    with pytest.raises(ValueError, match="reconstruction must be one of"):
        system.compile(reconstruction="bisection")
    with pytest.raises(ValueError, match="operating_point must have 3 entries"):
        ControlAffineSystem(system.states, system.inputs, system.f, system.g, system.h, params=system.params,
                            operating_point=[0.01, 0.0])
    with pytest.raises(ValueError, match="operating_point: 'q' is not a state"):
        ControlAffineSystem(system.states, system.inputs, system.f, system.g, system.h, params=system.params,
                            operating_point={"q": 1.0})


def test_gamma_singular_at_the_operating_point_is_refused():
    """The levitation's Gamma vanishes with the current: an operating point without current."""
    y, v, i = sp.symbols("y v i")
    system = systems.magnetic_levitation()
    bad = ControlAffineSystem(system.states, system.inputs, system.f, system.g, system.h, E=system.E,
                              params=system.params, operating_point={y: 0.01, i: 0.0})
    with pytest.raises(ValueError, match="decoupling matrix Gamma is singular at the operating point"):
        bad.compile()


def test_measured_states_on_a_fixed_model_are_refused():
    with pytest.raises(ValueError, match="measured_states: ThreeMassChain has a fixed sensor vector"):
        pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], measured_states=["x1'"])


# ---- C++ with no Python at run time ------------------------------------------------------------

# One general model here (the mechanical damped two-mass runs in test_cpp_handoff): each is a C++
# build of its own, about 20 s of the test command's budget; examples/generated_cpp/run.py --system
# runs the quadruple tank and the motor the same way.
@pytest.mark.parametrize("system", ["magnetic_levitation"])
def test_general_models_run_in_a_plain_cpp_loop(compiled, tmp_path, system):
    main = runpy.run_path(str(EXAMPLES / "generated_cpp" / "run.py"), run_name="example")["main"]
    result = main(tmp_path, system)
    assert result["status_flags"] & RECONSTRUCTION_FAILED == 0
    assert result["max_tracking_error"] < {"magnetic_levitation": 1e-5, "quadruple_tank": 1e-3,
                                           "field_controlled_dc_motor": 1e-2}[system]


# ---- the model concept is checked at compile time ---------------------------------------------

_MODEL = r"""
#include <pi_robust/io_linearizing_controller.hpp>
struct Tiny {  // x' = u + d, y = x: r = 1
  static constexpr int NX = 1, NU = 1, NY = 1, ND = 1, NM = 1, NE = 0, NZD = 0;
  static constexpr std::array<int, 1> relative_degree{{1}};
  static constexpr std::array<int, 1> output_coordinate{{0}};
  using State = Eigen::Matrix<double, 1, 1>;
  using Input = State;
  using Output = State;
  using Decoupling = State;
  using Disturbance = State;
  using Measurement = State;
  using Estimates = State;
  using ZeroState = Eigen::Matrix<double, 0, 1>;
  void measure(const State& x, Measurement& y) const noexcept { y = x; }
  void output(const State& x, Output& y) const noexcept { y = x; }
  void dynamics(const State&, const Input& u, const Disturbance& d, State& dx) const noexcept { dx = u + d; }
  void linearization(const State&, Output& a, Decoupling& g) const noexcept { a(0) = 0; g(0, 0) = 1; }
  RECONSTRUCT
  void disturbance_estimate(const State&, const Estimates& eta, Disturbance& d) const noexcept { d = eta; }
};
int main() {
  pi_robust::IoLinearizingController<Tiny> c(Tiny{}, Eigen::Vector2d(20, 100), Eigen::Matrix<double, 1, 1>(5),
                                             Eigen::Matrix<double, 1, 1>(1));
  return c.NZ == 2 ? 0 : 1;
}
"""


@pytest.mark.parametrize("complete", [True, False])
def test_the_model_concept_names_what_a_model_lacks(tmp_path, complete):
    from pi_robust import codegen

    body = ("bool reconstruct(const Measurement& y, const Eigen::Matrix<double, 1, 1>&, const ZeroState&, "
            "State& x) const noexcept { x = y; return true; }") if complete else ""
    src = tmp_path / "tiny.cpp"
    src.write_text(_MODEL.replace("RECONSTRUCT", body))
    cmd = [*codegen._compiler(), "-std=c++17", "-fsyntax-only", f"-I{pr.get_include()}",
           f"-I{codegen.eigen_include()}", str(src)]
    proc = __import__("subprocess").run(cmd, capture_output=True, text=True)
    if complete:
        assert proc.returncode == 0, proc.stderr[-2000:]
    else:
        assert proc.returncode != 0
        assert "pi_robust model: missing bool reconstruct" in proc.stderr
