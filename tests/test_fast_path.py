"""What the fast paths of issue 4 must not change: results built without the public
constructor's checks, signals sampled on the RK4 half-step grid, controllers and signal
conversions cached between runs."""

import json
import pickle

import numpy as np
import pytest

import pi_robust as pr
from pi_robust.result import SimulationResult

POLES = [(-10, -10), (-50,) * 4]
PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
FIELDS = ("t", "x", "u", "y", "x_hat", "d", "d_hat", "z", "output", "reference")


def assert_json_native(obj, where="info"):
    """Only the types json.loads produces: the public constructor's normalization is a no-op."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            assert type(k) is str, where
            assert_json_native(v, f"{where}[{k!r}]")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            assert_json_native(v, f"{where}[{i}]")
    else:
        assert obj is None or type(obj) in (str, int, float, bool), f"{where}: {type(obj).__name__}"


RUNS = {
    "continuous": dict(t_final=0.05, dt=1e-4, disturbance=PAPER_D),
    "sampled, noise, dropouts": dict(t_final=0.05, dt=1e-4, sample_time=2e-4, disturbance=PAPER_D,
                                     measurement_noise=1e-6, dropouts=[(0.01, 0.02, 1)]),
    "x0, record_every": dict(t_final=0.05, dt=1e-4, x0=[0.01, 0, 0, 0, 0, 0], record_every=7),
}


@pytest.mark.parametrize("shaper", [None, 20.0])
@pytest.mark.parametrize("run", RUNS)
def test_result_equals_what_the_public_constructor_makes(run, shaper):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), reference_shaper=shaper)
    res = pr.simulate(plant, ctrl, **RUNS[run])
    assert_json_native(res.info)
    checked = SimulationResult(**{f: getattr(res, f) for f in FIELDS}, info=res.info)
    assert checked.info == res.info
    assert json.loads(json.dumps(res.info)) == res.info
    for f in FIELDS:
        arr = getattr(res, f)
        assert arr.dtype == np.float64 and not arr.flags.writeable, f
        np.testing.assert_array_equal(arr, getattr(checked, f))
    np.testing.assert_array_equal(res.output, res.x[list(plant.output_coordinates)])
    counts = res.info["status_counts"]
    assert set(counts) == {"measurement_missing", "saturated", "singular_decoupling", "non_finite_input",
                           "not_discretized", "reconstruction_failed", "fault_alarm"}
    if "dropouts" in RUNS[run]:  # samples at t in [0.01, 0.02) of Ts = 2e-4, logged every step
        assert counts["measurement_missing"] == pytest.approx(100, abs=2)
    else:
        assert counts["measurement_missing"] == 0


def test_results_do_not_share_memory():
    plant = pr.ThreeMassChain()
    ctrl = pr.paper_controller()
    a = pr.simulate(plant, ctrl, t_final=0.01, dt=1e-4, disturbance=PAPER_D)
    b = pr.simulate(plant, ctrl, t_final=0.01, dt=1e-4, disturbance=PAPER_D)
    for f in FIELDS:
        assert not np.shares_memory(getattr(a, f), getattr(b, f)), f
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))  # the cached controller is not mutated


def test_info_built_on_first_access_is_the_runs_and_survives_pickle_and_copy():
    """simulate builds `info` when it is first read: it must be the metadata of the run even if
    the caller's x0, disturbance list and dropouts change in between, and pickling, copying and
    dataclasses.replace must carry the metadata itself."""
    import copy
    import dataclasses

    plant = pr.ThreeMassChain()
    ctrl = pr.paper_controller()
    x0 = np.array([0.01, 0, 0, 0, 0, 0])
    dist = list(PAPER_D)
    drops = [[0.01, 0.02, 1]]
    kw = dict(t_final=0.02, dt=1e-4, sample_time=1e-4)
    fresh = [pr.simulate(plant, ctrl, x0=x0, disturbance=dist, dropouts=drops, **kw) for _ in range(5)]
    expected = pr.simulate(plant, ctrl, x0=x0, disturbance=dist, dropouts=drops, **kw).info  # read at once
    assert "info" not in vars(fresh[0])  # not built yet
    x0[0] = 0.5
    dist[1] = pr.Constant(1.0)
    drops[0][2] = 0
    restored = [
        fresh[0],
        pickle.loads(pickle.dumps(fresh[1])),
        copy.copy(fresh[2]),
        copy.deepcopy(fresh[3]),
        dataclasses.replace(fresh[4], x=fresh[4].x),
    ]
    for res in restored:
        assert res.info == expected
        assert res.info["x0"][0] == 0.01 and res.info["disturbance"][1] == repr(PAPER_D[1])
        assert res.info["dropouts"] == [[0.01, 0.02, 1]]
        assert "_info_builder" not in vars(res)
    assert restored[0].info is restored[0].info  # built once
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        _ = fresh[0].nonexistent


def rounding_bound(sines, t_max):
    """What two correct evaluations of sum A sin(w t + p) may differ by: the rounding of the
    argument w t + p (a few ulps of its size) and of 32 rotations, times the amplitude."""
    eps = np.finfo(float).eps
    return sum(abs(a) * (64 * eps + 4 * eps * (abs(w) * t_max + abs(p))) for a, w, p in sines)


def test_disturbances_on_the_grid_match_direct_evaluation():
    """The loop carries each sine by rotations between exact anchorings: the logged values must
    agree with evaluating the signal at the logged times to rounding."""
    plant = pr.ThreeMassChain()
    sines = [[(3.0, 377.0, 1.0)], [(10.0, 5.0, 0.0)], [(20.0, 10.0, -0.5)]]
    dist = [pr.Constant(5.0) + pr.Sine(*sines[0][0]), pr.Sine(*sines[1][0]), pr.Sine(*sines[2][0])]
    for kw in ({"t_final": 2.0}, {"t_final": 0.5, "sample_time": 2e-4}):
        res = pr.simulate(plant, pr.paper_controller(), dt=1e-4, disturbance=dist, **kw)
        expected = np.vstack([d(res.t) for d in dist])
        for i, s in enumerate(sines):
            bound = rounding_bound(s, kw["t_final"])
            assert np.abs(res.d[i] - expected[i]).max() <= bound, (kw, i)
            assert bound < 1e-11


def test_reference_derivatives_on_the_grid_match_direct_evaluation():
    plant = pr.ThreeMassChain()
    ref = [pr.Sine(0.1, 2.0), pr.Constant(0.3) + pr.Sine(0.05, 3.0, 0.2)]
    ctrl = pr.IoLinearizingController(plant, POLES, reference=ref)
    res = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, record_every=3)
    np.testing.assert_allclose(res.reference, np.vstack([r(res.t) for r in ref]), rtol=0, atol=1e-15)
    # the feed-forward uses the derivatives up to the 4th from the same grid: with them right,
    # e1 is the closed-form transient of e'' + 20 e' + 100 e = 0, e(0) = 0, e'(0) = -0.2, and e2
    # has decayed to rounding (4 poles at -50) by t = 0.8
    t = res.t
    np.testing.assert_allclose(res.tracking_error[0], -0.2 * t * np.exp(-10 * t), atol=1e-9)
    assert np.abs(res.tracking_error[1, t >= 0.8]).max() < 1e-9


def test_controller_pickles_after_use_and_with_reference_is_not_stale():
    plant = pr.ThreeMassChain()
    ctrl = pr.paper_controller()
    first = pr.simulate(plant, ctrl, t_final=0.2, dt=1e-4, disturbance=PAPER_D)
    clone = pickle.loads(pickle.dumps(ctrl))
    again = pr.simulate(plant, clone, t_final=0.2, dt=1e-4, disturbance=PAPER_D)
    np.testing.assert_array_equal(first.x, again.x)
    moved = ctrl.with_reference((0.1, -0.2))
    res = pr.simulate(plant, moved, t_final=2.0, dt=1e-4, disturbance=PAPER_D, record_every=100)
    np.testing.assert_allclose(res.output[:, -1], [0.1, -0.2], atol=1e-3)
    np.testing.assert_array_equal(res.reference[:, -1], [0.1, -0.2])


def test_signal_conversion_is_cached_and_unchanged():
    sig = pr.Sine(2.0, 3.0, 0.4) + pr.Table([0.0, 1.0], [0.0, 1.0]) + pr.Step(1.0, 0.5, omega=10.0, order=2)
    spec = sig._spec()
    assert sig._spec() is spec
    constant, sines, tables, steps = spec
    assert (constant, sines, steps) == (0.0, [(2.0, 3.0, 0.4)], [(0.5, 1.0, 10.0, 2)])
    np.testing.assert_array_equal(tables[0][0], [0.0, 1.0])
    assert sig._repr() == repr(sig)


@pytest.mark.parametrize("kw", [{"omega": 1e16}, {"omega": -2e15}, {"phase": 1e300}])
def test_sine_refuses_arguments_that_lose_the_phase(kw):
    args = {"amplitude": 1.0, "omega": 1.0, "phase": 0.0, **kw}
    with pytest.raises(ValueError, match=next(iter(kw))):
        pr.Sine(**args)
