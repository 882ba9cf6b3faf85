"""simulate_batch on a dask.distributed cluster (issue 14, item 4: scale-out stays real): the table
of a run spread over worker processes equals the local one, column by column, exactly.

Worker processes (not threads) so that every scenario really travels pickled to another Python
process and its C++ objects are rebuilt there. dask.distributed comes with the test extra;
without it these tests fail (no skip)."""

import importlib

import numpy as np
import pytest

import pi_robust as pr
from pi_robust.batch import Scenario, simulate_batch

distributed = importlib.import_module("dask.distributed")

PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
RUN = dict(t_final=0.4, dt=1e-4, settling_time=0.2, progress=False)


def scenarios():
    """A Monte-Carlo set as issue 14 describes it (true mass spread +-10 %), both observer kinds,
    a sampled run with an input delay, a labelled one and a run that diverges at once."""
    rng = np.random.default_rng(14)
    pi, lu = pr.paper_controller("pi"), pr.paper_controller("luenberger")
    out = [Scenario(pr.ThreeMassChain(m=0.5 * f), pi, disturbance=PAPER_D) for f in rng.uniform(0.9, 1.1, 10)]
    out.insert(3, Scenario(pr.ThreeMassChain(k=200.0), lu, disturbance=PAPER_D, label="luenberger"))
    out.insert(6, Scenario(pr.ThreeMassChain(m=0.45), pi, disturbance=[1.0, 0.0, 0.0], sample_time=2e-4,
                           input_delay=1e-4, x0=[0.01, 0, 0, 0, 0, 0]))
    out.append(Scenario(pr.ThreeMassChain(), pi, x0=[2e6, 0, 0, 0, 0, 0], label="blows up"))
    return out


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    # the workers' scratch space in pytest's temporary folder, not dask's default in the system's
    scratch = tmp_path_factory.mktemp("dask-scratch")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40, local_directory=str(scratch)) as cluster, \
            distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def local():
    """Every run alone (no lanes): what the cluster, stepping runs in lanes, must reproduce."""
    return simulate_batch(scenarios(), threads=2, lanes=1, **RUN)


def assert_same_table(got, expected):
    assert list(got.table) == list(expected.table)
    for name, col in expected.table.items():
        other = got.table[name]
        assert other.dtype == col.dtype, name
        if col.dtype.kind == "f":
            assert np.array_equal(other, col, equal_nan=True), name
        else:
            assert other.tolist() == col.tolist(), name


def test_the_scenarios_cover_what_the_table_distinguishes(local):
    tab = local.table
    assert tab["diverged"].tolist().count(True) == 1 and tab["message"][-1] != ""
    assert set(tab["observer"].tolist()) == {"pi", "luenberger"}
    assert np.isnan(tab["sample_time"]).sum() == len(local) - 1
    assert len(set(tab["max_abs_tracking_error_x1"][~tab["diverged"]].tolist())) == len(local) - 1


@pytest.mark.parametrize("chunk_size, threads, lanes", [(None, None, None), (1, 1, None), (4, 2, 4), (8, 1, 2)])
def test_the_cluster_gives_the_local_table(client, local, chunk_size, threads, lanes):
    out = simulate_batch(scenarios(), client=client, chunk_size=chunk_size, threads=threads, lanes=lanes, **RUN)
    assert_same_table(out, local)
    assert out.results == [None] * len(local)
    assert (local.info["lane_width"] == 1).all()
    # inside each task the runs of a chunk share lanes (a chunk of one runs alone)
    widths = out.info["lane_width"]
    if chunk_size == 1:
        assert (widths == 1).all()
    else:
        assert (widths == (lanes or pr.batch.default_lane_width())).sum() >= len(local) // 2, widths


def test_the_tasks_ran_in_the_worker_processes(client, local):
    import os

    worker_pids = client.run(os.getpid)
    assert len(worker_pids) == 2 and os.getpid() not in worker_pids.values()
    with distributed.get_task_stream(client) as stream:
        out = simulate_batch(scenarios(), client=client, chunk_size=2, **RUN)
    chunks = [t for t in stream.data if "_run_chunk" in str(t["key"])]
    # grouped by model and observer type (12 PI, 1 Luenberger), then cut into chunks of 2
    assert len(chunks) == 6 + 1
    assert {t["worker"] for t in chunks} <= set(worker_pids)
    assert_same_table(out, local)


def test_trajectories_from_the_cluster_equal_the_local_ones(client):
    few = scenarios()[:3]
    here = simulate_batch(few, record_every=100, **RUN)
    there = simulate_batch(few, client=client, chunk_size=1, record_every=100, **RUN)
    assert_same_table(there, here)
    for a, b in zip(there.results, here.results):
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.z, b.z)
        assert a.info == b.info
