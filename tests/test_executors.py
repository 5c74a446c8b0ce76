"""Executors: the map_unordered contract, and bit-for-bit identical studies on serial, local and Dask."""

import math
import operator
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from fosmc.config import apply_overrides, parse_scenario
from fosmc.experiments.engine.executors import (
    WORKER_ENV,
    DaskExecutor,
    ExecutorError,
    LocalExecutor,
    SerialExecutor,
    ThreadExecutor,
    make_executor,
)
from fosmc.experiments.engine.study import Study, StudyInterrupted, run_study

BASE = {
    "name": "executor-test",
    "seed": 8,
    "controllers": ["proposed", "ntsmc"],
    "time": {"final": 0.4},
    "mismatch": {"mass": 0.2, "inertia": 0.2},
    "friction": {"viscous_v": 1.0, "coulomb_omega": 0.1},
    "actuator": {"torque_limit": 10.0},
    "disturbance": {"terms": [
        {"kind": "sinusoid", "amplitude": [1.0, 1.0, 0.5], "frequency": [0.5, 0.5, 0.5], "phase": [0.0, 1.57, 0.0]},
        {"kind": "noise", "std": [0.3, 0.3, 0.15], "cutoff": 5.0},
    ]},
    "uncertainty": {"mass": [-0.2, 0.3], "viscous_v": [0.0, 2.0], "disturbance_scale": [0.5, 1.5],
                    "disturbance_phase": [0.0, 6.283185307179586], "initial_error_y": [0.0, 0.4],
                    "noise_chi_theta": [0.0, 0.002]},
}
STUDY = Study(kind="montecarlo", scenario=parse_scenario(BASE), runs=10, seed=21)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    folder = tmp_path_factory.mktemp("serial") / "out"
    result = run_study(STUDY, folder, SerialExecutor(), chunk_size=1, plot=False)
    return result.table, (folder / "runs.csv").read_bytes()


# ---------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("make", [SerialExecutor, lambda: LocalExecutor(2), lambda: ThreadExecutor(2)],
                         ids=["serial", "local", "threads"])
def test_map_unordered_yields_every_index_once_and_propagates_errors(make):
    items = [4.0, 9.0, 16.0, 25.0, 36.0]
    with make() as ex:
        got = dict(ex.map_unordered(math.sqrt, items))
        assert got == {0: 2.0, 1: 3.0, 2: 4.0, 3: 5.0, 4: 6.0}
        with pytest.raises(ValueError, match="math domain error"):
            list(ex.map_unordered(math.sqrt, [1.0, -1.0, 4.0]))


def test_local_workers_run_single_threaded_blas_and_the_driver_environment_is_restored():
    before = {k: os.environ.get(k) for k in WORKER_ENV}
    with LocalExecutor(2) as ex:
        got = [v for _, v in ex.map_unordered(os.getenv, list(WORKER_ENV))]
    assert got == ["1", "1", "1"]
    assert {k: os.environ.get(k) for k in WORKER_ENV} == before


def test_bad_executor_options():
    with pytest.raises(ValueError, match="`executor` must be one of serial, local, threads, dask, got 'mpi'"):
        make_executor("mpi")
    with pytest.raises(ValueError, match="`workers` must be an integer >= 1, got 0"):
        LocalExecutor(0)
    with pytest.raises(ValueError, match="`scheduler` must be an address such as tcp://HOST:PORT"):
        DaskExecutor(scheduler="localhost")
    with pytest.raises(ValueError, match="give either `scheduler`"):
        DaskExecutor(scheduler="tcp://127.0.0.1:1", workers=2)
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:1"):
        with DaskExecutor(scheduler="tcp://127.0.0.1:1", timeout=1.0):
            pass


# ---------------------------------------------------------------------------- invariance
@pytest.mark.parametrize("workers, chunk_size", [(1, 4), (2, 3)])
def test_local_processes_give_the_serial_table_bit_for_bit(serial, tmp_path, workers, chunk_size):
    table, data = serial
    result = run_study(STUDY, tmp_path / "out", LocalExecutor(workers), chunk_size=chunk_size, plot=False)
    pd.testing.assert_frame_equal(result.table, table, check_exact=True)
    assert (tmp_path / "out" / "runs.csv").read_bytes() == data


