"""Sweeps on a Dask cluster (herding_research.executor): the same rows as in one process, every row
once when a worker dies mid-sweep or the sweep is interrupted and resumed, and workers that run the
core without ROS. Every cluster here listens on loopback only and is closed by the test."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from herding_core.starts import Ranges
from herding_research import sweep as sw
from herding_research.executor import Dask, ExecutorError, InProcess, open_executor, worker_modules

# 3 v 3 approach 1 in robust mode, 4 s a run: a quarter of a second each, some of them breached
RANGES = Ranges(n_dogs=3, n_sheep=3, duration=4.0, mode="robust", max_speed=0.8, sheep_max_speed=0.4)
STARTS = 12
TIMING = ("wall_time", "solve_time_median_us")  # what differs between two runs of one start


def _rows(out: Path) -> list[dict]:
    with (out / "runs.csv").open() as fh:
        return list(csv.DictReader(fh))


def _by_start(rows: list[dict]) -> dict[tuple[int, str], dict]:
    """The rows by start, their timings dropped; a start twice is an error."""
    out: dict[tuple[int, str], dict] = {}
    for r in rows:
        key = (int(r["seed"]), r["controller"])
        assert key not in out, f"start {key} has two rows"
        out[key] = {k: v for k, v in r.items() if k not in TIMING}
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The 12 starts run one after the other in this process (--jobs 1)."""
    out = tmp_path_factory.mktemp("jobs1")
    sw.sweep(RANGES, ["one_to_one"], STARTS, 0, out, InProcess(), progress=False)
    rows = _by_start(_rows(out))
    assert len(rows) == STARTS and all(r["status"] == "ok" for r in rows.values())
    assert 0 < sum(r["breached"] == "True" for r in rows.values()) < STARTS  # rows that tell starts apart
    return rows


def test_a_local_cluster_gives_the_rows_of_one_process(reference, tmp_path):
    with Dask(workers=2) as ex:
        sw.sweep(RANGES, ["one_to_one"], STARTS, 0, tmp_path, ex, progress=False)
        imported = ex.client().run(worker_modules)
        assert ex.dashboard and ex.dashboard.startswith("http://127.0.0.1:")
    assert _by_start(_rows(tmp_path)) == reference
    assert len(imported) == 2
    for worker, modules in imported.items():  # the workers run the core and the simulator, not ROS
        assert not any(modules.values()), f"worker {worker} imported {modules}"


def test_a_worker_killed_mid_sweep_has_its_runs_run_again(reference, tmp_path):
    """SIGKILL to one of the two workers once two rows are written: its nanny starts it again, the
    scheduler runs its run elsewhere, and every start has exactly one row, the one of one process."""
    killed: list[int] = []
    with Dask(workers=2) as ex:
        pids = list(ex.client().run(os.getpid).values())
        rows_path = tmp_path / "runs.csv"

        def kill_one() -> None:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                if rows_path.exists() and len(rows_path.read_text().splitlines()) >= 3:  # header + 2 rows
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                    return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_one, daemon=True)
        killer.start()
        sw.sweep(RANGES, ["one_to_one"], STARTS, 0, tmp_path, ex, progress=False)
        killer.join(5)
        alive = list(ex.client().run(os.getpid).values())
    assert killed == [pids[0]] and pids[0] not in alive, "the worker was killed while the sweep ran"
    assert _by_start(_rows(tmp_path)) == reference


def _herd(*args: str) -> list[str]:
    return [sys.executable, "-m", "herding_sim.cli", *args]


def test_an_interrupted_sweep_resumes_with_every_row_once(reference, tmp_path):
    """Ctrl-C (SIGINT to the sweep's process group, workers and all) after three rows: the sweep says
    it was interrupted, exits 130, and keeps the rows it wrote; the same command again runs only the
    rest. Every start ends with one row, the one of one process."""
    argv = _herd(
        "sweep",
        "--out",
        str(tmp_path),
        "--runs",
        str(STARTS),
        "--controllers",
        "one_to_one",
        "--jobs",
        "2",
        "--n-dogs",
        "3",
        "--n-sheep",
        "3",
        "--duration",
        "4",
        "--mode",
        "robust",
        "--max-speed",
        "0.8",
        "--sheep-max-speed",
        "0.4",
    )
    env = {k: v for k, v in os.environ.items() if k != "HERDING_SCHEDULER"}
    proc = subprocess.Popen(argv, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        rows_path = tmp_path / "runs.csv"
        deadline = time.monotonic() + 90
        while not (rows_path.exists() and len(rows_path.read_text().splitlines()) >= 4):
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep wrote no rows"
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "run again to resume" in err
    first = _by_start(_rows(tmp_path))
    assert 3 <= len(first) < STARTS
    assert all(reference[k] == v for k, v in first.items())
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert f"{len(first)} runs done earlier" in done.stderr
    assert _by_start(_rows(tmp_path)) == reference


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_scheduler_of_its_own_gives_the_same_rows(reference, tmp_path):
    """`herd sweep --scheduler tcp://...`: a scheduler and a worker started apart (as on a lab's
    machines, here on loopback) give the rows of one process."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--dashboard-address", "127.0.0.1:0"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )
    ]  # fmt: skip
    try:
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
            )
        )  # fmt: skip
        out = tmp_path / "remote"
        argv = _herd("sweep", "--out", str(out), "--runs", "6", "--controllers", "one_to_one", "--scheduler", address)
        argv += ["--n-dogs", "3", "--n-sheep", "3", "--duration", "4", "--mode", "robust"]
        argv += ["--max-speed", "0.8", "--sheep-max-speed", "0.4"]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert f"Dask scheduler {address}" in done.stderr
        assert _by_start(_rows(out)) == {k: v for k, v in reference.items() if k[0] < 6}
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_no_scheduler_there_is_an_error_that_names_it(monkeypatch):
    from herding_research import executor

    monkeypatch.setattr(executor, "CONNECT_TIMEOUT", 2.0)
    port = _free_port()  # nothing listens on it
    with pytest.raises(ExecutorError, match=f"tcp://127.0.0.1:{port}: cannot connect"):
        with Dask(address=f"tcp://127.0.0.1:{port}") as ex:
            ex.client()


def test_the_backend_follows_jobs_and_the_scheduler(monkeypatch):
    monkeypatch.delenv("HERDING_SCHEDULER", raising=False)
    assert isinstance(open_executor(1), InProcess)
    assert open_executor(2).name == "local Dask cluster of 2 workers"
    monkeypatch.setenv("HERDING_SCHEDULER", "tcp://127.0.0.1:1")
    assert open_executor(1).name == "Dask scheduler tcp://127.0.0.1:1"
    with pytest.raises(ValueError, match="--jobs 0"):
        monkeypatch.delenv("HERDING_SCHEDULER")
        open_executor(0)


def test_a_task_on_a_worker_of_another_version_is_refused_by_name(monkeypatch):
    """A worker that joins after the cluster was checked (an autoscaling deployment's) and runs other
    sources gives no row of its own: its task raises, naming the worker, and becomes a failed row."""
    from herding_research import executor

    class Worker:
        address = "tcp://10.0.0.7:40001"

    monkeypatch.setattr("distributed.get_worker", lambda: Worker())
    here = executor.code_fingerprint()
    assert executor.run_checked(lambda job: job * 2, here, 21) == 42
    with pytest.raises(ExecutorError, match=r"worker tcp://10\.0\.0\.7:40001 runs another version of herding_core"):
        executor.run_checked(lambda job: job * 2, "0" * 16, 21)
