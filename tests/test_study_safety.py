"""Studies that cannot be damaged silently: chunk checksums, a damaged manifest, one writer, honest failures."""

import json
import math
import os
import socket
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from fosmc.config import apply_overrides, parse_scenario
from fosmc.experiments.engine.executors import SerialExecutor
from fosmc.experiments.engine.store import LOCK, StudyFolderError, StudyLocked, StudyStore
from fosmc.experiments.engine.study import ChunkError, ChunkJob, Study, plan_study, run_chunk, run_study
from fosmc.experiments.engine.summary import statistics
from fosmc.experiments.engine.sweep import parse_grid
from fosmc.simulation import simulate

BASE = parse_scenario({"name": "safety", "time": {"final": 0.05}, "controllers": ["ntsmc"],
                       "uncertainty": {"mass": [-0.2, 0.2], "initial_error_theta": [0.1, 0.3]}})


def study(runs=6):
    return Study(kind="montecarlo", scenario=BASE, runs=runs)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ref") / "out"
    result = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    return result, (folder / "runs.csv").read_bytes()


def _fresh(tmp_path):
    folder = tmp_path / "out"
    run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    return folder, sorted((folder / "chunks").glob("*.csv"))


# ---------------------------------------------------------------------------- checksums
def test_manifest_records_a_checksum_per_chunk(reference, tmp_path):
    import hashlib

    folder, files = _fresh(tmp_path)
    recorded = json.loads((folder / "study.json").read_text())["chunks"]
    assert set(recorded) == {p.stem for p in files} and len(files) == 3
    for path in files:
        assert recorded[path.stem]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert recorded[path.stem]["rows"] == 2


@pytest.mark.parametrize("damage", ["cut mid-row", "flipped digit"])
def test_a_damaged_chunk_is_recomputed_and_said(reference, tmp_path, damage):
    _, data = reference
    folder, files = _fresh(tmp_path)
    text = files[1].read_bytes()
    if damage == "cut mid-row":
        files[1].write_bytes(text[: len(text) - 40])
    else:
        i = text.index(b"0.0", text.index(b"\n") + 1) + 3  # a digit of a metric in the first data row
        files[1].write_bytes(text[:i] + (b"1" if text[i:i + 1] != b"1" else b"2") + text[i + 1:])
    notes = []
    again = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False, on_note=notes.append)
    assert again.chunks_run == 1 and again.runs_skipped == 4
    assert any(f"{files[1].name} is damaged" in n and "computed again" in n for n in notes), notes
    assert (folder / "runs.csv").read_bytes() == data
    assert (folder / "chunks" / (files[1].name + ".damaged")).read_bytes() != text  # kept for inspection
    assert again.notes == notes


def test_a_stray_csv_is_ignored_not_merged(reference, tmp_path):
    _, data = reference
    folder, files = _fresh(tmp_path)
    rows = files[0].read_text().replace(",True,", ",False,")
    (folder / "chunks" / "zz-from-elsewhere.csv").write_text(rows)  # would win the dedup if merged? it sorts last
    (folder / "chunks" / "aa-from-elsewhere.csv").write_text(rows)  # ... this one sorts first and would
    notes = []
    again = run_study(study(), folder, SerialExecutor(), plot=False, on_note=notes.append)
    assert again.chunks_run == 0
    assert sum("does not record it" in n and "not merged" in n for n in notes) == 2, notes
    assert (folder / "runs.csv").read_bytes() == data
    assert (folder / "chunks" / "aa-from-elsewhere.csv").exists()  # ignored, not deleted


def test_a_chunk_is_recorded_before_its_file_and_a_missing_one_recomputed(reference, tmp_path, monkeypatch):
    """Stopped between the manifest and the chunk file: the entry without a file is dropped, the runs redone."""
    import fosmc.result as store_module  # every write of a study goes through fosmc.outdir.Ledger to here

    _, data = reference
    folder = tmp_path / "out"
    real = store_module.atomic_write_bytes
    written = []

    def stop_at_the_second_chunk(path, payload):
        if path.suffix == ".csv" and path.parent.name == "chunks":
            recorded = json.loads((folder / "study.json").read_text())["chunks"]
            assert path.stem in recorded  # the checksum is already in the manifest
            if written:
                raise KeyboardInterrupt
            written.append(path)
        real(path, payload)

    monkeypatch.setattr(store_module, "atomic_write_bytes", stop_at_the_second_chunk)
    with pytest.raises(Exception, match="interrupted: 2 of 6 runs are saved"):
        run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    monkeypatch.setattr(store_module, "atomic_write_bytes", real)
    assert len(json.loads((folder / "study.json").read_text())["chunks"]) == 2
    assert len(list((folder / "chunks").glob("*.csv"))) == 1
    notes = []
    again = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False, on_note=notes.append)
    assert again.runs_skipped == 2 and any(".csv is missing" in n for n in notes), notes
    assert (folder / "runs.csv").read_bytes() == data


