"""Batch runs: thread-count invariance, agreement with simulate(), divergence isolation, order,
trajectories, dask, and bad input."""

import dataclasses
import importlib
import pickle
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

import pi_robust as pr
from pi_robust.batch import BatchResult, Scenario, simulate_batch

PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
T_FINAL, DT, SETTLE = 1.0, 1e-4, 0.5
RUN = dict(t_final=T_FINAL, dt=DT, settling_time=SETTLE, progress=False)


def mixed_scenarios(n=9, seed=1):
    """Perturbed true plants, both observer kinds, continuous and sampled, varied disturbances."""
    rng = np.random.default_rng(seed)
    designs = [
        pr.paper_controller("pi"),
        pr.paper_controller("luenberger"),
        pr.paper_controller("pi", observer_bandwidth=350.0),
        pr.paper_controller("luenberger", feedback_poles=((-8.0, -8.0), (-40.0,) * 4), observer_bandwidth=150.0),
        pr.paper_controller("pi", reference=[0.25 + pr.Sine(0.05, 3.0), pr.Constant(0.3)]),  # tracking a sine
        pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], observer="luenberger",
                                   reference=(0.25, 0.3), reference_shaper=40.0),  # shaped set-point
    ]
    out = []
    for i in range(n):
        m, k, kp = (0.5, 217.0, 63.5) * rng.uniform(0.9, 1.1, 3)
        d = [pr.Constant(rng.uniform(-5, 5)), pr.Sine(rng.uniform(0, 10), rng.uniform(1, 10)), pr.Sine(20.0, 10.0)]
        out.append(Scenario(pr.ThreeMassChain(m, k, kp), designs[i % len(designs)], disturbance=d,
                            x0=[0.01 * i, 0.0, -0.01, 0.0, 0.0, 0.0],
                            sample_time=2e-4 if i % 3 == 2 else None, label=f"run{i}"))
    return out


def assert_tables_equal(a, b):
    assert list(a.table) == list(b.table)
    for name in a.table:
        np.testing.assert_array_equal(a.table[name], b.table[name], err_msg=name, strict=True)


@pytest.fixture(scope="module")
def mixed():
    return mixed_scenarios()


@pytest.fixture(scope="module")
def reference_batch(mixed):
    return simulate_batch(mixed, threads=1, **RUN)


def test_table_is_bit_identical_whatever_the_threads_and_chunks(mixed, reference_batch):
    assert_tables_equal(simulate_batch(mixed, threads=2, **RUN), reference_batch)
    assert_tables_equal(simulate_batch(mixed, threads=2, chunk_size=1, **RUN), reference_batch)
    assert_tables_equal(simulate_batch(mixed, threads=5, chunk_size=3, **RUN), reference_batch)


def test_metrics_agree_with_simulate_and_result_metrics(mixed, reference_batch):
    """The C++ online metrics equal SimulationResult.metrics of a full record_every=1 run."""
    tab = reference_batch.table
    assert not tab["diverged"].any()
    for i, s in enumerate(mixed):
        res = pr.simulate(s.plant, s.controller, t_final=T_FINAL, dt=DT, sample_time=s.sample_time,
                          disturbance=s.disturbance, x0=s.x0, record_every=1)
        met = res.metrics(SETTLE)
        for metric in ("max_abs_tracking_error", "rms_tracking_error", "final_tracking_error"):
            got = [tab[f"{metric}_{o}"][i] for o in ("x1", "x3")]
            np.testing.assert_allclose(got, met[metric], rtol=1e-12, atol=0, err_msg=f"{metric}, run {i}")
        got = [tab[f"max_abs_input_{u}"][i] for u in ("u1", "u2")]
        np.testing.assert_allclose(got, met["max_abs_input"], rtol=1e-12, atol=0, err_msg=f"max_abs_input, run {i}")
        assert tab["steps"][i] == round(T_FINAL / DT)
        assert (tab["m"][i], tab["k"][i], tab["kp"][i]) == (s.plant.m, s.plant.k, s.plant.kp)


def test_a_diverging_run_is_marked_and_the_others_complete():
    good = [Scenario(pr.ThreeMassChain(m=m), pr.paper_controller("pi"), disturbance=PAPER_D) for m in (0.45, 0.55)]
    # bandwidth 500 rad/s sampled at 1 ms: the discrete observer-plant loop is unstable
    bad = Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"), disturbance=PAPER_D, sample_time=1e-3)
    out = simulate_batch([good[0], bad, good[1]], **RUN)
    tab = out.table
    assert tab["diverged"].tolist() == [False, True, False]
    with pytest.raises(pr.SimulationDiverged) as info:
        pr.simulate(bad.plant, bad.controller, t_final=T_FINAL, dt=DT, sample_time=1e-3, disturbance=PAPER_D)
    assert tab["message"][1] == str(info.value)
    assert tab["failure_time"][1] == info.value.time
    assert 0 < tab["steps"][1] < 10000 and np.isnan(tab["max_abs_tracking_error_x1"][1])
    assert tab["message"][0] == tab["message"][2] == "" and np.isnan(tab["failure_time"][[0, 2]]).all()
    alone = simulate_batch(good, **RUN).table
    for name in ("max_abs_tracking_error_x1", "rms_tracking_error_x3", "max_abs_input_u2", "steps"):
        np.testing.assert_array_equal(tab[name][[0, 2]], alone[name])


