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
read is a :class:`StudyFolderError` naming the way out (``--force`` sets it aside as
``study.json.damaged``); so is a path of the layout in the wrong shape (``chunks`` a file, a
chunk file a folder, ``study.json`` a folder) — fosmc did not make those and never removes them.

**Ownership.** Every file this module writes goes through the folder's
:class:`fosmc.outdir.Ledger`, so the marker ``.fosmc-output.json`` lists it with its checksum.
A file the ledger cannot prove is fosmc's (the user's notes, a hand-edited ``runs.csv``) is
never deleted or overwritten: it is kept and named in a note, or, where the study must write,
the study is refused naming it. The marker also keeps the study's spec hash, so a study whose
``study.json`` was deleted is rebuilt from the marker's checksums and resumed (said in a note);
finished chunks of *another* study without their manifest are refused, not silently
discarded (``--force`` discards them).

**Resume.** Opening a folder whose manifest has the same spec hash resumes it: finished
runs are read back and skipped. A study that extends the one found (more Monte Carlo draws,
everything else equal: each draw depends only on the seed and its index) resumes too, and only
the missing draws run. A different spec refuses with the fields that differ,
unless ``force``, which deletes this module's files (those the ledger proves are fosmc's) and
starts afresh. The folder itself must be new or fosmc's own (:func:`fosmc.outdir.claim`): a
user's folder is refused whatever ``force`` says. Leftover temporary files and series files
without their chunk file (an interrupt between the two writes) are removed on open.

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
import socket
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np
import pandas as pd

from fosmc.outdir import (LEFTOVER_SUFFIX, LOCK, Ledger, OutputFolderError, claim, process_alive, process_start,
                          sha256)
from fosmc.result import atomic_write_bytes

__all__ = ["StudyFolderError", "StudyStore", "read_table", "table_bytes"]

MANIFEST = "study.json"
CHUNKS = "chunks"
SERIES = "series"
FIGURES = "figures"
OUTPUTS = ("runs.csv", "runs.parquet", "summary.md", "summary.csv")


def _set_aside(path: Path) -> Path:
    """Rename ``path`` to ``<name>.damaged`` (or ``.damaged-N``: an earlier one is never overwritten)."""
    for n in range(10_000):
        aside = path.with_name(path.name + (".damaged" if n == 0 else f".damaged-{n}"))
        if not os.path.lexists(aside):
            os.replace(path, aside)
            return aside
    raise StudyFolderError(f"{path}: too many damaged copies beside it")  # pragma: no cover


class StudyFolderError(OutputFolderError):
    """The output folder holds something this study must not overwrite or mix with."""


