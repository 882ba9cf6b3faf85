"""Symbolic analysis (pi_robust.symbolic) and the generated C++ models (pi_robust.codegen)."""

import numpy as np
import pytest
import sympy as sp

import pi_robust as pr
from pi_robust import codegen, systems
from pi_robust.symbolic import ControlAffineSystem, chain_symbol, mechanical_system


@pytest.fixture(scope="module")
def chain():
    return systems.three_mass_chain()


def test_three_mass_chain_analysis(chain):
    assert chain.relative_degree == (2, 4)
    assert chain.total_relative_degree == 6 and chain.zero_dynamics_dimension == 0
    x2, x3 = sp.symbols("x2 x3")
    gamma = chain.decoupling_matrix
    assert sp.simplify(gamma[0, 0] - 2) == 0 and gamma[0, 1] == 0 and gamma[1, 0] == 0
    assert sp.simplify(gamma[1, 1] - (217.0 + 3 * 63.5 * (x2 - x3) ** 2) / 0.25) == 0


def test_transformed_disturbance_includes_the_term_eq25_leaves_out(chain):
    t = sp.Symbol("t")
    d1, d2, d3 = (sp.Function(n)(t) for n in ("d1", "d2", "d3"))
    x2, x3 = sp.symbols("x2 x3")
    b = (217.0 + 3 * 63.5 * (x2 - x3) ** 2) / 0.25
    eta = chain.transformed_disturbance
    assert sp.simplify(eta[0] - 2 * d1) == 0  # d1 / m
    assert sp.simplify(eta[1] - (b * (d2 - d3) + 2 * sp.diff(d3, t, 2))) == 0  # + d3''/m


def test_generic_control_affine_system_analysis():
    """x1' = x2, x2' = -sin x1 + (2 + cos x1) u: r = 2, Gamma = 2 + cos x1, alpha = -x2... by hand."""
    x1, x2, u = sp.symbols("x1 x2 u")
    sys_ = ControlAffineSystem([x1, x2], [u], [x2, -sp.sin(x1)], [[0], [2 + sp.cos(x1)]], [x1])
    assert sys_.relative_degree == (2,)
    assert sp.simplify(sys_.decoupling_matrix[0, 0] - (2 + sp.cos(x1))) == 0
    assert sp.simplify(sys_.alpha[0] + sp.sin(x1)) == 0
    # output x2: relative degree 1
    sys2 = ControlAffineSystem([x1, x2], [u], [x2, -sp.sin(x1)], [[0], [2 + sp.cos(x1)]], [x2])
    assert sys2.relative_degree == (1,) and sys2.zero_dynamics_dimension == 1


def test_undefined_relative_degree_is_explained():
    x1, x2, x3, u = sp.symbols("x1 x2 x3 u")
    sys_ = ControlAffineSystem([x1, x2, x3], [u], [x2, 0, -x3], [[0], [1], [0]], [x3])
    with pytest.raises(ValueError, match="relative degree is not defined"):
        sys_.relative_degree


def test_more_outputs_than_inputs_is_rejected():
    x1, x2, u = sp.symbols("x1 x2 u")
    with pytest.raises(ValueError, match="l = m"):
        ControlAffineSystem([x1, x2], [u], [x2, 0], [[0], [1]], [x1, x2])


def test_unknown_symbols_and_missing_params_are_rejected():
    x1, x2, u, k = sp.symbols("x1 x2 u k")
    with pytest.raises(ValueError, match=r"\['k'\] that are neither states nor params"):
        ControlAffineSystem([x1, x2], [u], [x2, -k * x1], [[0], [1]], [x1])
    with pytest.raises(ValueError, match="must not contain the input"):
        ControlAffineSystem([x1, x2], [u], [x2, -x1 * u], [[0], [1]], [x1])
    with pytest.raises(ValueError, match=r"params\[k\] must be a finite"):
        ControlAffineSystem([x1, x2], [u], [x2, -k * x1], [[0], [1]], [x1], params={k: float("nan")})


def test_singular_decoupling_matrix_at_operating_point():
    q, w, u = sp.symbols("q w u")
    sys_ = mechanical_system([q], [w], [q * u], [u], [q])  # Gamma = q: singular at q = 0
    with pytest.raises(ValueError, match="singular at the operating point"):
        sys_.check_operating_point()
    with pytest.raises(ValueError, match="singular at the operating point"):
        sys_.compile()
    assert sys_.check_operating_point([2.0, 0.0])[0, 0] == pytest.approx(2.0)