def test_a_hand_edited_manifest_is_neither_trusted_nor_overwritten(reference, tmp_path):
    """study.json with a chunk's entry deleted by hand: its checksum is no longer the one fosmc wrote."""
    import hashlib

    _, data = reference
    folder, files = _fresh(tmp_path)
    manifest = json.loads((folder / "study.json").read_text())
    del manifest["chunks"][files[2].stem]
    edited = json.dumps(manifest).encode()
    (folder / "study.json").write_bytes(edited)
    with pytest.raises(StudyFolderError, match=r"study.json changed since fosmc wrote it .*--force to set it aside"):
        run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    assert hashlib.sha256((folder / "study.json").read_bytes()).digest() == hashlib.sha256(edited).digest()
    notes = []
    again = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False, force=True, on_note=notes.append)
    assert again.chunks_run == 3 and any("aside as study.json.damaged" in n for n in notes), notes
    assert (folder / "study.json.damaged").read_bytes() == edited  # kept, byte for byte
    assert (folder / "runs.csv").read_bytes() == data


@pytest.mark.parametrize("damage", [b"{\"format\": \"fosmc-st", b"\xff\xfe", b"[1, 2]", b"{}"])
def test_a_damaged_manifest_is_a_clear_error_with_the_way_out(reference, tmp_path, damage):
    _, data = reference
    folder, _ = _fresh(tmp_path)
    (folder / "study.json").write_bytes(damage)
    with pytest.raises(StudyFolderError, match=r"study.json is damaged .*--force to set it aside as study.json.damaged"):
        run_study(study(), folder, SerialExecutor(), plot=False)
    notes = []
    forced = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False, force=True, on_note=notes.append)
    assert not forced.resumed and forced.chunks_run == 3 and any("damaged study.json" in n for n in notes)
    assert (folder / "study.json.damaged").read_bytes() == damage  # --force set it aside: not a byte lost
    assert (folder / "runs.csv").read_bytes() == data


# ---------------------------------------------------------------------------- one writer
def test_a_second_writer_is_refused_and_a_dead_ones_lock_taken_over(reference, tmp_path):
    _, data = reference
    folder, _ = _fresh(tmp_path)
    lock = folder / LOCK
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock.write_text(json.dumps({"pid": sleeper.pid, "host": socket.gethostname(), "since": "now"}))
        with pytest.raises(StudyLocked, match=rf"being written by another fosmc process \(pid {sleeper.pid} on this host"):
            run_study(study(), folder, SerialExecutor(), plot=False)
    finally:
        sleeper.kill()
        sleeper.wait()
    notes = []
    again = run_study(study(), folder, SerialExecutor(), plot=False, on_note=notes.append)  # the holder is dead now
    assert any(f"took over the lock" in n and f"(pid {sleeper.pid}) is no longer running" in n for n in notes)
    assert not lock.exists() and (folder / "runs.csv").read_bytes() == data and again.chunks_run == 0
    lock.write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "since": "now"}))
    with pytest.raises(StudyLocked, match=r"process 1 on host elsewhere.example .* delete .*\.fosmc-lock"):
        run_study(study(), folder, SerialExecutor(), plot=False)
    # The lock is held while the study runs, and released after it.
    lock.unlink()
    seen = []
    run_study(study(runs=7), tmp_path / "other", SerialExecutor(), plot=False,
              on_chunk=lambda n, job, out: seen.append(json.loads((tmp_path / "other" / LOCK).read_text())["pid"]))
    assert seen and set(seen) == {os.getpid()} and not (tmp_path / "other" / LOCK).exists()