class StudyLocked(StudyFolderError):
    """Another process is writing this study folder."""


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
        path = self.manifest_path
        if os.path.lexists(path) and (path.is_symlink() or not path.is_file()):
            raise StudyFolderError(f"{path} is not a file (a folder or a link where fosmc keeps the study's manifest); "
                                   "fosmc did not make it and will not remove it: move it out, or choose another --out")
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
            why = getattr(exc, "msg", None) or getattr(exc, "reason", None) or str(exc)
            raise StudyFolderError(
                f"{path} is damaged ({why}); the study there cannot be resumed safely. Rerun with --force to set it "
                f"aside as {MANIFEST}.damaged and start afresh, or choose another --out") from None
        if not isinstance(data, dict) or not isinstance(data.get("spec"), dict) or "spec_hash" not in data \
                or not isinstance(data.get("chunks", {}), dict):
            raise StudyFolderError(
                f"{path} is damaged (not a fosmc study manifest); rerun with --force to set it aside as "
                f"{MANIFEST}.damaged and start afresh, or choose another --out")
        for chunk_id, entry in data.get("chunks", {}).items():
            if not (isinstance(entry, dict) and isinstance(entry.get("sha256"), str)
                    and isinstance(entry.get("series_sha256", ""), str)):
                raise StudyFolderError(
                    f"{path} is damaged: `chunks.{chunk_id}` must be a table with a `sha256` string, got "
                    f"{json.dumps(entry)[:60]}; rerun with --force to set it aside as {MANIFEST}.damaged and start "
                    "afresh, or choose another --out")
        return data

    def _check_shape(self) -> None:
        """Refuse, naming the path, a folder where a file of the layout should be, or a file where a folder should."""
        for name in (CHUNKS, SERIES, FIGURES):
            path = self.root / name
            if os.path.lexists(path) and (path.is_symlink() or not path.is_dir()):
                raise StudyFolderError(f"{path} is not a folder (fosmc keeps the study's {name} there); fosmc did not "
                                       "make it and will not remove it: move it out, or choose another --out")
        for name, suffix in ((CHUNKS, ".csv"), (SERIES, ".npz")):
            folder = self.root / name
            for path in sorted(folder.iterdir()) if folder.is_dir() else ():
                if path.name.endswith(suffix) and (path.is_symlink() or not path.is_file()):
                    raise StudyFolderError(f"{path} is not a file (a folder or a link where fosmc keeps a finished "
                                           "chunk); fosmc did not make it and will not remove it: move it out, or "
                                           "choose another --out")

    def open(self, manifest: dict, force: bool = False, extends=None) -> bool:
        """Start or resume the study ``manifest`` describes; True when resuming.

        Parameters
        ----------
        manifest : dict
            The new study's manifest (``spec``, ``spec_hash``, ...).
        force : bool
            Discard a different study (its files that fosmc wrote; never a foreign one).
        extends : callable, optional
            ``extends(old_spec)`` is True when the study found in the folder is a part of this
            one whose saved rows stay valid (a Monte Carlo extended with more draws): it is
            resumed under the new manifest instead of refused.

        Raises
        ------
        StudyFolderError
            If the folder holds another study (the message lists what differs), a damaged
            manifest, or finished chunks without their manifest, and ``force`` is False; or
            a path of the layout has the wrong shape (whatever ``force`` says).
        OutputFolderError
            If the folder is not new and not fosmc's own, or a file fosmc must write is not
            its own (whatever ``force`` says).
        """
        claim(self.root, "study", force)
        self.ledger = Ledger(self.root)
        self.ledger.settle()  # files an interrupted write left pending
        self.notes: list[str] = getattr(self, "notes", [])
        self._check_shape()
        set_aside = False
        try:
            old = self.read_manifest()
            if old is not None and not self.ledger.owns(MANIFEST):
                raise StudyFolderError(
                    f"{self.manifest_path} changed since fosmc wrote it (edited by hand, or copied from elsewhere): "
                    "fosmc neither trusts nor overwrites it. Restore it, rerun with --force to set it aside as "
                    f"{MANIFEST}.damaged and start afresh, or choose another --out")
        except StudyFolderError:
            if not force or not self.manifest_path.is_file():
                raise
            old, set_aside = None, True
            aside = _set_aside(self.manifest_path)
            self.notes.append(f"set the damaged {MANIFEST} of {self.root} aside as {aside.name} and started afresh "
                              "(--force)")
        if old is None and not set_aside:  # --force on a damaged manifest starts afresh, as it says
            old = self._orphan_chunks(manifest, force)
        self.ledger.refuse_foreign([MANIFEST, *OUTPUTS], "the study writes its results")
        extended = old is not None and old.get("spec_hash") != manifest["spec_hash"] and extends is not None \
            and extends(old.get("spec", {}))
        if old is not None and (old.get("spec_hash") == manifest["spec_hash"] or extended):
            if extended:
                self.notes.append(f"extended the study in {self.root} from {old['spec'].get('runs')} to "
                                  f"{manifest['spec'].get('runs')} runs: the saved draws are kept (each draw depends "
                                  "only on the seed and its index), the new ones are computed")
            self.manifest = {**manifest, "created": old.get("created", manifest.get("created")),
                             "chunks": dict(old.get("chunks", {}))}
            self._tidy()
            self._verify()
            self._note_kept()
            self.ledger.note("study_hash", manifest["spec_hash"])
            return True
        if old is not None and not force:
            diff = _differences(old.get("spec", {}), manifest["spec"])
            if len(diff) > 1:  # plan_hash differs whenever anything else does: it names nothing
                diff = [d for d in diff if not d.startswith("plan_hash:")]
            raise StudyFolderError(
                f"{self.root} holds a different study; rerun the original command to resume it, choose another "
                f"--out, or pass --force to discard it. Differences:\n  " + "\n  ".join(diff[:12] or ["spec_hash"])
                + (f"\n  ... and {len(diff) - 12} more" if len(diff) > 12 else "")
            )
        kept = self.discard()
        self.root.mkdir(parents=True, exist_ok=True)
        self.manifest = {**manifest, "chunks": {}}
        self._save_manifest()
        self.ledger.note("study_hash", manifest["spec_hash"])
        if kept:
            self.notes.append(f"kept {len(kept)} path(s) in {self.root} that fosmc did not write: "
                              + ", ".join(kept[:8]) + (" ..." if len(kept) > 8 else ""))
        return False

    def _orphan_chunks(self, manifest: dict, force: bool) -> dict | None:
        """Chunks fosmc wrote whose manifest is gone: adopted if the marker says they are this study's."""
        recorded = {rel: sha for rel, sha in self.ledger.files(f"{CHUNKS}/").items()
                    if rel.endswith(".csv") and self.ledger.owns(rel)}
        if not recorded:
            return None
        if self.ledger.get("study_hash") == manifest["spec_hash"]:
            chunks = {}
            for rel, sha in recorded.items():
                chunk_id = rel[len(CHUNKS) + 1:-4]
                entry = {"sha256": sha, "rows": None}
                series = self.ledger.recorded(f"{SERIES}/{chunk_id}.npz")
                if series is not None:
                    entry["series_sha256"] = series
                chunks[chunk_id] = entry
            self.notes.append(f"{self.root}/{MANIFEST} was missing: rebuilt from the checksums in "
                              f"{self.root.name}/.fosmc-output.json; the {len(chunks)} finished chunk(s) are kept")
            return {"spec_hash": manifest["spec_hash"], "spec": manifest["spec"], "chunks": chunks}
        if not force:
            raise StudyFolderError(
                f"{self.root}/{MANIFEST} is missing, but {self.root}/{CHUNKS} holds {len(recorded)} finished chunk(s) "
                "of another study (or of this one with other settings): without its manifest fosmc cannot resume "
                "it, and starting afresh would discard them. Restore the manifest, rerun the command that made "
                "them, choose another --out, or pass --force to discard them")
        self.notes.append(f"discarded {len(recorded)} finished chunk(s) in {self.root}: their {MANIFEST} was "
                          "missing (--force)")
        return None

    def _note_kept(self) -> None:
        kept = [p for p in self.ledger.foreign() if not p.startswith(f"{CHUNKS}/") and not p.endswith(".damaged")]
        if kept:
            self.notes.append(f"kept {len(kept)} path(s) in {self.root} that fosmc did not write (it never deletes "
                              "them): " + ", ".join(kept[:8]) + (" ..." if len(kept) > 8 else ""))

    def _save_manifest(self) -> None:
        self.ledger.write([(MANIFEST, self._manifest_bytes())])

    def _manifest_bytes(self) -> bytes:
        return (json.dumps(self.manifest, indent=2, sort_keys=False) + "\n").encode("utf-8")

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
                aside = _set_aside(path)
                if os.path.lexists(series) and self.ledger.remove([f"{SERIES}/{series.name}"]):
                    _set_aside(series)  # not provably fosmc's either: kept beside it
                del recorded[path.stem]
                self.notes.append(f"{CHUNKS}/{name} is damaged (its checksum differs from the one in {MANIFEST}): "
                                  f"kept as {aside.name}, its {entry.get('rows', '?')} rows are computed again")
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
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "start": process_start(os.getpid()),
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
                if holder is not None and process_alive(pid, holder.get("start")):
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

    def discard(self) -> list[str]:
        """Delete this module's files from the folder, those the manifest proves are fosmc's; return the kept paths."""
        ledger = self.ledger if hasattr(self, "ledger") else Ledger(self.root)
        prefixes = tuple(f"{name}/" for name in (CHUNKS, SERIES, FIGURES))
        ours = [rel for rel in ledger.files() if rel.startswith(prefixes) or rel in OUTPUTS + (MANIFEST,)]
        kept = ledger.remove(ours)
        for name in (CHUNKS, SERIES, FIGURES):
            try:
                (self.root / name).rmdir()  # only if empty: a folder holding a foreign file stays
            except OSError:
                pass
        return kept + [p for p in ledger.foreign() if p not in kept]

    def _tidy(self) -> None:
        for folder in (self.root / CHUNKS, self.root / SERIES, self.root):
            if folder.is_dir():
                for tmp in folder.glob(f".*{LEFTOVER_SUFFIX}"):  # a killed atomic write's temporary file
                    tmp.unlink(missing_ok=True)
        series = self.root / SERIES
        if series.is_dir():
            orphans = [f"{SERIES}/{p.name}" for p in series.glob("*.npz") if not self.chunk_path(p.stem).exists()]
            self.ledger.remove(orphans)  # a series without its chunk: the kill came between the two writes

    # ------------------------------------------------------------------ chunks
    def write_chunk(self, chunk_id: str, rows: pd.DataFrame, series: dict[str, np.ndarray] | None = None) -> Path:
        """Record a finished chunk: its checksum in the manifest, its series (if any), then its rows (the completion mark)."""
        path = self.chunk_path(chunk_id)
        data = table_bytes(rows)
        items = []
        if series is not None:
            buffer = io.BytesIO()
            np.savez(buffer, **series)
            items.append((f"{SERIES}/{chunk_id}.npz", buffer.getvalue()))
        items.append((f"{CHUNKS}/{chunk_id}.csv", data))
        if hasattr(self, "manifest"):
            # Opened by open(): the checksum goes into the manifest *before* the chunk file is written,
            # so a chunk file that exists is always recorded (a Ctrl-C or kill right after it appears
            # loses nothing); a kill between the two writes leaves an entry without a file, which the
            # next open drops (the runs are computed again).
            entry = {"sha256": hashlib.sha256(data).hexdigest(), "rows": len(rows)}
            if series is not None:
                entry["series_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
            self.manifest["chunks"][chunk_id] = entry
            self.ledger.write([(MANIFEST, self._manifest_bytes()), *items])
        else:  # a store not opened by open() (tests, tools): plain atomic writes
            for rel, payload in items:
                atomic_write_bytes(self.root / rel, payload)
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
        """Write ``table`` as the CSV file ``name`` of the folder (recorded in its manifest)."""
        return self.write_file(name, table_bytes(table))

    def write_file(self, name: str, data: bytes) -> Path:
        """Write ``data`` to the file ``name`` (relative) of the folder, atomically, recorded in its manifest.

        Raises
        ------
        OutputFolderError
            If a file fosmc did not write is in the way (it is kept).
        """
        self.ledger.write([(name, data)])
        return self.root / name

    def move_in(self, source: Path, name: str) -> Path:
        """Move the file ``source`` to ``name`` (relative) in the folder, recorded in its manifest."""
        self.ledger.move_in(source, name)
        return self.root / name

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