@pytest.mark.parametrize("workers, chunk_size", [(2, 3), (3, 1)])
def test_threads_give_the_serial_table_bit_for_bit(serial, tmp_path, workers, chunk_size):
    table, data = serial
    result = run_study(STUDY, tmp_path / "out", make_executor("threads", workers=workers), chunk_size=chunk_size,
                       plot=False)
    pd.testing.assert_frame_equal(result.table, table, check_exact=True)
    assert (tmp_path / "out" / "runs.csv").read_bytes() == data


def test_dask_local_cluster_gives_the_serial_table_bit_for_bit(serial, tmp_path):
    table, data = serial
    result = run_study(STUDY, tmp_path / "out", DaskExecutor(workers=2), chunk_size=3, plot=False)
    pd.testing.assert_frame_equal(result.table, table, check_exact=True)
    assert (tmp_path / "out" / "runs.csv").read_bytes() == data


def test_dask_scheduler_address_and_resume_across_executors(serial, tmp_path):
    """Start on local processes, get interrupted, finish on a Dask cluster reached by its address."""
    import logging

    from distributed import LocalCluster

    table, data = serial
    folder = tmp_path / "out"

    def interrupt(n, job, output):
        if n == 1:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted):
        run_study(STUDY, folder, LocalExecutor(2), chunk_size=5, plot=False, on_chunk=interrupt)
    saved = len(list((folder / "chunks").glob("*.csv")))
    assert saved >= 1 and not (folder / "runs.csv").exists()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1",
                      silence_logs=logging.ERROR) as cluster:
        ex = DaskExecutor(scheduler=cluster.scheduler_address)
        result = run_study(STUDY, folder, ex, chunk_size=2, plot=False)
    assert result.resumed and result.runs_skipped == 5 * saved
    assert (folder / "runs.csv").read_bytes() == data
    pd.testing.assert_frame_equal(result.table, table, check_exact=True)


