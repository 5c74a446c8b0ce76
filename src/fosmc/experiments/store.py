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

**Resume.** Opening a folder whose manifest has the same spec hash resumes it: finished
runs are read back and skipped. A different spec refuses with the fields that differ,
unless ``force``, which deletes this module's files (and nothing else) and starts afresh. A
non-empty folder without a manifest is refused too, so a typo in ``--out`` cannot mix
studies. Leftover temporary files and series files without their chunk file (an interrupt
between the two writes) are removed on open.

**Exact floats.** Tables are CSV with every float written by ``repr`` (the shortest string
that reads back to the same double) and read back with round-trip parsing, so the table
loaded from disk is bit-for-bit the table computed, and the CSV bytes are a function of the
values alone.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from fosmc.result import atomic_write_bytes, atomic_write_text

__all__ = ["StudyFolderError", "StudyStore", "read_table", "table_bytes"]

MANIFEST = "study.json"
CHUNKS = "chunks"
SERIES = "series"
FIGURES = "figures"
OUTPUTS = ("runs.csv", "runs.parquet", "summary.md", "summary.csv")


class StudyFolderError(RuntimeError):
    """The output folder holds something this study must not overwrite or mix with."""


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
        if not self.manifest_path.is_file():
            return None
        return json.loads(self.manifest_path.read_text(encoding="utf-8"))

    def open(self, manifest: dict, force: bool = False) -> bool:
        """Start or resume the study ``manifest`` describes; True when resuming.

        Raises
        ------
        StudyFolderError
            If the folder holds another study (the message lists what differs) or files
            that are not a study's, and ``force`` is False.
        """
        old = self.read_manifest()
        if old is not None and old.get("spec_hash") == manifest["spec_hash"]:
            self._tidy()
            return True
        if old is not None and not force:
            diff = _differences(old.get("spec", {}), manifest["spec"]) or ["spec_hash"]
            raise StudyFolderError(
                f"{self.root} holds a different study; rerun the original command to resume it, choose another "
                f"--out, or pass --force to discard it. Differences:\n  " + "\n  ".join(diff[:12])
                + (f"\n  ... and {len(diff) - 12} more" if len(diff) > 12 else "")
            )
        if old is None and self.root.is_dir() and any(self.root.iterdir()) and not force:
            raise StudyFolderError(f"{self.root} is not empty and holds no {MANIFEST}; choose an empty or new --out "
                                   "(or pass --force to write into it)")
        self.discard()
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.manifest_path, json.dumps(manifest, indent=2, sort_keys=False) + "\n")
        return False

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
        atomic_write_bytes(path, table_bytes(rows))
        return path

    def read_chunks(self) -> pd.DataFrame | None:
        """Every finished chunk's rows, concatenated in file-name order (None if there are none)."""
        tables = [read_table(p) for p in self.chunk_files()]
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
