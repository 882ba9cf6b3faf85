"""Argument checks of pi_robust.symbolic and pi_robust.systems: each bad argument is refused at the
call, by its name (the builders' keywords, not their internal symbols), TypeError for a wrong type
and ValueError for a wrong value; valid ones (0-d arrays, numpy integers) are accepted."""

import numpy as np
import pytest
import sympy as sp

from pi_robust import systems
from pi_robust.symbolic import ControlAffineSystem, mechanical_system

# ---- the builders' keywords -------------------------------------------------------------------
#: builder -> (keywords that must be > 0, keywords that may be 0, keywords of any sign)
KEYWORDS = {
    "three_mass_chain": (("m", "k"), ("kp",), ()),
    "flexible_joint_arm": (("inertia_link", "inertia_motor", "stiffness"), (), ("mgl",)),
    "two_link_manipulator": (("m1", "m2", "l1", "i1", "i2"), ("gravity",), ("lc1", "lc2")),
    "damped_two_mass": (("m1", "m2", "k1", "k"), ("kp",), ("c",)),
    "magnetic_levitation": (("mass", "gravity", "force_constant", "resistance", "inductance", "gap"), (), ()),
    "field_controlled_dc_motor": (("armature_resistance", "armature_inductance", "armature_voltage",
                                   "field_resistance", "field_inductance", "motor_constant", "inertia"),
                                  ("friction",), ("speed",)),
    "quadrotor": (("mass", "gravity"), (), ()),
    "quadruple_tank": (("A1", "a3", "g", "k1", "gamma2"), (), ()),
    "unicycle": ((), (), ()),
}


def _all(kind):
    return [(b, kw) for b, groups in KEYWORDS.items() for kw in groups[kind]]


EVERY_KEYWORD = _all(0) + _all(1) + _all(2) + [("unicycle", "heading_gain")]


@pytest.mark.parametrize("builder, keyword", EVERY_KEYWORD)
@pytest.mark.parametrize("bad", ["1.0", None, True])
def test_builder_keyword_of_a_wrong_type_is_a_type_error_naming_it(builder, keyword, bad):
    with pytest.raises(TypeError, match=rf"^{keyword} must be a finite real number"):
        getattr(systems, builder)(**{keyword: bad})


@pytest.mark.parametrize("builder, keyword", EVERY_KEYWORD)
@pytest.mark.parametrize("bad, match", [(float("nan"), "must be finite"), (float("inf"), "must be finite"),
                                        ([1.0], r"must be a real number \(a scalar\)")])
def test_builder_keyword_not_finite_or_not_a_scalar_is_a_value_error_naming_it(builder, keyword, bad, match):
    with pytest.raises(ValueError, match=rf"^{keyword} {match}"):
        getattr(systems, builder)(**{keyword: bad})


@pytest.mark.parametrize("builder, keyword", _all(0))
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_builder_keyword_that_must_be_positive(builder, keyword, bad):
    with pytest.raises(ValueError, match=rf"^{keyword} must be > 0, got {bad!r}"):
        getattr(systems, builder)(**{keyword: bad})


#: the symbol behind each keyword that may be 0
ZERO_OK = {("three_mass_chain", "kp"): "kp", ("two_link_manipulator", "gravity"): "g", ("damped_two_mass", "kp"): "kp",
           ("field_controlled_dc_motor", "friction"): "b"}


@pytest.mark.parametrize("builder, keyword", _all(1))
def test_builder_keyword_that_may_be_zero(builder, keyword):
    with pytest.raises(ValueError, match=rf"^{keyword} must be >= 0, got -1.0"):
        getattr(systems, builder)(**{keyword: -1.0})
    if builder != "two_link_manipulator":  # (2 s of simplify: its 0-d array case below is enough)
        system = getattr(systems, builder)(**{keyword: 0.0})
        assert {str(p): v for p, v in system.params.items()}[ZERO_OK[builder, keyword]] == 0.0