def test_ctrl_c_on_the_command_line_leaves_a_consistent_folder_that_resumes(serial, tmp_path):
    """A real SIGINT to `fosmc montecarlo`: exit 130, whole chunk files only, then resume to the same table."""
    table, data = serial
    scn = tmp_path / "scn.toml"
    scn.write_text(STUDY.scenario.to_toml())
    folder = tmp_path / "out"
    cmd = [sys.executable, "-m", "fosmc", "montecarlo", str(scn), "--runs", "10", "--seed", "21",
           "--out", str(folder), "--executor", "serial", "--chunk-size", "1", "--no-plot"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list((folder / "chunks").glob("*.csv")):
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in " ".join(err.split())
    chunks = list((folder / "chunks").glob("*.csv"))
    assert 1 <= len(chunks) < 20 and not list((folder / "chunks").glob(".*"))
    assert not (folder / "runs.csv").exists()
    result = run_study(STUDY, folder, SerialExecutor(), chunk_size=7, plot=False)
    assert result.resumed and result.runs_skipped == len(chunks)
    assert (folder / "runs.csv").read_bytes() == data


def test_interrupted_dask_executor_does_not_wait_for_running_tasks():
    """Ctrl-C inside `with DaskExecutor(...)`: pending tasks cancelled, the LocalCluster's workers stopped at once
    (a graceful close would wait about 4 s for the running 60 s task before killing its worker)."""
    ex = DaskExecutor(workers=1)
    with pytest.raises(KeyboardInterrupt):
        with ex:
            outputs = ex.map_unordered(time.sleep, [0, 60, 60, 60], keys=["a", "b", "c", "d"])
            assert next(outputs) == (0, None)
            client, cluster = ex._client, ex._cluster
            deadline = time.monotonic() + 30
            while not any(client.processing().values()) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert any(client.processing().values())
            start = time.monotonic()
            raise KeyboardInterrupt
    assert time.monotonic() - start < 3.0
    assert client.status == "closed" and cluster.status.name == "closed"


def test_operator_functions_round_trip_through_dask():
    with DaskExecutor(workers=1) as ex:
        assert ex.workers == 1
        assert sorted(ex.map_unordered(operator.neg, [1, 2, 3], keys=["a", "b", "c"])) == [(0, -1), (1, -2), (2, -3)]
        with pytest.raises(ValueError, match="one unique key per item"):
            list(ex.map_unordered(operator.neg, [1, 2], keys=["a", "a"]))


# ---------------------------------------------------------------------------- signals (issue 16 §4)
# A real `fosmc montecarlo` with local worker processes, in its own session (as a terminal runs it).
def _children(pid):
    """Pids of the live processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _busy_study(tmp_path):
    scn = tmp_path / "scn.toml"
    scn.write_text(apply_overrides(STUDY.scenario, {"time.final": 2.0}).to_toml())
    folder = tmp_path / "out"
    cmd = [sys.executable, "-m", "fosmc", "montecarlo", str(scn), "--runs", "60", "--out", str(folder),
           "--executor", "local", "-j", "2", "--chunk-size", "2", "--no-plot"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    return proc, folder


def _wait_for(test, seconds=90.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if test():
            return True
        time.sleep(0.05)
    return False


def _finish(proc, workers):
    try:
        proc.wait(timeout=90)
        gone = _wait_for(lambda: not any(_alive(w) for w in workers), 10)
    finally:
        if proc.poll() is None:
            proc.kill()
        for w in workers:  # never left behind, whatever the outcome (they would hold the pipes open)
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        _, err = proc.communicate(timeout=30)
    assert gone, "worker processes outlived the command"
    return err


def _interrupt_lines(err):
    return [line for line in err.splitlines() if "interrupt" in line.lower()]


def test_an_interrupt_wakes_every_thread_waiting_on_the_shared_pool():
    """Two studies share one pool from two threads (the report's regime maps and claims do); Ctrl-C
    closes it: both threads end. CPython's shutdown(cancel_futures=True) cancels pending futures
    without waking their waiters, which left one thread waiting forever and the process hung at exit."""
    import threading

    ex = LocalExecutor(2)
    ex.__enter__()
    outcome = {}

    def consume(name):
        try:
            for _ in ex.map_unordered(time.sleep, [30.0] * 6):
                pass
        except BaseException as exc:  # noqa: BLE001 - what ended it is the test's subject
            outcome[name] = type(exc).__name__

    threads = [threading.Thread(target=consume, args=(name,), daemon=True) for name in ("a", "b")]
    for t in threads:
        t.start()
    time.sleep(2.0)  # both have submitted; two tasks run on the workers, ten wait
    ex.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)
    for t in threads:
        t.join(10.0)
    assert not any(t.is_alive() for t in threads), f"a thread still waits on the closed pool ({outcome})"
    assert set(outcome) == {"a", "b"}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("when", ["while importing", "while the workers start", "while chunks run"])
def test_ctrl_c_ends_every_process_and_prints_one_line(tmp_path, when):
    proc, folder = _busy_study(tmp_path)
    workers = []
    if when == "while importing":
        time.sleep(0.2)
    elif when == "while the workers start":
        assert _wait_for(lambda: len(_children(proc.pid)) >= 1)
    else:
        assert _wait_for(lambda: list((folder / "chunks").glob("*.csv")))
    workers = _children(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
    err = _finish(proc, workers)
    # 130, or ended by SIGINT itself (Python does so after an interrupt inside some imports): a shell shows 130 for both
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len(_interrupt_lines(err)) == 1, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_stops_the_workers_and_leaks_no_semaphore(tmp_path):
    proc, folder = _busy_study(tmp_path)
    assert _wait_for(lambda: list((folder / "chunks").glob("*.csv")))
    workers = _children(proc.pid)
    proc.terminate()  # SIGTERM to the driver only, as `kill PID` or a batch system sends it
    err = _finish(proc, workers)
    assert proc.returncode == 130, err
    assert "leaked" not in err and "Traceback" not in err, err
    assert len(_interrupt_lines(err)) == 1 and "runs are saved" in err, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_driver_is_killed(tmp_path):
    proc, folder = _busy_study(tmp_path)
    assert _wait_for(lambda: list((folder / "chunks").glob("*.csv")))
    workers = [w for w in _children(proc.pid) if _alive(w)]
    assert workers
    proc.kill()  # SIGKILL: the driver cannot clean up; each worker notices its parent is gone
    proc.wait(timeout=30)
    try:
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 10), "orphaned workers still run"
    finally:
        for w in workers:  # a failed check must not leave them behind (they hold the pipes open)
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        proc.communicate()
