"""The raw bindings (pi_robust._core) against the design-time matrices computed by scipy."""

import functools

import numpy as np
import pytest
from scipy.linalg import expm

import pi_robust as pr
from pi_robust import _core, codegen
from pi_robust.design import discretize_observer, extended_chain_matrices, chain_matrices


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("integral", [True, False])
def test_observer_derivative_is_the_matrix_form(order, integral):
    rng = np.random.default_rng(order)
    A, B, C = extended_chain_matrices(order) if integral else chain_matrices(order)
    n = A.shape[0]
    L = rng.uniform(1, 10, size=n)
    z = rng.normal(size=n)
    v, y = rng.normal(), rng.normal()
    expected = A @ z + B.ravel() * v + L * (y - C @ z)
    np.testing.assert_allclose(_core.chain_observer_derivative(L, integral, z, v, y), expected, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("order", [2, 4])
def test_observer_update_is_the_exact_discretization(order):
    L = pr.pi_observer_gains(order, bandwidth=300.0)
    ts = 1e-4
    phi, gv, gy = discretize_observer(L, ts)
    A, B, C = extended_chain_matrices(order)
    F = A - np.outer(L, C)
    np.testing.assert_allclose(phi, expm(F * ts), rtol=1e-12, atol=1e-12)
    z = np.random.default_rng(0).normal(size=order + 1)
    next_z = _core.chain_observer_update(phi, gv, gy, z, 0.7, -0.2)
    np.testing.assert_allclose(next_z, phi @ z + gv * 0.7 + gy * -0.2, rtol=1e-13)


def test_core_signal_matches_python_signal():
    sig = pr.Constant(1.5) + pr.Sine(2.0, 3.0, 0.4) + pr.Table([0.0, 1.0, 2.0], [0.0, 4.0, -1.0])
    core = sig._to_core()
    assert isinstance(core, _core.Signal)
    t = np.linspace(-1, 3, 101)
    np.testing.assert_allclose(core.evaluate(t), sig(t), rtol=1e-14, atol=1e-14)


def test_core_table_rejects_bad_samples():
    with pytest.raises(ValueError, match="strictly increasing"):
        _core.Table([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="same length"):
        _core.Table([0.0, 1.0], [1.0])


def test_core_controller_layout():
    pi, lu = _core.ThreeMassChainPIController, _core.ThreeMassChainLuenbergerController
    assert (pi.NZ, pi.NK, list(pi.observer_offsets), list(pi.observer_dims)) == (11, 6, [0, 3, 8], [3, 5, 3])
    assert (lu.NZ, lu.NK, list(lu.observer_offsets), list(lu.observer_dims)) == (8, 6, [0, 2, 6], [2, 4, 2])
    assert list(pi.observer_coordinates) == [0, 2, 1]


def test_core_controller_rejects_wrong_sizes():
    plant = _core.ThreeMassChain()
    with pytest.raises(ValueError, match="observer_gains must have 11 entries"):
        _core.ThreeMassChainPIController(plant, np.ones(10), np.ones(6), np.zeros(2))
    with pytest.raises(ValueError, match="feedback_gains must have 6"):
        _core.ThreeMassChainPIController(plant, np.ones(11), np.ones(5), np.zeros(2))
    ctrl = _core.ThreeMassChainPIController(plant, np.ones(11), np.ones(6), np.zeros(2))
    with pytest.raises(ValueError, match="y must have 3"):
        ctrl.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"phi must have shape \(11, 11\)"):
        ctrl.set_discretization(np.eye(3), np.zeros(11), np.zeros(11))


def test_core_controller_rejects_non_finite_and_inconsistent_configuration():
    """The checks live in the C++ core (a C++ user gets them too); they reach Python as ValueError."""
    plant = _core.ThreeMassChain()
    ok = (np.ones(11), np.ones(6), np.zeros(2))
    with pytest.raises(ValueError, match="observer_gains must be finite; entry 3 is nan"):
        _core.ThreeMassChainPIController(plant, np.where(np.arange(11) == 3, np.nan, 1.0), *ok[1:])
    with pytest.raises(ValueError, match="feedback_gains must be finite; entry 0 is inf"):
        _core.ThreeMassChainLuenbergerController(plant, np.ones(8), np.r_[np.inf, np.ones(5)], ok[2])
    with pytest.raises(ValueError, match="reference must be finite"):
        _core.ThreeMassChainPIController(plant, *ok[:2], np.array([0.1, np.nan]))
    ctrl = _core.ThreeMassChainPIController(plant, *ok)
    with pytest.raises(ValueError, match="u_min must be <= u_max; input 0"):
        ctrl.set_input_limits([1.0, -1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="must not be NaN"):
        ctrl.set_input_limits([np.nan, -1.0], [1.0, 1.0])
    ctrl.set_input_limits([-np.inf, -1.0], [1.0, np.inf])  # infinite bounds: no limit on that side
    with pytest.raises(ValueError, match="min_rcond must be finite and >= 0"):
        ctrl.min_rcond = -1.0
    phi = np.eye(11)
    phi[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"phi must be finite; entry \(2, 5\) is nan"):
        ctrl.set_discretization(phi, np.zeros(11), np.zeros(11), sample_time=1e-4)
    assert ctrl.sample_time is None
    with pytest.raises(ValueError, match="z must be finite"):
        ctrl.observer_state = np.full(11, np.inf)
    x0, z0, dist = np.zeros(6), np.zeros(11), [[0.0, [], [], []]] * 3
    simulate = pr.ThreeMassChain()._core_module.simulate
    assert not simulate(plant, ctrl, dist, x0, z0, 1e-3, 1e-4, 0, 1, 1e6)["diverged"]
    with pytest.raises(ValueError, match="z0 must be finite; entry 10 is nan"):
        simulate(plant, ctrl, dist, x0, np.r_[z0[:10], np.nan], 1e-3, 1e-4, 0, 1, 1e6)


def test_the_sampled_loop_refuses_a_controller_discretized_for_another_sample_time():
    plant = pr.ThreeMassChain()
    design = pr.paper_controller()
    assert design.to_core().sample_time is None
    core = design.to_core(sample_time=2e-4)
    assert core.sample_time == 2e-4
    dist = [s._spec() for s in (pr.Constant(5.0), pr.Constant(0.0), pr.Constant(0.0))]
    x0 = np.zeros(6)
    run = functools.partial(plant._core_module.simulate, plant._core, core, dist, x0, None, 1e-3, 1e-4)
    with pytest.raises(ValueError, match=r"discretized for a sample time of 0.0002 s, the loop samples every 0.0001 s"):
        run(1, 1, 1e6)  # sample_every = 1: Ts = 1e-4
    assert not run(2, 1, 1e6)["diverged"]  # sample_every = 2: the design's Ts
    with pytest.raises(ValueError, match="sample_time must be finite and > 0"):
        core.set_discretization(*design.discretization(1e-4), sample_time=-1.0)
    # the batch refuses it before any run starts, naming the run
    z0 = core.initial_observer_state(x0[:3])
    with pytest.raises(ValueError, match=r"run 1: the controller was discretized for a sample time of 0.0002 s"):
        _core.simulate_batch_with(codegen.builtin_batch("pi"), [plant._core] * 2, [core] * 2, [dist] * 2, [[], []],
                                  [x0] * 2, [z0] * 2, [2, 1], 1e-3, 1e-4, 0.0, 0, 1e6, 1)
    # a discretization given without its sample time is trusted at any rate
    core.set_discretization(*design.discretization(2e-4))
    assert core.sample_time is None and not run(1, 1, 1e6)["diverged"]


def test_stubs_cover_the_extension():
    """python/pi_robust/_core.pyi (pybind11-stubgen) names every public object of the extension."""
    import ast
    from pathlib import Path

    stub = Path(pr.__file__).with_name("_core.pyi")
    assert Path(pr.__file__).with_name("py.typed").exists()
    tree = ast.parse(stub.read_text())
    names = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    names |= {n.target.id for n in tree.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}
    public = {n for n in dir(_core) if not n.startswith("_")}
    assert public <= names, sorted(public - names)
