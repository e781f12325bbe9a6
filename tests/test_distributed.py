"""Sweeps on Dask distributed: a real local cluster on loopback, results equal to in-process,
a killed worker's chunk retried, a remote scheduler by address."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from dualarm.config import enable_compilation_cache
from dualarm.errors import ScenarioError
from dualarm.sweep import run_sweep

distributed = pytest.importorskip("dask.distributed")

CHEAP = ["solver.dt=1e-3", "solver.t_max=3.0"]
VARY = ["field.k=4:8:3", "field.eps_nh=0.01,0.05"]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return str(enable_compilation_cache(tmp_path_factory.mktemp("jax-cache")))


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        yield c


@pytest.fixture(scope="module")
def in_process(cache_dir):
    return run_sweep("fig4_first", VARY, overrides=CHEAP, chunk_size=2, cache_dir=cache_dir)


def _same(a, b):
    for name in ("final", "t_final", "steps", "min_clearance", "status"):
        np.testing.assert_array_equal(a.data[name].values, b.data[name].values, err_msg=name)


def test_local_cluster_equals_in_process(cluster, in_process, cache_dir):
    with distributed.Client(cluster) as client:
        on_dask = run_sweep(
            "fig4_first", VARY, overrides=CHEAP, chunk_size=2, client=client, cache_dir=cache_dir
        )
    assert on_dask.data.attrs["executor"] == "dask" and on_dask.data.attrs["chunks"] == 3
    _same(on_dask, in_process)


def test_scheduler_address(cluster, in_process, cache_dir):
    on_dask = run_sweep(
        "fig4_first",
        VARY,
        overrides=CHEAP,
        chunk_size=2,
        scheduler=cluster.scheduler_address,
        cache_dir=cache_dir,
    )
    _same(on_dask, in_process)


def test_a_killed_workers_chunk_is_retried(cluster, in_process, cache_dir):
    with distributed.Client(cluster) as client:
        client.wait_for_workers(2)
        pids = client.run(os.getpid)
        killed: list[str] = []

        def kill_first_busy_worker():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not killed:
                for address, tasks in client.processing().items():
                    if tasks and address in pids:
                        os.kill(pids[address], signal.SIGKILL)
                        killed.append(address)
                        return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_first_busy_worker)
        killer.start()
        retried = run_sweep(
            "fig4_first", VARY, overrides=CHEAP, chunk_size=1, client=client, cache_dir=cache_dir
        )
        killer.join()
    assert killed, "no worker was busy to be killed"
    single = run_sweep("fig4_first", VARY, overrides=CHEAP, chunk_size=1, cache_dir=cache_dir)
    _same(retried, single)
    # another chunk size is another vector width; with dualarm's reproducible instruction set
    # (no fused multiply-adds, dualarm.configure) every lane rounds the same at every width
    np.testing.assert_allclose(
        retried.data["final"].values, in_process.data["final"].values, rtol=0, atol=0
    )


@pytest.mark.slow  # 5 s of a connection timeout; the default suite's 5 minutes
def test_unreachable_scheduler_names_the_option():
    with pytest.raises(ScenarioError) as err:
        run_sweep("fig4_first", ["field.k=4,6"], overrides=CHEAP, scheduler="tcp://127.0.0.1:9")
    assert err.value.field == "--scheduler"