def test_check_regularity_finds_where_gamma_vanishes():
    q, w, u = sp.symbols("q w u")
    sys_ = mechanical_system([q], [w], [(1 + q) * u], [u], [q])  # Gamma = 1 + q
    bad = sys_.check_regularity({q: (-2.0, 0.0)}, samples=4000, min_singular_value=1e-2)
    assert not bad.regular
    assert np.all(np.abs(1 + bad.ill_conditioned[:, 0]) < 1e-2)  # exactly the samples near q = -1
    np.testing.assert_allclose(bad.smallest_singular_values, np.abs(1 + bad.points[:, 0]), rtol=1e-12)
    good = sys_.check_regularity({q: (0.0, 1.0)}, samples=500, min_singular_value=1e-2)
    assert good.regular


def test_check_regularity_condition_numbers():
    q1, q2, w1, w2, u1, u2 = sp.symbols("q1 q2 w1 w2 u1 u2")
    # G = [[1, q1], [q1, 1]]: singular where q1 = +-1, condition number (1 + |q1|) / |1 - |q1||
    sys_ = mechanical_system([q1, q2], [w1, w2], [u1 + q1 * u2, q1 * u1 + u2], [u1, u2], [q1, q2])
    rep = sys_.check_regularity({q1: (-0.5, 0.5)}, samples=300)
    assert rep.regular
    expected = (1 + np.abs(rep.points[:, 0])) / np.abs(1 - np.abs(rep.points[:, 0]))
    np.testing.assert_allclose(rep.condition_numbers, expected, rtol=1e-9)
    rep2 = sys_.check_regularity({q1: (0.9, 1.1)}, samples=2000, condition_limit=100.0)
    assert not rep2.regular and np.all(np.abs(np.abs(rep2.ill_conditioned[:, 0]) - 1) < 0.03)
    with pytest.raises(ValueError, match="not a state"):
        sys_.check_regularity({"zz": (0, 1)})


@pytest.mark.parametrize("c, verdict", [(2.0, "stable"), (0.0, "critical"), (-1.0, "unstable")])
def test_zero_dynamics_of_damped_two_mass(c, verdict):
    sys_ = systems.damped_two_mass(c=c)
    zd = sys_.zero_dynamics()
    assert zd.dimension == 2 and zd.verdict == verdict
    np.testing.assert_allclose(np.sort_complex(zd.eigenvalues), np.sort_complex(np.roots([0.5, c, 20.0])), atol=1e-9)


def test_disturbance_identifiability():
    chain = systems.three_mass_chain()
    assert chain.disturbance_identifiability()["identifiable"] == (True, True, True)
    q1, q2, w1, w2, u1, u2 = sp.symbols("q1 q2 w1 w2 u1 u2")
    sys_ = mechanical_system([q1, q2], [w1, w2], [u1, u2], [u1, u2], [q1, q2],
                             disturbance_matrix=[[1, 1, 0], [0, 0, 1]])
    info = sys_.disturbance_identifiability()
    assert info["identifiable"] == (False, False, True) and info["rank"] == 2
    np.testing.assert_allclose(np.abs(info["unidentifiable_directions"]), [[2**-0.5, 2**-0.5, 0.0]], atol=1e-12)


def test_the_mechanical_structure_is_refused_for_a_system_without_it():
    """A system outside eq. 19-22 compiles with the general structure (tests/test_general_class.py);
    asking for the mechanical one says why not."""
    x1, x2, u = sp.symbols("x1 x2 u")
    sys_ = ControlAffineSystem([x1, x2], [u], [x2 + x1, -x1], [[0], [1]], [x1])
    with pytest.raises(ValueError, match="mechanical class"):
        sys_.compile(structure="mechanical")
    with pytest.raises(ValueError, match="structure must be one of"):
        sys_.compile(structure="electrical")