@pytest.mark.parametrize("builder, keyword, value, symbol", [
    ("damped_two_mass", "c", -1.0, "c"),  # negative damping: an active element, unstable zero dynamics
    ("damped_two_mass", "m1", np.array(2.0), "m1"),
    ("three_mass_chain", "k", np.array(250.0), "k"),
    ("flexible_joint_arm", "mgl", -0.8, "MgL"),
    ("flexible_joint_arm", "inertia_link", np.float32(0.5), "I"),
    ("two_link_manipulator", "m1", np.array(1.5), "m1"),
    ("magnetic_levitation", "mass", np.array(0.1), "m"),
    ("field_controlled_dc_motor", "inertia", np.array(0.05), "J"),
    ("quadrotor", "mass", np.array(0.7), "m"),
    ("quadruple_tank", "A1", np.array(30.0), "A1"),
    ("unicycle", "heading_gain", np.array(1.0), "k_w"),
    ("unicycle", "heading_gain", -1.15, "k_w"),
])
def test_builder_accepts_valid_values(builder, keyword, value, symbol):
    system = getattr(systems, builder)(**{keyword: value})
    got = {str(p): v for p, v in system.params.items()}[symbol]
    assert got == pytest.approx(float(value))


def test_magnetic_levitation_gap_sets_the_operating_point_and_mass_is_checked_before_the_sqrt():
    assert systems.magnetic_levitation(gap=np.array(0.02)).operating_point[0] == pytest.approx(0.02)
    with pytest.raises(ValueError, match="^mass must be > 0, got -1.0"):
        systems.magnetic_levitation(mass=-1.0)


@pytest.mark.parametrize("kw, exc, match", [
    ({"armature_resistance": 0.0}, ValueError, "^armature_resistance must be > 0, got 0.0"),
    ({"armature_resistance": float("inf")}, ValueError, "^armature_resistance must be finite, got inf"),
    ({"speed": -50.0}, None, None),
])
def test_dc_motor_armature_resistance(kw, exc, match):
    if exc is None:
        assert systems.field_controlled_dc_motor(**kw).operating_point[2] == -50.0
    else:
        with pytest.raises(exc, match=match):
            systems.field_controlled_dc_motor(**kw)


@pytest.mark.parametrize("inertia, exc, match", [
    ((1.0, 1.0), ValueError, r"^inertia must be 3 real numbers > 0 \(Ix, Iy, Iz\), got \(1.0, 1.0\)"),
    (5.0, ValueError, r"^inertia must be 3 real numbers > 0 \(Ix, Iy, Iz\), got 5.0"),
    ("abc", TypeError, r"^inertia must be 3 real numbers"),
    (True, TypeError, r"^inertia must be 3 real numbers"),
    ((1.0, True, 1.0), TypeError, r"^inertia\[1\] must be a finite real number > 0, got True"),
    ((1.0, 1.0, -1.0), ValueError, r"^inertia\[2\] must be > 0, got -1.0"),
    ((1.0, float("nan"), 1.0), ValueError, r"^inertia\[1\] must be finite"),
])
def test_quadrotor_inertia_is_three_positive_numbers(inertia, exc, match):
    with pytest.raises(exc, match=match):
        systems.quadrotor(inertia=inertia)


def test_quadrotor_inertia_accepts_an_array():
    system = systems.quadrotor(inertia=np.array([1.0, 2.0, 3.0]))
    assert [system.params[sp.Symbol(s)] for s in ("Ix", "Iy", "Iz")] == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("voltages, exc, match", [
    ((True, 3.0), TypeError, r"^pump_voltages\[0\] must be a finite real number > 0, got True"),
    ("ab", TypeError, r"^pump_voltages must be 2 real numbers > 0"),
    ((3.0,), ValueError, r"^pump_voltages must be 2 real numbers > 0 \(v1, v2\) \[V\], got \(3.0,\)"),
    ((float("nan"), 3.0), ValueError, r"^pump_voltages\[0\] must be finite, got nan"),
    ((3.0, -1.0), ValueError, r"^pump_voltages\[1\] must be > 0, got -1.0"),
])
def test_quadruple_tank_pump_voltages(voltages, exc, match):
    with pytest.raises(exc, match=match):
        systems.quadruple_tank(voltages)


def test_quadruple_tank_valve_settings_and_accepted_voltages():
    with pytest.raises(ValueError, match=r"^gamma1 must be in \(0, 1\)"):
        systems.quadruple_tank(gamma1=1.0)
    low = systems.quadruple_tank(np.array([2.0, 2.0])).operating_point
    assert np.all(low < systems.quadruple_tank((3.0, np.float64(3.0))).operating_point)