def test_order_is_preserved_with_mixed_observer_kinds(mixed, reference_batch):
    tab = reference_batch.table
    assert tab["index"].tolist() == list(range(len(mixed)))
    assert tab["label"].tolist() == [s.label for s in mixed]
    assert tab["observer"].tolist() == [s.controller.observer for s in mixed]
    np.testing.assert_array_equal(tab["sample_time"], [np.nan if s.sample_time is None else s.sample_time for s in mixed])
    # every row is the row of the same scenario run alone
    for i in (1, 2, 5):
        single = simulate_batch([mixed[i]], **RUN).table
        for name in single:
            if name not in ("index",):
                np.testing.assert_array_equal(tab[name][i], single[name][0], err_msg=name)


def test_trajectories_equal_simulate(mixed):
    chosen = [mixed[4], mixed[5], Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"), sample_time=1e-3)]
    out = simulate_batch(chosen, record_every=10, **RUN)
    assert out.results[2] is None and out.table["diverged"][2]
    for s, res in zip(chosen[:2], out.results[:2]):
        ref = pr.simulate(s.plant, s.controller, t_final=T_FINAL, dt=DT, sample_time=s.sample_time,
                          disturbance=s.disturbance, x0=s.x0, record_every=10)
        for name in ("t", "x", "u", "y", "x_hat", "d", "d_hat", "z", "output", "reference"):
            np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
        assert res.info == ref.info
    # asking for trajectories does not change the table
    plain = simulate_batch(chosen, **RUN)
    assert plain.results == [None] * 3
    assert_tables_equal(out, plain)


def test_trajectories_equal_simulate_when_samples_and_records_do_not_coincide():
    """A sampled run's reference is read at its samples (every 3 steps here) and at its records
    (every 5): simulate reads it there, the batch at every step for its metrics too. The values at
    a sample must not depend on which other points were read (a shaped set-point, whose grid
    carries values from point to point), so the trajectories are the same to the bit."""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], observer="pi",
                                      reference=(0.25, 0.3), reference_shaper=40.0)
    s = Scenario(pr.ThreeMassChain(), ctrl, sample_time=3 * DT, disturbance=[1.0, pr.Sine(2.0, 5.0), 0.0])
    run = dict(t_final=0.2, dt=DT, record_every=5)
    res = simulate_batch([s], settling_time=0.1, progress=False, **run).results[0]
    ref = pr.simulate(s.plant, s.controller, sample_time=s.sample_time, disturbance=s.disturbance, **run)
    for name in ("x", "u", "x_hat", "d_hat", "z", "reference"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)


def test_result_container(reference_batch):
    assert isinstance(reference_batch, BatchResult) and len(reference_batch) == 9
    assert all(not col.flags.writeable for col in reference_batch.table.values())
    assert reference_batch.info["settling_time"] == SETTLE
    pd = importlib.import_module("pandas")
    df = reference_batch.to_pandas()
    assert isinstance(df, pd.DataFrame) and df.shape == (9, len(reference_batch.table))