def test_generated_three_mass_chain_matches_the_hand_written_model(compiled):
    gen, ref = compiled["three_mass_chain"], pr.ThreeMassChain()
    rng = np.random.default_rng(7)
    for _ in range(500):
        x = rng.normal(size=6)
        a1, g1 = ref.linearization(x)
        a2, g2 = gen.linearization(x)
        np.testing.assert_allclose(a2, a1, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(g2, g1, rtol=1e-13)
        u, d = rng.normal(size=2), rng.normal(size=3)
        np.testing.assert_allclose(gen.dynamics(x, u, d), ref.dynamics(x, u, d), rtol=1e-12, atol=1e-12)
        eta = rng.normal(size=3)
        np.testing.assert_allclose(gen.disturbance_estimate(x, eta), ref.disturbance_estimate(x, eta), rtol=1e-10)


def test_generated_model_simulation_matches_builtin_path(compiled):
    gen = compiled["three_mass_chain"]
    d = [pr.Constant(5), pr.Sine(10, 5), pr.Sine(20, 10)]
    ref_ctrl = pr.paper_controller("pi")
    gen_ctrl = pr.IoLinearizingController(gen, pr.PAPER["feedback_poles"], observer_bandwidth=500.0,
                                          reference=pr.PAPER["reference"])
    for ts in (None, 1e-4):
        r1 = pr.simulate(pr.ThreeMassChain(), ref_ctrl, t_final=1.0, dt=1e-5 if ts else 1e-4, sample_time=ts,
                         disturbance=d, record_every=10)
        r2 = pr.simulate(gen, gen_ctrl, t_final=1.0, dt=1e-5 if ts else 1e-4, sample_time=ts, disturbance=d,
                         record_every=10)
        # measured (continuous, sampled): x 1.2e-10, 2.5e-10 (of up to 13.6); d^ 1.2e-8, 2.9e-8 (of up
        # to 122: the rounding of the generated expressions, amplified by the high-gain observers)
        np.testing.assert_allclose(r2.x, r1.x, rtol=0, atol=2e-9)
        np.testing.assert_allclose(r2.d_hat, r1.d_hat, rtol=0, atol=3e-7)


def test_with_parameters_needs_no_rebuild(compiled):
    gen = compiled["three_mass_chain"].with_parameters(k=250.0)
    ref = pr.ThreeMassChain(k=250.0)
    x = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    np.testing.assert_allclose(gen.linearization(x)[1], ref.linearization(x)[1], rtol=1e-13)
    assert gen._core_module is compiled["three_mass_chain"]._core_module
    with pytest.raises(ValueError, match="unknown parameter"):
        compiled["three_mass_chain"].with_parameters(spring=1.0)


def test_generated_model_refuses_non_finite_parameters_in_cpp(compiled):
    """The generated C++ constructor checks its parameters itself (for C++ users of the header),
    naming the parameter."""
    core = compiled["three_mass_chain"]._core_module
    names = [str(p) for p in compiled["three_mass_chain"].system.params]
    p = [1.0] * len(names)
    core.Model(p)  # finite: accepted
    p[names.index("k")] = float("nan")
    with pytest.raises(ValueError, match="parameter 'k' must be finite, got nan"):
        core.Model(p)


def test_plant_and_controller_of_different_models_are_rejected(compiled):
    ctrl = pr.IoLinearizingController(compiled["three_mass_chain"], pr.PAPER["feedback_poles"])
    with pytest.raises(TypeError, match="same model"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.01, dt=1e-4)


def test_second_compile_is_cached(compiled, monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("the compiler ran although the model is cached")

    monkeypatch.setattr(codegen.subprocess, "run", no_build)
    again = systems.three_mass_chain().compile()
    assert again._core_module is compiled["three_mass_chain"]._core_module


def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setattr(codegen.shutil, "which", lambda name: None)
    with pytest.raises(codegen.CompilationError, match="no C.. compiler found"):
        systems.damped_two_mass(k=21.0).compile(cache_dir=tmp_path)


def test_compiler_failure_is_a_clear_error(monkeypatch, tmp_path):
    """Both translation units fail (two compilers at once): the error says so, keeps the source,
    and leaves no module in the cache."""
    # a missing header first, which stops each compiler at once (an #error in the model, after the
    # includes, let GCC go on through pybind11 and Eigen: 8.7 s of the suite)
    source = codegen._module_source
    monkeypatch.setattr(codegen, "_module_source", lambda *a, **kw: '#include "pi_robust_deliberately_missing.hpp"\n'
                        + source(*a, **kw))
    with pytest.raises(codegen.CompilationError, match="(?s)did not compile.*deliberately_missing") as info:
        systems.damped_two_mass(k=22.0).compile(cache_dir=tmp_path, jobs=2)
    assert "source kept at" in str(info.value)
    assert not list(tmp_path.glob("*.so")) and not list(tmp_path.glob("tmp*"))


# ---- when the vector relative degree is not defined: dynamic extension (issue 21) --------------

def _unicycle():
    x, y, th, v, w = sp.symbols("x y th v w")
    return ControlAffineSystem([x, y, th], [v, w], [0, 0, 0], [[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]], [x, y],
                               name="Unicycle", operating_point={th: 0.3})


def _planar_quadrotor(m=0.5, grav=9.81, J=0.01):
    """x'' = -T sin(phi) / m, z'' = T cos(phi) / m - g, phi'' = tau / J; outputs (x, z)."""
    X, Z, phi, vx, vz, om, T, tau = sp.symbols("X Z phi vx vz om T tau")
    return ControlAffineSystem([X, Z, phi, vx, vz, om], [T, tau], [vx, vz, om, 0, -grav, 0],
                               [[0, 0], [0, 0], [0, 0], [-sp.sin(phi) / m, 0], [sp.cos(phi) / m, 0], [0, 1 / J]],
                               [X, Z], name="PlanarQuadrotor")


def test_a_gamma_singular_everywhere_is_diagnosed_with_the_inputs_to_extend():
    uni = _unicycle()
    reach = uni.input_reach()
    # x' = v cos(th), y' = v sin(th): v at the first derivative, w never (f = 0: no Lie derivative
    # of h along f carries th's rate)
    assert reach.orders.tolist() == [[1, 0], [1, 0]] and reach.generic_rank == 1 and not reach.defined
    assert [reach.input_names[j] for j in reach.blocking] == ["v"]
    with pytest.raises(ValueError, match=r"singular at every state.*rank 1 of 2.*no operating point can help"
                                         r"(.|\n)*integrators in front of v(.|\n)*dynamic_extension"):
        uni.check_operating_point()
    quad = _planar_quadrotor()
    reach = quad.input_reach()
    # T reaches x and z at the second derivative along (-sin phi, cos phi); tau only at the fourth
    assert reach.orders.tolist() == [[2, 0], [2, 0]] and reach.searched == (4, 4)
    assert [reach.input_names[j] for j in reach.blocking] == ["T"]
    with pytest.raises(ValueError, match="integrators in front of T"):
        quad.compile()


def test_dynamic_extension_of_the_unicycle_and_the_planar_quadrotor():
    ext = _unicycle().dynamic_extension()
    assert ext.integrators == (("v", 1),) and ext.input_states == (3, -1)
    s = ext.system
    assert [str(v) for v in s.states] == ["x", "y", "th", "v"] and [str(u) for u in s.inputs] == ["v_d1", "w"]
    assert s.relative_degree == (2, 2) and s.total_relative_degree == s.n_states == 4
    # Gamma of the extended unicycle: [[cos th, -v sin th], [sin th, v cos th]], det = v
    th, v = 0.7, 1.3
    gamma = np.array(s.lambdify(s.decoupling_matrix)(np.array([0.1, -0.2, th, v])), dtype=float)
    np.testing.assert_allclose(gamma, [[np.cos(th), -v * np.sin(th)], [np.sin(th), v * np.cos(th)]], rtol=1e-14)
    np.testing.assert_array_equal(ext.plant_input([0, 0, 0.3, 2.0], [0.5, -1.0]), [2.0, -1.0])
    # the extension's own singularity: at rest (v = 0, the operating point) Gamma is singular there only
    with pytest.raises(ValueError, match="singular at the operating point"):
        s.check_operating_point()
    assert s.input_reach().defined

    m, J = 0.5, 0.01
    quad = _planar_quadrotor(m=m, J=J).dynamic_extension()
    assert quad.integrators == (("T", 2),) and quad.input_states == (6, -1)
    s = quad.system
    assert [str(u) for u in s.inputs] == ["T_d2", "tau"] and s.relative_degree == (4, 4) and s.n_states == 8
    # the integrators start at the hover thrust m g, its rate at 0
    np.testing.assert_allclose(s.operating_point, [0, 0, 0, 0, 0, 0, m * 9.81, 0], rtol=1e-14)
    # at hover x'''' = -(T / (m J)) tau, z'''' = T'' / m
    np.testing.assert_allclose(s.check_operating_point(), [[0, -m * 9.81 / (m * J)], [1 / m, 0]], rtol=1e-12)
    with pytest.raises(ValueError, match="is defined already: no dynamic extension is needed"):
        s.dynamic_extension()


def test_the_quadrotor_is_extended_by_its_thrust_twice_and_is_singular_at_zero_thrust():
    """systems.quadrotor(): Gamma of rank 2 of 4 everywhere; extended, relative degree (4, 4, 4, 2)
    with the integrators at the hover thrust m g, and at hover the closed form X^(4) = g tau_y / Iy,
    Y^(4) = -g tau_x / Ix, Z^(4) = T_d2 / m, psi^(2) = tau_z / Iz. The extension's own
    singularity, zero thrust (no attitude torque reaches X, Y), is refused."""
    m, g, (ix, iy, iz) = 0.5, 9.81, (4.9e-3, 4.9e-3, 8.8e-3)
    quad = systems.quadrotor(mass=m, gravity=g, inertia=(ix, iy, iz))
    reach = quad.input_reach()
    assert reach.generic_rank == 2 and not reach.defined and [reach.input_names[j] for j in reach.blocking] == ["T"]
    ext = quad.dynamic_extension()
    assert ext.integrators == (("T", 2),) and ext.system.relative_degree == (4, 4, 4, 2)
    s = ext.system
    assert s.n_states == s.total_relative_degree == 14 and s.operating_point[12] == pytest.approx(m * g, rel=1e-14)
    np.testing.assert_allclose(s.check_operating_point(),
                               [[0, 0, g / iy, 0], [0, -g / ix, 0, 0], [1 / m, 0, 0, 0], [0, 0, 0, 1 / iz]],
                               rtol=1e-12, atol=1e-12)
    # det Gamma = T**2 cos(phi) / (Ix Iy Iz m**3 cos(theta)): the factors that can vanish are
    # T, cos(phi) and cos(theta) (the factor sin**2 + cos**2 sympy's factor leaves is a constant)
    T, ph, th = (s.states[k] for k in (12, 6, 7))
    assert set(s.singular_factors) == {T, sp.cos(ph), sp.cos(th)}
    assert sp.simplify(s.decoupling_matrix.det() * sp.cos(th) / (T**2 * sp.cos(ph))).free_symbols == set()
    at_zero_thrust = np.array(s.operating_point, dtype=float)
    at_zero_thrust[12] = 0.0
    with pytest.raises(ValueError, match="singular at the operating point"):
        s.check_operating_point(at_zero_thrust)


def test_singular_factors_are_the_factors_of_det_gamma_that_can_vanish():
    """ControlAffineSystem.singular_factors (the extended quadrotor's and unicycle's: in their
    tests below): a det Gamma that is constant (the damped two-mass chain) or bounded away from
    zero (2 + cos(x2): [1, 3]; 1 + x2**2 for real x2) gives none; x1 (1 + x2**2) gives x1."""
    assert systems.damped_two_mass().singular_factors == ()
    x1, x2, u = sp.symbols("x1 x2 u")
    bounded = ControlAffineSystem([x1, x2], [u], [x2, -x1], [[0], [2 + sp.cos(x2)]], [x1])
    assert bounded.singular_factors == ()
    vanishing = ControlAffineSystem([x1, x2], [u], [x2, -x1], [[0], [x1 * (1 + x2**2)]], [x1])
    assert vanishing.singular_factors == (x1,)


def test_the_extended_unicycle_has_det_gamma_v_and_its_slip_enters_both_chains():
    """systems.unicycle(): Gamma of rank 1 everywhere; extended in v, Gamma = [[cos th, -k_w v
    sin th], [sin th, k_w v cos th]], det Gamma = k_w v (sympy, exactly), and the heading slip
    reaches x'' and y'' as -v sin(th) slip, v cos(th) slip."""
    uni = systems.unicycle()
    reach = uni.input_reach()
    assert reach.generic_rank == 1 and [reach.input_names[j] for j in reach.blocking] == ["v"]
    s = uni.dynamic_extension(operating_point={"v": 0.5}).system
    x, y, th, v = s.states
    assert s.relative_degree == (2, 2) and s.n_states == s.total_relative_degree == 4
    assert sp.simplify(s.decoupling_matrix.det() - v) == 0
    assert s.singular_factors == (v,)
    s12 = systems.unicycle(heading_gain=1.2).dynamic_extension(operating_point={"v": 0.5}).system
    assert sp.simplify(s12.decoupling_matrix.det() - 1.2 * v) == 0
    assert sp.simplify(s12.decoupling_matrix - sp.Matrix([[sp.cos(th), -1.2 * v * sp.sin(th)],
                                                          [sp.sin(th), 1.2 * v * sp.cos(th)]])) == sp.zeros(2, 2)
    slip = sp.Function("slip")(sp.Symbol("t"))
    assert sp.simplify(s.transformed_disturbance - sp.Matrix([-v * sp.sin(th) * slip, v * sp.cos(th) * slip])) \
        == sp.zeros(2, 1)
    with pytest.raises(ValueError, match="heading_gain must be a finite non-zero real number, got 0"):
        systems.unicycle(heading_gain=0)
    with pytest.raises(ValueError, match="heading_gain"):
        systems.unicycle(heading_gain=float("nan"))


def test_the_operating_point_of_a_dynamic_extension_is_checked():
    uni = systems.unicycle()
    # at rest, the default: the extension's own singularity, explained
    at_rest = uni.dynamic_extension().system
    np.testing.assert_array_equal(at_rest.operating_point, [0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"singular at the operating point.*det Gamma = v, which vanishes there"
                                         r".*regular when v alone moves away.*v = 0.*integrator of the dynamic "
                                         r"extension.*by default.*operating point with v away from 0 \(in motion"
                                         r".*dynamic_extension\(operating_point=\{'v': \.\.\.\}\)"):
        at_rest.check_operating_point()
    moving = uni.dynamic_extension(operating_point={"v": 0.5, "th": 0.3})
    np.testing.assert_array_equal(moving.system.operating_point, [0, 0, 0.3, 0.5])
    th, v = 0.3, 0.5
    np.testing.assert_allclose(moving.system.check_operating_point(),
                               [[np.cos(th), -v * np.sin(th)], [np.sin(th), v * np.cos(th)]], rtol=1e-14)
    assert moving.integrators == (("v", 1),)
    np.testing.assert_array_equal(uni.dynamic_extension(operating_point={sp.Symbol("v"): -1}).system.operating_point,
                                  [0, 0, 0, -1])
    bad = [({"q": 1.0}, ValueError, r"operating_point: 'q' is neither a state of Unicycle \(\['x', 'y', 'th'\]\) "
                                    r"nor an integrator of its extension \(\['v'\]\)"),
           ({"w": 1.0}, ValueError, "operating_point: 'w' is an input the extension does not delay"),
           ({"v_d1": 1.0}, ValueError, "'v_d1' is neither a state"),
           ({"v": float("nan")}, ValueError, r"operating_point\['v'\] must be a finite real number, got nan"),
           ({"v": float("inf")}, ValueError, r"operating_point\['v'\] must be a finite real number"),
           ({"th": True}, ValueError, r"operating_point\['th'\] must be a finite real number, got True"),
           ({"v": "1"}, ValueError, r"operating_point\['v'\] must be a finite real number"),
           ([0.5], TypeError, "operating_point must be a mapping"),
           ({"v": 0.0, "th": 1.0}, ValueError, r"operating_point=\{'v': 0.0, 'th': 1.0\}: the decoupling matrix "
                                               r"Gamma is singular at the operating point x0 = \[0.0, 0.0, 1.0, 0.0\]"
                                               r".*det Gamma = v")]
    for value, kind, message in bad:
        with pytest.raises(kind, match=message):
            uni.dynamic_extension(operating_point=value)
    # the planar quadrotor (extended twice in its thrust): a plant state given keeps the hover
    # thrust; the thrust given overrides it; zero thrust, the extension's singularity, is refused
    # naming T (not at its default: no "in motion" there)
    m, g = 0.5, 9.81
    quad = _planar_quadrotor(m=m, grav=g)
    np.testing.assert_allclose(quad.dynamic_extension(operating_point={"X": 1.0}).system.operating_point,
                               [1.0, 0, 0, 0, 0, 0, m * g, 0], rtol=1e-14)
    # tilted, no thrust holds it: the least-squares one, m g cos(phi), at the point given
    np.testing.assert_allclose(quad.dynamic_extension(operating_point={"phi": 0.1}).system.operating_point,
                               [0, 0, 0.1, 0, 0, 0, m * g * np.cos(0.1), 0], rtol=1e-12)
    np.testing.assert_array_equal(quad.dynamic_extension(operating_point={"T": 6.0, "T_d1": 0.5}).system
                                  .operating_point, [0, 0, 0, 0, 0, 0, 6.0, 0.5])
    with pytest.raises(ValueError, match=r"operating_point=\{'T': 0.0\}: .*singular.*regular when T alone moves"
                                         r".*T is an integrator of the dynamic extension \(the plant's input T\): "
                                         r"choose an operating point with T away from 0") as info:
        quad.dynamic_extension(operating_point={"T": 0.0})
    assert "in motion" not in str(info.value)


def test_the_unicycle_heading_is_reconstructed_by_atan2_on_the_whole_circle():
    """With the speed measured, th = asin(y' / v) from one chain would hold on half the circle
    only; from both chains, th = atan2(y', x'), checked against the states it came from at every
    heading (and the branch reproduces an operating point beyond pi, backwards)."""
    s = systems.unicycle().dynamic_extension(operating_point={"v": 0.5}).system
    rec = s.reconstruction(["v"])
    assert rec.method == "closed form" and rec.measured == (3,)
    heading = dict(rec.solution)[2]
    assert heading == sp.atan2(chain_symbol(1, 1), chain_symbol(0, 1))
    chains = [s.lambdify(s.output_chain(i)[1]) for i in range(2)]
    for th in np.linspace(-np.pi + 1e-3, np.pi - 1e-3, 37):
        x = np.array([0.3, -0.2, th, 0.7])
        got = float(heading.subs({chain_symbol(0, 1): chains[0](x), chain_symbol(1, 1): chains[1](x)}))
        assert got == pytest.approx(th, abs=1e-12)
    back = systems.unicycle().dynamic_extension(operating_point={"v": -0.5, "th": 4.0}).system
    heading = dict(back.reconstruction(["v"]).solution)[2]
    x = np.array([0.0, 0.0, 4.0, -0.5])
    values = {chain_symbol(i, 1): back.lambdify(back.output_chain(i)[1])(x) for i in range(2)}
    assert float(heading.subs(values)) == pytest.approx(4.0, abs=1e-12)


def test_simplifications_are_kept_in_the_cache_and_used_only_when_they_read_back(tmp_path, monkeypatch):
    """symbolic.simplified (the decoupling matrix of every compile): sympy's simplify once per
    expression, kept in the cache; a kept result is read back instead of simplifying again, and
    one that does not read back as stored or has another value is computed again; a cache that
    cannot be written still gives the result."""
    from pi_robust import symbolic

    monkeypatch.setenv("PI_ROBUST_CACHE_DIR", str(tmp_path))
    x, m = sp.Symbol("x", real=True), sp.Symbol("m", positive=True)
    expr = (sp.sin(x) ** 2 + sp.cos(x) ** 2) * m / (m * x)
    want = sp.simplify(expr)
    assert want == 1 / x
    assert symbolic.simplified(expr) == want
    (entry,) = (tmp_path / "simplify").glob("*.txt")
    assert entry.read_text() == sp.srepr(want)
    with monkeypatch.context() as mp:
        mp.setattr(symbolic.sp, "simplify", lambda e: pytest.fail("simplify called for a kept expression"))
        kept = symbolic.simplified(expr)
    assert kept == want and kept.free_symbols == {x} and kept.free_symbols.pop().is_real
    for bad in ("Pow(Symbol('x', real=True), Integer(-1)", "Integer(3)", "Symbol('x')**(-1)", "zoo", "nan"):
        # cut short; another value; the same value printed otherwise (reads back differently); no
        # value at the point (complex infinity, not a number: no evidence that it is the same)
        entry.write_text(bad)
        assert symbolic.simplified(expr) == want and entry.read_text() == sp.srepr(want)
    # a cache that cannot be written (its path a file): computed, nothing raised
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("PI_ROBUST_CACHE_DIR", str(blocked))
    assert symbolic.simplified(expr) == want
    # Dummy symbols do not read back as themselves: simplified each time, nothing kept
    monkeypatch.setenv("PI_ROBUST_CACHE_DIR", str(tmp_path / "other"))
    d = sp.Dummy("d")
    assert symbolic.simplified(sp.sin(d) ** 2 + sp.cos(d) ** 2) == 1 and not (tmp_path / "other").exists()