# ---- ControlAffineSystem and mechanical_system ------------------------------------------------
X1, X2, U, K = sp.symbols("x1 x2 u k")
GOOD = dict(states=[X1, X2], inputs=[U], f=[X2, -K * X1], g=[[0], [1]], h=[X1])


def _build(**changes):
    kw = {**GOOD, "params": {K: 2.0}, **changes}
    return ControlAffineSystem(kw.pop("states"), kw.pop("inputs"), kw.pop("f"), kw.pop("g"), kw.pop("h"), **kw)


@pytest.mark.parametrize("changes, exc, match", [
    ({"f": [None, 0]}, TypeError, r"^f\[0\] must be a sympy expression or a number, got None"),
    ({"f": [X2, object()]}, TypeError, r"^f\[1\] must be a sympy expression or a number"),
    ({"g": [[0], [None]]}, TypeError, r"^g\[1, 0\] must be a sympy expression or a number, got None"),
    ({"h": [None]}, TypeError, r"^h\[0\] must be a sympy expression or a number, got None"),
    ({"h": "x1"}, TypeError, r"^h must be a sequence of output expressions"),
    ({"E": [[0], [None]]}, TypeError, r"^E\[1, 0\] must be a sympy expression or a number, got None"),
    ({"E": "E"}, TypeError, r"^E must be a matrix of sympy expressions .*got 'E'"),
    ({"E": 5}, TypeError, r"^E must be a matrix"),
    ({"f": [sp.nan, 0]}, ValueError, r"^f\[0\] must be a finite expression, got nan"),
    ({"f": [float("nan"), 0]}, ValueError, r"^f\[0\] must be a finite expression, got nan"),
    ({"g": [[0], [sp.zoo]]}, ValueError, r"^g\[1, 0\] must be a finite expression, got zoo"),
    ({"h": [X1 + sp.oo]}, ValueError, r"^h\[0\] must be a finite expression"),
    ({"E": [[0], [float("inf")]]}, ValueError, r"^E\[1, 0\] must be a finite expression, got oo"),
    ({"params": 5}, TypeError, r"^params must be a mapping \{Symbol or name: value\}, got 5"),
    ({"params": [(K, 2.0)]}, TypeError, r"^params must be a mapping"),
    ({"params": {K: 2.0, "zz": 1.0}}, ValueError, r"^params: 'zz' appears in none of the model's equations"),
    ({"params": {K: "2.0"}}, TypeError, r"^params\[k\] must be a finite real number"),
    ({"params": {K: float("nan")}}, ValueError, r"^params\[k\] must be a finite real number"),
    ({"E": [[0], [1]], "disturbance_names": "d1"}, TypeError,
     r"^disturbance_names must be a sequence of str, got the str 'd1'"),
    ({"E": [[0], [1]], "disturbance_names": [1]}, TypeError, r"^disturbance_names\[0\] must be a str"),
    ({"E": [[0], [1]], "disturbance_names": 5}, TypeError, r"^disturbance_names must be a sequence of str"),
    ({"f": [X2, -X1, 0]}, ValueError, r"^f must have shape \(2, 1\) \(one entry per state: len\(states\) = 2\)"),
])
def test_control_affine_system_arguments(changes, exc, match):
    with pytest.raises(exc, match=match):
        _build(**changes)


def test_control_affine_system_accepts_valid_arguments():
    system = _build(params={"k": np.array(3.0)}, E=np.array([[0.0], [1.0]]), disturbance_names=("load",))
    assert system.params == {K: 3.0} and system.disturbance_names == ("load",)
    assert system.E.shape == (2, 1)
    # a parameter only in E counts as used
    m = sp.Symbol("m")
    assert _build(params={K: 2.0, m: 0.5}, E=[[0], [1 / m]]).params[m] == 0.5


@pytest.mark.parametrize("matrix, exc, match", [
    ("E", TypeError, r"^disturbance_matrix must be a matrix of sympy expressions .*got 'E'"),
    ([[None]], TypeError, r"^disturbance_matrix\[0, 0\] must be a sympy expression or a number, got None"),
    ([[sp.nan]], ValueError, r"^disturbance_matrix\[0, 0\] must be a finite expression"),
])
def test_mechanical_system_disturbance_matrix(matrix, exc, match):
    q, w = sp.symbols("q w")
    with pytest.raises(exc, match=match):
        mechanical_system([q], [w], [U], [U], [q], disturbance_matrix=matrix)


