"""The paper's example (section 5): the proposed design against the classical one."""

import numpy as np
import pytest

import pi_robust as pr


@pytest.fixture(scope="module")
def runs():
    return {obs: pr.paper_example(obs) for obs in ("pi", "luenberger")}


def test_pi_design_tracks_both_outputs(runs):
    res = runs["pi"]
    late = res.t >= 1.0
    assert np.abs(res.tracking_error[:, late]).max() < 1e-3


def test_classical_design_is_offset_by_d1(runs):
    res = runs["luenberger"]
    l1, l2 = res.info["controller"]["observer_gains"][0]
    assert res.tracking_error[0, -1] == pytest.approx(0.1 * (1 + 20 * l1 / l2), rel=1e-6)


def test_disturbance_estimates_converge(runs):
    res = runs["pi"]
    late = res.t >= 1.0
    np.testing.assert_allclose(res.d_hat[0, late], 5.0, atol=1e-6)  # m eta1 -> d1
    assert np.abs(res.d_hat[1, late] - 10 * np.sin(5 * res.t[late])).max() < 0.3  # 3 % of the amplitude


def test_d3_estimate_carries_the_documented_bias(runs):
    """eq. 25 leaves out d3''/m: for d3 = 20 sin 10t the estimate is 20 (1 + 100/(m Gamma_22)) sin 10t."""
    res = runs["pi"]
    late = res.t >= 1.0
    t = res.t[late]
    basis = np.column_stack([np.sin(10 * t), np.cos(10 * t), np.sin(5 * t), np.cos(5 * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, res.d_hat[2, late], rcond=None)
    amplitude = np.hypot(coef[0], coef[1])
    factor = pr.ThreeMassChain().d3_bias_factor(10.0)
    assert factor == pytest.approx(1.2304, abs=1e-4)
    assert amplitude / 20.0 == pytest.approx(factor, rel=5e-3)


def test_velocities_are_reconstructed(runs):
    res = runs["pi"]
    late = res.t >= 0.5
    err = np.abs(res.x_hat[3:, late] - res.x[3:, late]).max(axis=1)
    assert np.all(err < 2e-3), err


def test_sampled_paper_loop_at_10khz_still_tracks():
    res = pr.paper_example("pi", dt=1e-5, sample_time=1e-4, record_every=100)
    assert res.info["sample_time"] == 1e-4
    assert np.abs(res.tracking_error[:, res.t >= 1.0]).max() < 1e-3


def test_unknown_override_is_rejected():
    with pytest.raises(TypeError, match="unexpected overrides"):
        pr.paper_example("pi", gain=3)
