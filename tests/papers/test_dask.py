"""The ``--scheduler`` path of ``python -m papers.thesis`` on a real Dask cluster.

A ``dask.distributed.LocalCluster`` with two worker processes (loopback only) runs a
quick figure through the runner's command line; its JSON must equal the one of the local
process pool (every repetition is seeded from its own ``SeedSequence``, so the backend
must not change a number).
"""

from __future__ import annotations

import json
import operator
import os
from pathlib import Path

import pytest
from dask.distributed import Client, LocalCluster

from papers.thesis import _runner

FIGURE = "5.1"  # quick: 40 seeded repetitions mapped over the backend


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        yield c


def _figure_json(output: Path, *backend: str) -> dict:
    argv = [FIGURE, "--quick", "--no-progress", "--output", str(output), *backend]
    assert _runner.main(argv) == 0
    data = json.loads((output / f"{_runner.stem(FIGURE)}.json").read_text())
    data.pop("wall_s")
    meta = data.pop("meta")  # where and when: differs between the two runs
    assert meta["command"].startswith(f"python -m papers.thesis {FIGURE} --output OUT")
    return data


def test_scheduler_gives_the_numbers_of_the_process_pool(cluster, tmp_path):
    dask_out = _figure_json(tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    pool_out = _figure_json(tmp_path / "pool", "--jobs", "2")
    assert dask_out["coverage"]["reps"] == 40
    assert dask_out == pool_out


def test_tasks_run_on_the_cluster_workers_in_input_order(cluster):
    with Client(cluster) as client:
        client.wait_for_workers(2, timeout=60)
        worker_pids = set(client.run(os.getpid).values())
    assert len(worker_pids) == 2 and os.getpid() not in worker_pids
    with _runner.Mapper(scheduler=cluster.scheduler_address, progress=False) as mapper:
        assert mapper.backend == f"dask ({cluster.scheduler_address})"
        pids = mapper(operator.call, [os.getpid] * 8)
        assert mapper([1.0, 4.0, 9.0, 16.0].__getitem__, range(4)) == [1.0, 4.0, 9.0, 16.0]
    assert set(pids) <= worker_pids
    assert mapper._client is None  # closed on exit; the cluster keeps running