def test_mechanical_system_disturbance_names_and_params():
    q, w = sp.symbols("q w")
    with pytest.raises(TypeError, match="^disturbance_names must be a sequence of str, got the str 'd'"):
        mechanical_system([q], [w], [U], [U], [q], disturbance_names="d")
    with pytest.raises(ValueError, match="^params: 'mm' appears in none"):
        mechanical_system([q], [w], [U], [U], [q], params={"mm": 1.0})


# ---- the methods --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def d2m():
    return systems.damped_two_mass()


@pytest.mark.parametrize("i, exc", [(5, ValueError), (-1, ValueError), (1, ValueError), (True, TypeError),
                                    (1.5, TypeError), ("0", TypeError)])
def test_output_chain_index(d2m, i, exc):
    with pytest.raises(exc, match=r"^i must be an integer in \[0, 0\]"):
        d2m.output_chain(i)


def test_output_chain_accepts_a_numpy_integer(d2m):
    assert d2m.output_chain(np.int64(0)) == d2m.output_chain(0) == (d2m.states[0], d2m.states[2])


@pytest.mark.parametrize("field, exc, match", [
    ("abc", TypeError, r"^field must be a vector of sympy expressions .*n_states = 4"),
    (None, TypeError, r"^field must be a vector"),
    (5, TypeError, r"^field must be a vector"),
    ([1, 2], ValueError, r"^field must have shape \(4, 1\) \(a vector field: one entry per state, n_states = 4\)"),
    ([0, 0, 0, None], TypeError, r"^field\[3\] must be a sympy expression or a number, got None"),
])
def test_lie_derivative_field(d2m, field, exc, match):
    with pytest.raises(exc, match=match):
        d2m.lie_derivative(d2m.states[0], field)


@pytest.mark.parametrize("phi", [None, [1, 2], "x1", True])
def test_lie_derivative_phi(d2m, phi):
    with pytest.raises(TypeError, match="^phi must be a sympy expression"):
        d2m.lie_derivative(phi, d2m.f)


def test_lie_derivative_accepts_lists_rows_and_numbers(d2m):
    x1 = d2m.states[0]
    assert d2m.lie_derivative(x1, [1, 0, 0, 0]) == 1
    assert d2m.lie_derivative(x1, sp.Matrix([[0, 0, 1, 0]])) == 0
    assert d2m.lie_derivative(3, d2m.f) == 0
    assert d2m.lie_derivative(x1, d2m.f) == d2m.states[2]


@pytest.mark.parametrize("expr", [None, "((", object(), [1, 2], True])
def test_lambdify_expr(d2m, expr):
    with pytest.raises(TypeError, match="^expr must be a sympy expression or Matrix"):
        d2m.lambdify(expr)


def test_lambdify_accepts_expressions_and_parsable_strings(d2m):
    x = np.array([1.0, 2.0, 0.0, 0.0])
    assert d2m.lambdify(d2m.states[0] + 1)(x) == 2.0
    assert d2m.lambdify("x1 + x2")(x) == 3.0


@pytest.mark.parametrize("x0, exc, match", [
    ([np.nan] * 4, ValueError, "^x0 must be finite, got nan at index 0"),
    ([0.0, np.inf, 0.0, 0.0], ValueError, "^x0 must be finite, got inf at index 1"),
    ([True] * 4, TypeError, "^x0 must be"),
    ("abcd", TypeError, "^x0 must be"),
    (["a", "b", "c", "d"], TypeError, "^x0 must be"),
    ([0.0] * 3, ValueError, "^x0 must have 4 entries, got 3"),
])
def test_check_operating_point_x0(d2m, x0, exc, match):
    with pytest.raises(exc, match=match):
        d2m.check_operating_point(x0)


def test_check_operating_point_accepts_a_valid_x0(d2m):
    assert d2m.check_operating_point(np.array([0.1, 0.0, 0.0, 0.0])).shape == (1, 1)