def test_progress_line_only_when_asked(capsys):
    s = [Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"))] * 3
    simulate_batch(s, t_final=0.1, dt=1e-4, settling_time=0.0, chunk_size=1, progress=True)
    err = capsys.readouterr().err
    assert "\r" in err and "3/3 runs" in err and err.endswith("\n")
    simulate_batch(s, t_final=0.1, dt=1e-4, settling_time=0.0)  # not a terminal: auto is off
    simulate_batch(s, t_final=0.1, dt=1e-4, settling_time=0.0, progress=False)
    assert capsys.readouterr().err == ""


def test_scenario_is_validated_frozen_and_picklable():
    ctrl = pr.paper_controller("pi")
    s = Scenario(pr.ThreeMassChain(), ctrl, disturbance=[5, 0, 0], x0=np.arange(6) * 0.01, sample_time=1e-3, label="a")
    assert isinstance(s.disturbance, tuple) and s.disturbance[0](0.0) == 5.0
    assert not s.x0.flags.writeable
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.label = "b"
    t = pickle.loads(pickle.dumps(s))
    assert (t.label, t.sample_time, t.plant, t.x0.tolist()) == ("a", 1e-3, s.plant, s.x0.tolist())
    with pytest.raises(ValueError, match="x0 must have 6 entries"):
        dataclasses.replace(s, x0=[0, 0])


@pytest.mark.parametrize(
    "make, error, match",
    [
        (lambda c: Scenario(c.plant._core, c), TypeError, "plant must be the same model as the controller"),
        (lambda c: Scenario(object(), c), TypeError, "plant must be the same model as the controller"),
        (lambda c: Scenario(c.plant, "pi"), TypeError, "controller must be a pi_robust.IoLinearizingController"),
        (lambda c: Scenario(c.plant, c, disturbance=[1, 2]), ValueError, "disturbance must have exactly 3"),
        (lambda c: Scenario(c.plant, c, sample_time=-1e-3), ValueError, "sample_time must be > 0"),
        (lambda c: Scenario(c.plant, c, label=3), TypeError, "label must be a str"),
    ],
)
def test_scenario_rejects_bad_input(make, error, match):
    with pytest.raises(error, match=match):
        make(pr.paper_controller("pi"))


GOOD = [Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"))]


@pytest.mark.parametrize(
    "scenarios, kwargs, error, match",
    [
        ([], {}, ValueError, "scenarios must hold at least one Scenario"),
        (GOOD[0], {}, TypeError, "scenarios must be an iterable"),
        (GOOD + ["run"], {}, TypeError, r"scenarios\[1\] must be a pi_robust.batch.Scenario"),
        (GOOD, {"threads": 0}, ValueError, "threads must be an integer >= 1"),
        (GOOD, {"threads": 1.5}, TypeError, "threads must be an integer"),
        (GOOD, {"chunk_size": 0}, ValueError, "chunk_size must be an integer >= 1"),
        (GOOD, {"record_every": 0}, ValueError, "record_every must be an integer >= 1"),
        (GOOD, {"settling_time": 2.0}, ValueError, "settling_time must lie in"),
        (GOOD, {"settling_time": -1.0}, ValueError, "settling_time must be >= 0"),
        (GOOD, {"t_final": 0.10005}, ValueError, "t_final = .* must be a positive integer multiple of dt"),
        (GOOD, {"max_abs_state": 0.0}, ValueError, "max_abs_state must be > 0"),
        (GOOD, {"progress": "yes"}, TypeError, "progress must be True, False or None"),
        ([Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"), sample_time=1.5e-4)], {}, ValueError,
         r"scenarios\[0\].sample_time = .* must be a positive integer multiple of dt"),
    ],
)
def test_simulate_batch_rejects_bad_input(scenarios, kwargs, error, match):
    args = dict(t_final=1.0, dt=1e-4, settling_time=0.5, progress=False)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        simulate_batch(scenarios, **args)


def test_dask_path_equals_the_local_path(mixed, reference_batch):
    distributed = importlib.import_module("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        out = simulate_batch(mixed, client=client, **RUN)
        assert_tables_equal(out, reference_batch)
        few = simulate_batch(mixed[:3], client=client, chunk_size=1, record_every=50, **RUN)
        with pytest.raises(TypeError, match="client must be a dask.distributed.Client"):
            simulate_batch(mixed, client="tcp://localhost:8786", **RUN)
    local = simulate_batch(mixed[:3], record_every=50, **RUN)
    assert_tables_equal(few, local)
    for a, b in zip(few.results, local.results):
        np.testing.assert_array_equal(a.x, b.x)
        assert a.info == b.info


def test_an_exception_inside_a_worker_is_caught_and_reported_by_scenario(monkeypatch):
    """A run that diverges at its first step, asked for a log of 10^12 steps: refused up front;
    with the size check lifted, the C++ allocation fails (std::bad_alloc) inside the worker
    thread and simulate_batch reports it, naming the run."""
    blowup = Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"), x0=[2e6, 0, 0, 0, 0, 0])
    args = dict(t_final=1e8, dt=1e-4, settling_time=0.0, progress=False)
    assert simulate_batch([blowup], **args).table["steps"].tolist() == [1]  # no log: fine
    with pytest.raises(ValueError, match="increase record_every"):
        simulate_batch([blowup, blowup], record_every=1, threads=2, **args)
    monkeypatch.setattr(sys.modules["pi_robust.loop"], "MAX_LOG_BYTES", float("inf"))
    with pytest.raises(RuntimeError, match=r"scenarios\[0\] failed inside the C\+\+ core: .*bad_alloc"):
        simulate_batch([blowup, blowup], record_every=1, threads=2, **args)


def test_robustness_study_example(tmp_path, capsys):
    script = Path(__file__).resolve().parent.parent / "examples" / "robustness_study.py"
    main = runpy.run_path(str(script), run_name="example")["main"]
    out = tmp_path / "study.png"
    batch = main(["--runs", "4", "--spread", "0.05", "--t-final", "1.5", "--out", str(out)])
    tab = batch.table
    assert len(batch) == 8 and not tab["diverged"].any()
    pi, classical = (tab["max_abs_tracking_error_x1"][tab["observer"] == o] for o in ("pi", "luenberger"))
    assert pi.max() < classical.min()
    assert out.stat().st_size > 1000
    printed = capsys.readouterr().out
    assert "PI-observer" in printed and "p50" in printed
