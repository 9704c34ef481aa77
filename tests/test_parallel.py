"""The batch runner: the same results here, in a process or thread pool, and on Dask."""

import operator

import numpy as np
import pytest

from sketchsoup_nb._parallel import Runner, batch_size, run_batches
from sketchsoup_nb.errors import InputError

TASKS = [(np.arange(k), k) for k in range(1, 9)]
EXPECTED = {i: np.arange(k) * k for i, (_, k) in enumerate(TASKS)}


def _check(results):
    results = list(results)
    assert sorted(i for i, _ in results) == list(range(len(TASKS)))
    for i, r in results:
        np.testing.assert_array_equal(r, EXPECTED[i])


@pytest.mark.parametrize("n_jobs, threads", [(1, False), (2, False), (2, True)])
def test_local_runs_give_every_result_once(n_jobs, threads):
    _check(run_batches(operator.mul, TASKS, n_jobs=n_jobs, threads=threads))


def test_progress_counts_weights_after_each_result():
    seen = []
    out = run_batches(
        operator.add,
        [(1, 1), (2, 2), (3, 3)],
        n_jobs=1,
        weights=[1, 2, 5],
        progress=lambda d, t: seen.append((d, t)),
    )
    assert next(out) == (0, 2) and seen == []
    assert list(out) == [(1, 4), (2, 6)]
    assert seen == [(1, 8), (3, 8), (8, 8)]


def test_no_tasks_runs_nothing_and_reports_nothing():
    seen = []
    assert list(run_batches(operator.add, [], progress=lambda d, t: seen.append(d))) == []
    assert seen == []


def test_batch_size_bounds():
    assert batch_size(100, 1) == 16
    assert batch_size(10**9, 64) == 2000
    assert batch_size(64_000, 4, per_worker=8, low=1, high=10**6) == 2000


def test_bad_scheduler():
    pytest.importorskip("dask.distributed")
    with pytest.raises(InputError, match="scheduler must be"):
        Runner(scheduler=42)


def test_dask_client_and_address_count_the_cluster_workers():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            with Runner(scheduler=client) as runner:
                assert runner.workers == 2
                _check(runner.run(operator.mul, TASKS))
            assert client.status == "running"
        # An address: the runner opens its own Client (not the default one)
        # and closes it when done.
        with Runner(scheduler=cluster.scheduler_address) as runner:
            assert runner.workers == 2
            _check(runner.run(operator.mul, TASKS))
            own = runner.client
        assert own.status == "closed"
        _check(run_batches(operator.mul, TASKS, scheduler=cluster.scheduler_address))


@pytest.mark.parametrize("address", ["garbage", "tcp://", "tcp://host", "tcp://h:99999", "h:8786"])
def test_a_scheduler_address_that_cannot_be_one_is_refused_at_once(address):
    with pytest.raises(InputError, match="not a Dask scheduler address"):
        Runner(scheduler=address)


def test_a_scheduler_that_does_not_answer_is_an_input_error(monkeypatch):
    pytest.importorskip("dask.distributed")
    import sketchsoup_nb._parallel as parallel

    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(InputError, match="no Dask scheduler answered"):
        Runner(scheduler="tcp://127.0.0.1:9")