def test_f_infinite_at_the_operating_point_is_refused_by_check_operating_point_and_compile(tmp_path):
    system = ControlAffineSystem([X1, X2], [U], [X2, -1 / X1], [[0], [1]], [X1])
    match = (r"^f\[1\] = -1/x1 is not finite at the operating point x0 = \[0.0, 0.0\] \(x1 = 0\): it is zoo "
             "there")
    with pytest.raises(ValueError, match=match):
        system.check_operating_point()
    with pytest.raises(ValueError, match=match):
        system.compile(cache_dir=tmp_path, quiet=True)
    assert not any(tmp_path.iterdir())  # refused before any build
    assert system.check_operating_point([1.0, 0.0])[0, 0] == 1.0  # finite elsewhere


@pytest.mark.parametrize("f, g, h, match", [
    ([X2, -X1], [[0], [1 / X2]], [X1], r"^g\[1, 0\] = 1/x2 is not finite at the operating point .*\(x2 = 0\)"),
    ([X2, -X1], [[0], [1]], [X1 + sp.log(X2)], r"^h\[0\] = x1 \+ log\(x2\) is not finite at the operating point"),
    ([X2, -X1 + sp.sqrt(X1) * X2], [[0], [1]], [X1], None),  # finite at the origin
])
def test_g_and_h_infinite_at_the_operating_point(f, g, h, match):
    system = ControlAffineSystem([X1, X2], [U], f, g, h)
    if match is None:
        assert system.check_operating_point()[0, 0] == 1.0
    else:
        with pytest.raises(ValueError, match=match):
            system.check_operating_point()


def test_alpha_infinite_at_the_operating_point():
    """f, g, h and Gamma = 1 finite at the origin, alpha = L_f^2 x1 = (x2 + sqrt(x1)) / (2 sqrt(x1)) - x1
    is not (nan there)."""
    system = ControlAffineSystem([X1, X2], [U], [X2 + sp.sqrt(X1), -X1], [[0], [1]], [X1])
    with pytest.raises(ValueError, match=r"^alpha\[0\] = .* is not finite at the operating point x0 = \[0.0, 0.0\]"):
        system.check_operating_point()
    assert system.check_operating_point([1.0, 0.0])[0, 0] == 1.0


BOX = [(-1, 1)] * 4


@pytest.mark.parametrize("kw, exc, match", [
    ({"condition_limit": np.nan}, ValueError, "^condition_limit must be finite"),
    ({"condition_limit": np.inf}, ValueError, "^condition_limit must be finite"),
    ({"condition_limit": 0}, ValueError, "^condition_limit must be > 0"),
    ({"condition_limit": -0.5}, ValueError, "^condition_limit must be > 0"),
    ({"condition_limit": True}, TypeError, "^condition_limit must be a finite real number > 0"),
    ({"condition_limit": "0.5"}, TypeError, "^condition_limit must be a finite real number > 0"),
    ({"condition_limit": None}, TypeError, "^condition_limit must be a finite real number > 0"),
    ({"condition_limit": [0.5]}, ValueError, r"^condition_limit must be a real number \(a scalar\)"),
    ({"min_singular_value": np.nan}, ValueError, "^min_singular_value must be finite"),
    ({"min_singular_value": -0.5}, ValueError, "^min_singular_value must be >= 0"),
    ({"min_singular_value": True}, TypeError, "^min_singular_value must be a finite real number >= 0"),
    ({"min_singular_value": 0.5 + 0j}, TypeError, "^min_singular_value must be a finite real number >= 0"),
    ({"min_singular_value": np.array([0.5])}, ValueError, "^min_singular_value must be a real number"),
    ({"seed": True}, TypeError, "^seed must be an integer >= 0, got the bool True"),
    ({"seed": -1}, ValueError, "^seed must be an integer >= 0, got -1"),
    ({"seed": 1.5}, TypeError, "^seed must be an integer >= 0"),
    ({"seed": "a"}, TypeError, "^seed must be an integer >= 0"),
    ({"samples": 1.5}, TypeError, "^samples must be an integer >= 1"),
    ({"samples": 0}, ValueError, "^samples must be an integer >= 1"),
    ({"box": "a"}, TypeError, r"^box must be a mapping state -> \(low, high\) or 4 \(low, high\) pairs"),
    ({"box": [("a", "b")] * 4}, TypeError, "^box must be"),
    ({"box": [(-1, 1)] * 3}, ValueError, r"^box must be a mapping .* got shape \(3, 2\)"),
    ({"box": [(-1, np.nan)] * 4}, ValueError, "^box bounds must be finite with low <= high, .* state x1"),
    ({"box": [(-1, 1)] * 3 + [(1, -1)]}, ValueError, r"^box bounds must be finite with low <= high, got \(1.0, -1.0\) "
                                                     "for the state x2'"),
    ({"box": {"x1": 1.0}}, ValueError, r"^box\['x1'\] must be a \(low, high\) pair of finite real numbers, got the "
                                       "single number 1.0"),
    ({"box": {"x1": None}}, TypeError, r"^box\['x1'\] must be a \(low, high\) pair"),
    ({"box": {"x1": (0, 1, 2)}}, ValueError, r"^box\['x1'\] must be a \(low, high\) pair"),
    ({"box": {"x1": ("a", "b")}}, TypeError, r"^box\['x1'\] must be"),
])
def test_check_regularity_arguments(d2m, kw, exc, match):
    kw = {"box": BOX, "samples": 20, **kw}
    with pytest.raises(exc, match=match):
        d2m.check_regularity(kw.pop("box"), **kw)


