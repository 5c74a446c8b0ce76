"""The results folder of a study: manifest, one file per finished chunk, the assembled table.

Layout of ``OUT/``::

    study.json            manifest, written first: command, study spec (base scenario,
                          controllers, runs, seed, grid, ...), its hash, fosmc version
    chunks/<id>.csv       one file per finished chunk: one row per (run, controller)
    series/<id>.npz       the chunk's time series (``--save-series`` only)
    runs.csv              every row, sorted by (controller, point, run) — written when all
                          chunks are done
    runs.parquet          the same table as Parquet (pyarrow), typed columns
    summary.md            per controller (and grid point): mean, median, p95, worst, failures
    summary.csv           the same statistics as a long table
    figures/*.png         L² distributions, ECDFs, sweep line plots or heatmaps

**Nothing lost, nothing twice.** Every file is written through a temporary file and a rename
(:func:`fosmc.result.atomic_write_bytes`), so the folder only ever holds whole files. A chunk
is finished exactly when its ``chunks/<id>.csv`` exists (its series file, if any, is written
before it). Chunk ids are deterministic — a hash of the study spec, the controller and the
run keys — so a chunk computed twice (a Dask retry, a resumed run) overwrites its own file.
Assembly drops duplicate (controller, point, run) rows all the same, keeping the first in
file-name order, and sorts, so the table never depends on the order chunks finished in.

**Checksums.** Just before a chunk file is written its sha256 (and its series file's) is
recorded in the manifest's ``chunks`` table (the manifest is rewritten atomically), so every
chunk file that exists is recorded. On resume every
chunk file is verified against it before anything is read: a chunk whose bytes differ (cut
mid-row, a flipped digit) is *damaged* — renamed ``<id>.csv.damaged`` and its runs computed
again; a ``.csv`` the manifest does not list (a stray file, a copy) is ignored, not merged, and
its runs computed again; a recorded chunk whose file is missing is computed again.
Each of these is said in a note (:attr:`StudyStore.notes`). A ``study.json`` that cannot be
read is a :class:`StudyFolderError` naming the way out (``--force``).

**Resume.** Opening a folder whose manifest has the same spec hash resumes it: finished
runs are read back and skipped. A different spec refuses with the fields that differ,
unless ``force``, which deletes this module's files (and nothing else) and starts afresh.
The folder itself must be new or fosmc's own (:func:`fosmc.outdir.claim`): a user's folder
is refused whatever ``force`` says. Leftover temporary files and series files without their
chunk file (an interrupt between the two writes) are removed on open.

**One writer.** :meth:`StudyStore.lock` takes the lock file ``.fosmc-lock`` (holder's pid,
host and process start time); a second process writing the same folder is refused with the
holder named. A lock whose holder is gone (same host, pid dead or reused) is taken over, and
said so; a lock from another host is never guessed stale.

**Exact floats.** Tables are CSV with every float written by ``repr`` (the shortest string
that reads back to the same double) and read back with round-trip parsing, so the table
loaded from disk is bit-for-bit the table computed, and the CSV bytes are a function of the
values alone.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import socket
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np
import pandas as pd

from fosmc.outdir import OutputFolderError, claim
from fosmc.result import atomic_write_bytes, atomic_write_text

__all__ = ["StudyFolderError", "StudyStore", "read_table", "table_bytes"]

MANIFEST = "study.json"
CHUNKS = "chunks"
SERIES = "series"
FIGURES = "figures"
OUTPUTS = ("runs.csv", "runs.parquet", "summary.md", "summary.csv")
LOCK = ".fosmc-lock"


class StudyFolderError(OutputFolderError):
    """The output folder holds something this study must not overwrite or mix with."""


class StudyLocked(StudyFolderError):
    """Another process is writing this study folder."""


def sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _process_start(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux), to tell a reused pid."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _alive(pid: int, start: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    if start is not None:
        now = _process_start(pid)
        if now is not None and now != start:
            return False  # the pid was reused by another process
    return True


def _float(value) -> str:
    return repr(float(value))


def table_bytes(table: pd.DataFrame) -> bytes:
    """``table`` as CSV bytes: floats by ``repr`` (exact), NaN as an empty field, ``\\n`` lines."""
    return table.to_csv(index=False, float_format=_float, lineterminator="\n").encode("utf-8")


def read_table(source) -> pd.DataFrame:
    """Read a table written by :func:`table_bytes` back to the same values, bit for bit."""
    kwargs = {}
    if int(pd.__version__.split(".")[0]) < 3:  # pandas 3 parses round-trip by default (and deprecates the flag)
        kwargs["float_precision"] = "round_trip"
    if isinstance(source, (bytes, bytearray)):
        source = io.BytesIO(source)
    return pd.read_csv(source, keep_default_na=False, na_values=[""], **kwargs)


def _differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, "<absent>"), new.get(key, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(_differences(a, b, f"{prefix}{key}."))
        elif a != b:
            shown = lambda v: (json.dumps(v) if len(json.dumps(v)) <= 60 else json.dumps(v)[:57] + "...")  # noqa: E731
            out.append(f"{prefix}{key}: {shown(a)} here, {shown(b)} now")
    return out


class StudyStore:
    """One study's output folder (see the module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    # ------------------------------------------------------------------ paths
    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST

    def chunk_path(self, chunk_id: str) -> Path:
        return self.root / CHUNKS / f"{chunk_id}.csv"

    def series_path(self, chunk_id: str) -> Path:
        return self.root / SERIES / f"{chunk_id}.npz"

    def chunk_files(self) -> list[Path]:
        folder = self.root / CHUNKS
        return sorted(folder.glob("*.csv")) if folder.is_dir() else []

    # ------------------------------------------------------------------ open
    def read_manifest(self) -> dict | None:
        """The manifest, or None if there is none; :class:`StudyFolderError` if it is damaged."""
        if not self.manifest_path.is_file():
            return None
        try:
            data = json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
            why = getattr(exc, "msg", None) or getattr(exc, "reason", None) or str(exc)
            raise StudyFolderError(
                f"{self.manifest_path} is damaged ({why}); the study there cannot be resumed safely. Rerun with "
                "--force to discard this study's files and start afresh, or choose another --out") from None
        if not isinstance(data, dict) or not isinstance(data.get("spec"), dict) or "spec_hash" not in data \
                or not isinstance(data.get("chunks", {}), dict):
            raise StudyFolderError(
                f"{self.manifest_path} is damaged (not a fosmc study manifest); rerun with --force to discard this "
                "study's files and start afresh, or choose another --out")
        return data

    def open(self, manifest: dict, force: bool = False) -> bool:
        """Start or resume the study ``manifest`` describes; True when resuming.

        Raises
        ------
        StudyFolderError
            If the folder holds another study (the message lists what differs) or a damaged
            manifest and ``force`` is False.
        OutputFolderError
            If the folder is not new and not fosmc's own (whatever ``force`` says).
        """
        claim(self.root, "study", force)
        self.notes: list[str] = getattr(self, "notes", [])
        try:
            old = self.read_manifest()
        except StudyFolderError:
            if not force:
                raise
            old = None
            self.notes.append(f"discarded the study in {self.root}: its {MANIFEST} was damaged (--force)")
        if old is not None and old.get("spec_hash") == manifest["spec_hash"]:
            self.manifest = {**manifest, "created": old.get("created", manifest.get("created")),
                             "chunks": dict(old.get("chunks", {}))}
            if "chunks" not in old:  # written before checksums were recorded: adopt its chunks as they are
                files = self.chunk_files()
                self.manifest["chunks"] = {p.stem: {"sha256": sha256(p), "rows": None} for p in files}
                if files:
                    self.notes.append(f"{self.root}: recorded the checksums of {len(files)} chunk(s) written before "
                                      "fosmc recorded them (adopted as they are, not verified)")
            self._tidy()
            self._verify()
            return True
        if old is not None and not force:
            diff = _differences(old.get("spec", {}), manifest["spec"]) or ["spec_hash"]
            raise StudyFolderError(
                f"{self.root} holds a different study; rerun the original command to resume it, choose another "
                f"--out, or pass --force to discard it. Differences:\n  " + "\n  ".join(diff[:12])
                + (f"\n  ... and {len(diff) - 12} more" if len(diff) > 12 else "")
            )
        self.discard()
        self.root.mkdir(parents=True, exist_ok=True)
        self.manifest = {**manifest, "chunks": {}}
        self._save_manifest()
        return False

    def _save_manifest(self) -> None:
        atomic_write_text(self.manifest_path, json.dumps(self.manifest, indent=2, sort_keys=False) + "\n")

    def _verify(self) -> None:
        """Check every chunk file against its recorded checksum (see the module docstring)."""
        recorded: dict = self.manifest["chunks"]
        folder = self.root / CHUNKS
        present = {p.name: p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")} \
            if folder.is_dir() else {}
        for name, path in sorted(present.items()):
            if not name.endswith(".csv"):
                if not name.endswith(".damaged"):
                    self.notes.append(f"ignored {CHUNKS}/{name}: not a chunk file of this study")
                continue
            entry = recorded.get(path.stem)
            if entry is None:
                self.notes.append(f"ignored {CHUNKS}/{name}: {MANIFEST} does not record it (a stray file, not written "
                                  "by this study); not merged, its runs are computed again if they are missing")
                continue
            series = self.series_path(path.stem)
            damaged = sha256(path) != entry.get("sha256")
            if not damaged and entry.get("series_sha256") is not None:
                damaged = not series.is_file() or sha256(series) != entry["series_sha256"]
            if damaged:
                os.replace(path, path.with_name(name + ".damaged"))
                series.unlink(missing_ok=True)
                del recorded[path.stem]
                self.notes.append(f"{CHUNKS}/{name} is damaged (its checksum differs from the one in {MANIFEST}): "
                                  f"kept as {name}.damaged, its {entry.get('rows', '?')} rows are computed again")
        for chunk_id in [c for c in recorded if f"{c}.csv" not in present]:
            del recorded[chunk_id]
            self.notes.append(f"{CHUNKS}/{chunk_id}.csv is missing (deleted, or the study was stopped while "
                              "writing it): its runs are computed again")
        self._save_manifest()

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the folder's lock file while writing (see the module docstring)."""
        path = self.root / LOCK
        self.notes = getattr(self, "notes", [])
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "start": _process_start(os.getpid()),
                "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        for _ in range(3):
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                try:
                    holder = json.loads(path.read_text(encoding="utf-8"))
                    pid, host = int(holder["pid"]), str(holder["host"])
                except (OSError, ValueError, KeyError, TypeError):
                    holder, pid, host = None, None, None
                if holder is not None and host != mine["host"]:
                    raise StudyLocked(f"{self.root} is being written by process {pid} on host {host} (since "
                                      f"{holder.get('since', '?')}); wait for it, or if it is gone delete {path}")
                if holder is not None and _alive(pid, holder.get("start")):
                    raise StudyLocked(f"{self.root} is being written by another fosmc process (pid {pid} on this "
                                      f"host, since {holder.get('since', '?')}); wait for it to finish or stop it, "
                                      "or choose another --out")
                self.notes.append(f"took over the lock of {self.root}: its holder "
                                  + (f"(pid {pid}) is no longer running" if holder else "left an unreadable lock file"))
                path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(mine, fh)
            break
        else:  # pragma: no cover - three processes racing for one stale lock
            raise StudyLocked(f"{self.root}: could not take the lock {path}")
        try:
            yield
        finally:
            try:
                if json.loads(path.read_text(encoding="utf-8")).get("pid") == mine["pid"]:
                    path.unlink()
            except (OSError, ValueError):
                pass

    def discard(self) -> None:
        """Delete this module's files from the folder (nothing else)."""
        for name in (CHUNKS, SERIES, FIGURES):
            if (self.root / name).is_dir():
                shutil.rmtree(self.root / name)
        for name in OUTPUTS + (MANIFEST,):
            (self.root / name).unlink(missing_ok=True)

    def _tidy(self) -> None:
        for folder in (self.root / CHUNKS, self.root / SERIES, self.root):
            if folder.is_dir():
                for tmp in folder.glob(".*.tmp"):
                    tmp.unlink(missing_ok=True)
        series = self.root / SERIES
        if series.is_dir():
            for path in series.glob("*.npz"):
                if not self.chunk_path(path.stem).exists():
                    path.unlink()

    # ------------------------------------------------------------------ chunks
    def write_chunk(self, chunk_id: str, rows: pd.DataFrame, series: dict[str, np.ndarray] | None = None) -> Path:
        """Record a finished chunk: its series first (if any), then its rows (the completion mark)."""
        if series is not None:
            buffer = io.BytesIO()
            np.savez(buffer, **series)
            atomic_write_bytes(self.series_path(chunk_id), buffer.getvalue())
        path = self.chunk_path(chunk_id)
        data = table_bytes(rows)
        if hasattr(self, "manifest"):
            # Opened by open(): the checksum goes into the manifest *before* the chunk file is written,
            # so a chunk file that exists is always recorded (a Ctrl-C or kill right after it appears
            # loses nothing); a kill between the two writes leaves an entry without a file, which the
            # next open drops (the runs are computed again).
            entry = {"sha256": hashlib.sha256(data).hexdigest(), "rows": len(rows)}
            if series is not None:
                entry["series_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
            self.manifest["chunks"][chunk_id] = entry
            self._save_manifest()
        atomic_write_bytes(path, data)
        return path

    def recorded_chunk_files(self) -> list[Path]:
        """The chunk files the manifest records (all of them when the store was not opened)."""
        files = self.chunk_files()
        if not hasattr(self, "manifest"):
            manifest = self.read_manifest() or {}
            if "chunks" not in manifest:  # a study written before checksums were recorded
                return files
            recorded = manifest["chunks"]
        else:
            recorded = self.manifest["chunks"]
        return [p for p in files if p.stem in recorded]

    def read_chunks(self) -> pd.DataFrame | None:
        """Every recorded chunk's rows, concatenated in file-name order (None if there are none)."""
        tables = [read_table(p) for p in self.recorded_chunk_files()]
        tables = [t for t in tables if len(t)]
        return pd.concat(tables, ignore_index=True, sort=False) if tables else None

    def finished_keys(self, key: Sequence[str]) -> set[tuple]:
        """The ``key`` tuples (e.g. (controller, point, run)) of every finished row."""
        table = self.read_chunks()
        if table is None:
            return set()
        return set(table[list(key)].itertuples(index=False, name=None))

    # ------------------------------------------------------------------ assembly
    def assemble(self, key: Sequence[str], controllers: Sequence[str], leading: Sequence[str],
                 metric_order: Iterable[str], trailing: Sequence[str]) -> pd.DataFrame:
        """The table of all finished rows: deduplicated on ``key``, sorted, columns ordered.

        Rows are sorted by controller (in ``controllers`` order), then the other ``key``
        columns. Columns: ``leading`` (those present), then metrics in ``metric_order``,
        then any other columns alphabetically, then ``trailing``.
        """
        table = self.read_chunks()
        if table is None:
            return pd.DataFrame(columns=list(leading) + list(trailing))
        table = table.drop_duplicates(subset=list(key), keep="first")
        rank = {name: i for i, name in enumerate(controllers)}
        order = table["controller"].map(lambda c: rank.get(c, len(rank)))
        table = table.assign(_rank=order.to_numpy()).sort_values(["_rank", *key[1:]], kind="stable")
        table = table.drop(columns="_rank").reset_index(drop=True)
        cols = list(table.columns)
        head = [c for c in leading if c in cols]
        tail = [c for c in trailing if c in cols]
        metrics = [m for m in metric_order if m in cols and m not in head and m not in tail]
        rest = sorted(c for c in cols if c not in head and c not in tail and c not in metrics)
        return table[head + metrics + rest + tail]

    def write_table(self, name: str, table: pd.DataFrame) -> Path:
        path = self.root / name
        atomic_write_bytes(path, table_bytes(table))
        return path

    def load_series(self, controller: str, run: int, point: int = 0) -> dict[str, np.ndarray]:
        """One run's saved time series: ``t`` (n_t,) and each series (n_t, ...)."""
        folder = self.root / SERIES
        for path in sorted(folder.glob(f"{controller}-*.npz")) if folder.is_dir() else []:
            with np.load(path) as data:
                hit = np.flatnonzero((data["run"] == run) & (data["point"] == point))
                if hit.size:
                    b = int(hit[0])
                    names = [k for k in data.files if k not in ("t", "run", "point")]
                    return {"t": data["t"], **{k: data[k][:, b] for k in names}}
        raise KeyError(f"no saved series for controller {controller!r}, point {point}, run {run} in {folder} "
                       "(was the study run with --save-series?)")