# ---------------------------------------------------------------------------- batch bugs, honest failures
def test_a_leakage_sweep_runs_in_one_batch_and_equals_runs_alone(tmp_path, monkeypatch):
    import fosmc.simulation as simulate_module

    base = apply_overrides(BASE, {"controllers": ["proposed"], "uncertainty": None})
    axis = parse_grid("controller.network.leakage=0,20,50", base)
    sizes = []
    real = simulate_module.simulate
    monkeypatch.setattr(simulate_module, "simulate",
                        lambda problem, ctrl, **kw: sizes.append(problem.batch_size) or real(problem, ctrl, **kw))
    result = run_study(Study(kind="sweep", scenario=base, grid=(axis,)), tmp_path / "out", SerialExecutor(),
                       chunk_size=3, plot=False)
    assert sizes == [3]  # one batched call, no run-by-run fallback
    monkeypatch.setattr(simulate_module, "simulate", real)
    for p, leakage in enumerate(axis.values):
        alone = simulate(apply_overrides(base, {"controller.network.leakage": leakage}), "proposed",
                         record=("error", "tau"))
        row = result.table.set_index("point").loc[p]
        from fosmc.metrics import summary

        assert row["l2_y"] == summary(alone)["l2_y"][0]
    assert len(set(result.table["l2_y"])) == 3  # the leakage matters: three different results