def test_check_regularity_accepts_valid_arguments(d2m):
    rep = d2m.check_regularity({"x1": (0.5, 0.5)}, samples=np.int64(5), seed=np.int64(3),
                               condition_limit=np.array(10.0), min_singular_value=np.float32(0.0))
    assert rep.samples == 6 and np.all(rep.points[:, 0] == 0.5) and rep.condition_limit == 10.0
    again = d2m.check_regularity({"x1": (0.5, 0.5)}, samples=5, seed=3)
    assert np.array_equal(rep.points, again.points)


@pytest.mark.parametrize("steps, exc", [("a", TypeError), (1.5, TypeError), (True, TypeError), (0, ValueError)])
def test_dynamic_extension_max_steps_is_checked_first(steps, exc):
    # the three-mass chain needs no extension: the check comes before that ValueError
    with pytest.raises(exc, match="^max_steps must be an integer >= 1"):
        systems.three_mass_chain().dynamic_extension(max_steps=steps)


@pytest.mark.parametrize("measured, exc, match", [
    ("x1", TypeError, r"^measured_states must be a sequence of state names, got the str 'x1' \(one state: \['x1'\]\)"),
    (5, TypeError, "^measured_states must be a sequence of state names .*got 5 of type int"),
    ([None], TypeError, "^measured_states must hold state names"),
    ([1.5], TypeError, "^measured_states must hold state names"),
])
def test_measured_states(d2m, measured, exc, match, tmp_path):
    with pytest.raises(exc, match=match):
        d2m.reconstruction(measured)
    with pytest.raises(exc, match=match):
        d2m.compile(measured_states=measured, cache_dir=tmp_path, quiet=True)


def test_measured_states_accepts_names_symbols_and_indices(d2m):
    x2 = d2m.states[1]
    assert d2m.reconstruction(["x2"]).measured == (1,)
    assert d2m.reconstruction((x2,)).measured == (1,)
    assert d2m.reconstruction(x2).measured == (1,)  # a single Symbol is not ambiguous
    assert d2m.reconstruction(np.array([1])).measured == (1,)
    assert d2m.reconstruction(None).measured == ()


@pytest.mark.parametrize("kw, exc, match", [
    ({"verbose": "yes"}, TypeError, "^verbose must be True or False, got 'yes'"),
    ({"verbose": 2}, TypeError, "^verbose must be True or False, got 2"),
    ({"quiet": "yes"}, TypeError, "^quiet must be True or False"),
    ({"quiet": 1}, TypeError, "^quiet must be True or False"),
    ({"cache_dir": 5}, TypeError, r"^cache_dir must be a path \(str or os.PathLike\) \(a directory\), got 5"),
    ({"cache_dir": ["a"]}, TypeError, r"^cache_dir must be a path \(str or os.PathLike\)"),
])
def test_compile_flags_and_cache_dir(d2m, kw, exc, match):
    with pytest.raises(exc, match=match):
        d2m.compile(**kw)