def test_a_failing_chunk_is_reported_not_retried_run_by_run(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import fosmc.simulation as simulate_module
    from fosmc.cli import app

    calls = []

    def broken(problem, ctrl, **kwargs):
        calls.append(problem.batch_size)
        raise ValueError("The truth value of an array with more than one element is ambiguous")

    monkeypatch.setattr(simulate_module, "simulate", broken)
    plan = plan_study(study(runs=3))
    job = ChunkJob("c1", "ntsmc", tuple((r.point, r.run) for r in plan.runs), tuple(r.scenario for r in plan.runs),
                   ("error", "tau"), False, ("run 0", "run 1", "run 2"))
    with pytest.raises(ChunkError, match=r"chunk c1 \(ntsmc, run 0, run 1, run 2\) failed: ValueError: The truth"):
        run_chunk(job)
    assert calls == [3]  # not retried one by one
    path = tmp_path / "s.toml"
    path.write_text(BASE.to_toml())
    res = CliRunner().invoke(app, ["montecarlo", str(path), "--runs", "3", "--executor", "serial", "--out",
                                   str(tmp_path / "m"), "--no-plot"])
    assert res.exit_code == 1 and "failed: ValueError: The truth value" in res.output and "Traceback" not in res.output


def test_messages_name_the_study_run_not_the_batch_index(tmp_path):
    """Runs 2 and 4 start in the singular band; each message names its own study run."""
    scn = apply_overrides(BASE, {"uncertainty": None})
    bad = apply_overrides(scn, {"initial.error": [0.0, 1.56]})
    job = ChunkJob("x", "ntsmc", ((0, 1), (0, 2), (0, 4)), (scn, bad, bad), ("error", "tau"), False,
                   ("run 1", "run 2", "run 4"))
    out = run_chunk(job)
    assert out.success == [True, False, False]
    assert "of run 2 is in the singular band" in out.message[1] and "of run 4 is in the" in out.message[2]
    grid = parse_grid("initial.error.1=0.2,1.56", scn)
    result = run_study(Study(kind="sweep", scenario=scn, grid=(grid,)), tmp_path / "out", SerialExecutor(),
                       chunk_size=2, plot=False)
    assert "of run 0 of grid point 1 is in the singular band" in result.table["message"][1]


def test_never_settled_is_counted_apart_not_averaged():
    plan = plan_study(study(runs=4))
    table = pd.DataFrame({"controller": ["ntsmc"] * 4, "run": range(4), "seed": range(4),
                          "settling_time_y": [1.0, 3.0, math.inf, math.inf], "success": [True] * 4, "message": [""] * 4})
    row = statistics(table, plan).iloc[0]
    assert row["never"] == 2 and row["mean"] == 2.0 and row["worst"] == 3.0 and row["median"] == 2.0
    table["settling_time_y"] = math.inf
    row = statistics(table, plan).iloc[0]
    assert row["never"] == 4 and np.isnan(row["mean"])


def test_too_many_worker_processes_are_refused_before_any_starts(tmp_path, monkeypatch):
    import fosmc.memory
    from fosmc.experiments.engine.executors import LocalExecutor
    from fosmc.memory import WORKER_BYTES, MemoryRefused

    monkeypatch.setattr(fosmc.memory, "available_bytes", lambda: 10 * WORKER_BYTES)
    with pytest.raises(MemoryRefused, match=r"50 chunk\(s\) of 1 runs .* with 50 worker processes\).*fewer --workers"):
        run_study(study(runs=50), tmp_path / "out", LocalExecutor(workers=1000), chunk_size=1, plot=False)
    assert not list((tmp_path / "out" / "chunks").glob("*.csv")) if (tmp_path / "out" / "chunks").exists() else True


# ---------------------------------------------------------------------------- odd shapes (issue 16 §4)
def _cli(folder, *extra):
    from typer.testing import CliRunner

    from fosmc.cli import app

    scn = folder.parent / "safety.toml"
    scn.write_text(BASE.to_toml())
    return CliRunner().invoke(app, ["montecarlo", str(scn), "--runs", "6", "--chunk-size", "2", "--executor", "serial",
                                    "--no-plot", "--out", str(folder), *extra])


def _odd(folder, files, shape):
    if shape == "a chunk file replaced by a folder":
        files[1].unlink()
        files[1].mkdir()
        (files[1] / "inside.txt").write_text("mine")
        return files[1]
    if shape == "chunks/ replaced by a file":
        import shutil

        shutil.rmtree(folder / "chunks")
        (folder / "chunks").write_text("mine")
        return folder / "chunks"
    if shape == "study.json replaced by a folder":
        (folder / "study.json").unlink()
        (folder / "study.json").mkdir()
        return folder / "study.json"
    manifest = json.loads((folder / "study.json").read_text())  # chunk entries as strings
    manifest["chunks"] = {k: v["sha256"] for k, v in manifest["chunks"].items()}
    (folder / "study.json").write_text(json.dumps(manifest))
    return folder / "study.json"


@pytest.mark.parametrize("shape", ["a chunk file replaced by a folder", "chunks/ replaced by a file",
                                   "study.json replaced by a folder", "chunk entries as strings"])
def test_a_study_folder_in_an_odd_shape_is_a_clean_error_naming_the_path(reference, tmp_path, shape):
    folder, files = _fresh(tmp_path)
    path = _odd(folder, files, shape)
    with pytest.raises(StudyFolderError, match=str(path)):
        run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False)
    for extra in ((), ("--force",)):
        res = _cli(folder, *extra)
        if shape == "chunk entries as strings" and extra:  # --force sets the damaged manifest aside and starts afresh
            assert res.exit_code == 0 and (folder / "study.json.damaged").exists(), res.output
            continue
        assert res.exit_code == 2 and str(path) in " ".join(res.output.split()), res.output
        assert "Traceback" not in res.output
    assert path.exists()  # fosmc did not make it and removed nothing of it


def test_a_deleted_manifest_is_rebuilt_from_the_marker_and_never_discards_chunks_silently(reference, tmp_path):
    _, data = reference
    folder, files = _fresh(tmp_path)
    (folder / "study.json").unlink()
    notes = []
    again = run_study(study(), folder, SerialExecutor(), chunk_size=2, plot=False, on_note=notes.append)
    assert again.chunks_run == 0 and any("study.json was missing: rebuilt" in n for n in notes), notes
    assert (folder / "runs.csv").read_bytes() == data
    (folder / "study.json").unlink()  # now another study asks for the folder: its chunks are not this one's
    other = Study(kind="montecarlo", scenario=BASE, runs=6, seed=99)
    with pytest.raises(StudyFolderError, match=r"study.json is missing, but .*chunks holds 3 finished chunk\(s\).*--force"):
        run_study(other, folder, SerialExecutor(), chunk_size=2, plot=False)
    assert sorted((folder / "chunks").glob("*.csv")) == files  # nothing discarded
    notes = []
    forced = run_study(other, folder, SerialExecutor(), chunk_size=2, plot=False, force=True, on_note=notes.append)
    assert forced.chunks_run == 3 and any("discarded 3 finished chunk(s)" in n for n in notes), notes
