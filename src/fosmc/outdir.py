"""Output folders: fosmc deletes or replaces only files it wrote itself, and proves it by checksum.

Every command that writes results (``reproduce``, ``simulate``, ``montecarlo``, ``sweep``,
``regimes``, ``animate``) goes through this module, so one rule holds everywhere.

**The manifest.** A folder fosmc made holds the marker :data:`MARKER` (``.fosmc-output.json``):
the kind of output, the fosmc version, and the manifest of what fosmc wrote there — every
file with its sha256 (``files``) and every folder it made (``dirs``). A file is *fosmc's*
exactly when it is a regular file whose path and checksum the manifest records; anything
else in the folder — a file the user added, a file fosmc wrote that has since been edited,
a symbolic link, a folder fosmc did not make — is *foreign* (:func:`foreign`). A copied or
forged marker therefore makes nothing of the user's fosmc's: the checksums decide.

**The rule.**

* **new** — the path does not exist (or is an empty folder): it is created, with the
  user's umask, and marked;
* **a marked folder** — replaced (``reproduce``, ``simulate``, ``regimes``: the whole folder is
  swapped for the new one) only if nothing in it is foreign; otherwise the command is refused
  and the message names the foreign files. A study (``montecarlo``, ``sweep``) writes in
  place: foreign files are kept as they are, and a foreign file where the study must write
  (``runs.csv`` edited by hand, say) is refused by name. Output of a different kind is
  replaced only with ``force`` — and ``force`` never deletes a foreign file;
* **anything else** — an existing file, a non-empty folder without the marker, a path below
  a file, a folder fosmc cannot write — is refused with :class:`OutputFolderError` naming the
  path, whatever ``force`` says.

Three names are fosmc's by their form, not their checksum, because they only exist while
fosmc works: the marker itself, a study's lock file :data:`LOCK` (JSON naming its holder),
and the temporary files and scratch folders of fosmc (names ending in
:data:`LEFTOVER_SUFFIX`, as :func:`fosmc.result.atomic_write_bytes` makes them) that a killed
process can leave behind.

**Atomic replacement.** :func:`staging` makes a hidden sibling folder ``.<name>.tmp-XXXX``
(mode 0777 minus the umask — ``tempfile.mkdtemp`` would give 0700, which would then leak
into the published results), the command writes everything there, and :func:`publish`
records the checksums of everything in it, checks ``out`` again, and swaps the new folder in
with two renames (old → hidden ``.<name>.old-XXXX``, new → path). The old folder is then
emptied file by file, deleting only what its manifest proves is fosmc's; if anything else
appeared in it meanwhile, the hidden folder is kept and named. A reader never sees a
half-written folder; an interrupted command leaves the old folder as it was.

**In-place writes.** A study writes into its folder through a :class:`Ledger`: each file is
first recorded as *pending* (so a kill mid-write leaves nothing fosmc cannot account for),
then written atomically, then recorded with its checksum.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import stat
import time
from pathlib import Path
from typing import Iterable

from fosmc._version import __version__

__all__ = ["LEFTOVER_SUFFIX", "LOCK", "Ledger", "MARKER", "OutputFolderError", "check", "claim", "foreign",
           "process_alive", "process_start", "publish", "read_marker", "seal", "staging"]

#: The file that marks a folder as made by fosmc and holds its manifest.
MARKER = ".fosmc-output.json"
#: A study's lock file (the holder's pid, host and start time; see fosmc.experiments.engine.store).
LOCK = ".fosmc-lock"
#: Suffix of the temporary files of fosmc.result.atomic_write_bytes.
LEFTOVER_SUFFIX = ".fosmc-tmp"
#: Kinds of output folders ("tune" writes none: it prints TOML; the kind is here for when it does).
KINDS = ("reproduce", "simulate", "study", "tune", "regimes")
#: Kinds whose folder is replaced as a whole (the others write in place).
STAGED = ("reproduce", "simulate", "tune", "regimes")
#: Most foreign paths a message lists.
SHOWN = 8


class OutputFolderError(RuntimeError):
    """``--out`` names a path fosmc must not write (the message names it and says why)."""


# ---------------------------------------------------------------------------- checksums
_DIGESTS: dict[tuple, str] = {}


def sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes (remembered per inode, size and mtime: a file is read once)."""
    st = os.stat(path)
    key = (os.fspath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        digest = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
        if len(_DIGESTS) > 100_000:
            _DIGESTS.clear()
        _DIGESTS[key] = digest.hexdigest()
    return _DIGESTS[key]


# ---------------------------------------------------------------------------- processes (the lock)
def process_start(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux), to tell a reused pid."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def process_alive(pid: int, start: str | None) -> bool:
    """Whether process ``pid`` runs and (if ``start`` is known) is the one that started then."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    if start is not None:
        now = process_start(pid)
        if now is not None and now != start:
            return False  # the pid was reused by another process
    return True


def _lock_holder(path: Path) -> dict | None:
    try:
        holder = json.loads(path.read_text(encoding="utf-8"))
        int(holder["pid"]), str(holder["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return holder if isinstance(holder, dict) else None


# ---------------------------------------------------------------------------- the marker
def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of ``folder`` (a dict with ``kind``, ``files``, ``dirs``), or None if there is none."""
    folder = Path(folder)
    try:
        data = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(data, dict) and data.get("format") == "fosmc-output/1" and data.get("kind") in KINDS):
        return None
    files, dirs, pending = data.get("files"), data.get("dirs"), data.get("pending")
    data["checksums"] = isinstance(files, dict)  # False: a marker of a fosmc that recorded no checksums
    data["files"] = {str(k): v for k, v in files.items() if isinstance(v, str)} if isinstance(files, dict) else {}
    data["dirs"] = [str(d) for d in dirs if isinstance(d, str)] if isinstance(dirs, list) else []
    data["pending"] = [str(p) for p in pending if isinstance(p, str)] if isinstance(pending, list) else []
    return data


def _marker_text(kind: str, files: dict | None = None, dirs: Iterable[str] = (), pending: Iterable[str] = (),
                 created: str | None = None, extra: dict | None = None) -> str:
    data = {"format": "fosmc-output/1", "kind": kind, "fosmc_version": __version__,
            "created": created or time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "note": "made by fosmc; fosmc deletes or replaces only the files listed here, with these checksums",
            **(extra or {}),
            "files": dict(sorted((files or {}).items())), "dirs": sorted(set(dirs))}
    if pending:
        data["pending"] = sorted(set(pending))
    return json.dumps(data, indent=1) + "\n"


#: Keys of the marker this module writes itself (others are kept as :meth:`Ledger.note` left them).
_STANDARD = ("format", "kind", "fosmc_version", "created", "note", "files", "dirs", "pending", "checksums")


def _write_marker(folder: Path, kind: str, **fields) -> None:
    from fosmc.result import atomic_write_text

    atomic_write_text(folder / MARKER, _marker_text(kind, **fields))


def _entries(folder: Path) -> Iterable[tuple[str, os.stat_result]]:
    """Every path below ``folder`` (relative, ``/``-separated) with its lstat; symbolic links not followed."""
    stack = [""]
    while stack:
        rel = stack.pop()
        with os.scandir(folder / rel if rel else folder) as it:
            for entry in it:
                sub = f"{rel}/{entry.name}" if rel else entry.name
                st = entry.stat(follow_symlinks=False)
                yield sub, st
                if stat.S_ISDIR(st.st_mode):
                    stack.append(sub)


def _own_by_form(folder: Path, rel: str) -> bool:
    if rel == MARKER or any(part.endswith(LEFTOVER_SUFFIX) for part in rel.split("/")):
        return True
    return rel == LOCK and _lock_holder(folder / LOCK) is not None


def _owned_file(folder: Path, rel: str, marker: dict) -> bool:
    if rel in marker["pending"] or _own_by_form(folder, rel):
        return True
    recorded = marker["files"].get(rel)
    return recorded is not None and sha256(folder / rel) == recorded


def foreign(folder: str | os.PathLike, marker: dict | None = None) -> list[str]:
    """Paths in ``folder`` fosmc cannot prove it wrote (see the module docstring), sorted.

    A folder fosmc did not make is listed once, with a trailing ``/``, not its contents. A
    folder without a marker is foreign as a whole: every entry is listed.
    """
    folder = Path(folder)
    marker = marker if marker is not None else read_marker(folder)
    if marker is None:
        return sorted(e.name + ("/" if e.is_dir(follow_symlinks=False) else "") for e in os.scandir(folder))
    dirs = set(marker["dirs"])
    for rel in list(marker["files"]) + marker["pending"]:
        parts = rel.split("/")
        dirs.update("/".join(parts[:i]) for i in range(1, len(parts)))
    out, skip = [], []
    for rel, st in _entries(folder):
        if any(rel.startswith(s) for s in skip):
            continue
        if stat.S_ISDIR(st.st_mode):
            if rel.endswith(LEFTOVER_SUFFIX):  # fosmc's scratch folder (a killed write's leftover)
                skip.append(rel + "/")
            elif rel not in dirs:
                out.append(rel + "/")
                skip.append(rel + "/")
        elif not stat.S_ISREG(st.st_mode) or not _owned_file(folder, rel, marker):
            out.append(rel)
    return sorted(out)


def _listing(paths: list[str]) -> str:
    shown = ", ".join(paths[:SHOWN])
    return shown + (f" and {len(paths) - SHOWN} more" if len(paths) > SHOWN else "")


def _foreign_error(shown: str, paths: list[str], marker: dict, what: str) -> OutputFolderError:
    why = "" if marker.get("checksums", True) else (" (its marker records no checksums: it was made by an older "
                                                     "fosmc, so none of its files can be proven fosmc's)")
    return OutputFolderError(
        f"`--out` {shown} holds {len(paths)} path(s) fosmc did not write, or that changed since it wrote them: "
        f"{_listing(paths)}{why}. fosmc {what} only when every file in it is its own, and never deletes yours, "
        "even with --force: move them out, or choose another --out")


def seal(folder: str | os.PathLike) -> None:
    """Record the checksum of every file and every folder in ``folder`` (one fosmc made) in its marker."""
    folder = Path(folder)
    marker = read_marker(folder)
    if marker is None:
        raise OutputFolderError(f"{folder} has no {MARKER}; fosmc seals only folders it made")  # pragma: no cover
    files, dirs = {}, []
    for rel, st in _entries(folder):
        if stat.S_ISDIR(st.st_mode):
            dirs.append(rel)
        elif stat.S_ISREG(st.st_mode) and not _own_by_form(folder, rel):
            files[rel] = sha256(folder / rel)
    _write_marker(folder, marker["kind"], files=files, dirs=dirs, created=marker.get("created"))


def _remove_owned(folder: Path, marker: dict, keep: Iterable[str] = (MARKER,)) -> list[str]:
    """Delete the files of ``folder`` that are fosmc's and then its empty folders; return what is left."""
    keep = set(keep)
    entries = list(_entries(folder))
    for rel, st in entries:
        if rel in keep or stat.S_ISDIR(st.st_mode) or not stat.S_ISREG(st.st_mode):
            continue
        if _owned_file(folder, rel, marker):
            (folder / rel).unlink(missing_ok=True)
    for rel, st in sorted(entries, key=lambda e: -e[0].count("/")):
        if stat.S_ISDIR(st.st_mode):
            try:
                (folder / rel).rmdir()  # only if empty: a folder holding a foreign file stays
            except OSError:
                pass
    return foreign(folder, marker)


# ---------------------------------------------------------------------------- the rule
def _writable_parent(path: Path, shown: str) -> None:
    """Refuse a path whose nearest existing ancestor is a file or cannot be written."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"`--out` {shown}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFolderError(f"`--out` {shown}: the folder {parent} is not writable (permission denied)")


def _refuse_live_lock(path: Path, shown: str) -> None:
    holder = _lock_holder(path / LOCK)
    if holder is not None and (holder.get("host") != _host() or process_alive(int(holder["pid"]), holder.get("start"))):
        raise OutputFolderError(f"`--out` {shown} is being written by fosmc process {holder['pid']} on host "
                                f"{holder['host']} (since {holder.get('since', '?')}); wait for it or stop it, "
                                "or choose another --out")


def _host() -> str:
    import socket

    return socket.gethostname()


def check(out: str | os.PathLike, kind: str, force: bool = False) -> str:
    """Classify ``out`` for an output of ``kind``; raise :class:`OutputFolderError` if fosmc must not write it.

    Returns
    -------
    str
        ``"new"`` (absent or an empty folder) or ``"ours"`` (a marked folder fosmc may replace
        or resume: for a replaced kind, nothing in it is foreign).
    """
    if kind not in KINDS:
        raise ValueError(f"`kind` must be one of {', '.join(KINDS)}, got {kind!r}")
    given = Path(out)
    shown = str(given)
    path = given.resolve() if given.is_symlink() else given
    if not path.exists():
        if given.is_symlink():
            raise OutputFolderError(f"`--out` {shown} is a symbolic link to a missing {path}; give a real folder")
        _writable_parent(path, shown)
        return "new"
    if not path.is_dir():
        raise OutputFolderError(f"`--out` {shown} is an existing file, not a folder; fosmc never overwrites it. "
                                "Choose another --out")
    marker = read_marker(path)
    if marker is None:
        try:
            empty = not any(path.iterdir())
        except OSError as exc:
            raise OutputFolderError(f"`--out` {shown} cannot be read: {exc.strerror or exc}") from None
        if not empty:
            raise OutputFolderError(
                f"`--out` {shown} is a folder fosmc did not make (it has no {MARKER}); fosmc writes only into a new "
                "folder or one it made, and never deletes yours, even with --force. Choose another --out")
    elif marker["kind"] != kind and not force:
        raise OutputFolderError(f"`--out` {shown} holds fosmc {marker['kind']} output, not {kind} output; choose "
                                "another --out, or pass --force to replace it")
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputFolderError(f"`--out` {shown} is not writable (permission denied)")
    if marker is None:
        return "new"
    if kind in STAGED or marker["kind"] != kind:  # the folder's files will be replaced
        _refuse_live_lock(path, shown)
        try:
            left = foreign(path, marker)
        except OSError as exc:
            raise OutputFolderError(f"`--out` {shown} cannot be read: {exc.strerror or exc}") from None
        if left and kind in STAGED:
            raise _foreign_error(shown, left, marker, "replaces a folder")
    return "ours"


def claim(out: str | os.PathLike, kind: str, force: bool = False) -> Path:
    """Make sure ``out`` is a marked fosmc folder of ``kind`` to write into in place (studies).

    A new path is created with the user's umask; fosmc's own folder of the same kind is kept
    as it is. With ``force``, fosmc output of another kind is cleared first: its files that
    the manifest proves are fosmc's are deleted, foreign ones kept. Raises
    :class:`OutputFolderError` as :func:`check` does.
    """
    state = check(out, kind, force)
    path = Path(out).resolve() if Path(out).is_symlink() else Path(out)
    try:
        marker = read_marker(path) if state == "ours" else None
        if marker is not None and marker["kind"] != kind:  # force: fosmc output of another kind, replaced
            _remove_owned(path, marker)
            marker = None
        path.mkdir(parents=True, exist_ok=True)  # mode 0777 & ~umask
        if marker is None:
            _write_marker(path, kind)
    except OSError as exc:
        raise OutputFolderError(f"`--out` {out}: cannot write there: {exc.strerror or exc}") from None
    return path


def staging(out: str | os.PathLike, kind: str, force: bool = False) -> Path:
    """Check ``out`` and make a hidden, marked sibling folder to build the new output in.

    The folder gets mode 0777 minus the umask (as ``mkdir`` gives), not ``mkdtemp``'s 0700.
    """
    check(out, kind, force)
    target = Path(out).resolve() if Path(out).is_symlink() else Path(out)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh(target, "tmp")
        _write_marker(tmp, kind)
    except OSError as exc:
        raise OutputFolderError(f"`--out` {out}: cannot write there: {exc.strerror or exc}") from None
    return tmp


def _fresh(target: Path, tag: str) -> Path:
    for _ in range(100):
        candidate = target.parent / f".{target.name}.{tag}-{secrets.token_hex(4)}"
        try:
            candidate.mkdir()
            return candidate
        except FileExistsError:
            continue
    raise OutputFolderError(f"cannot make a temporary folder beside {target}")  # pragma: no cover


def publish(tmp: str | os.PathLike, out: str | os.PathLike, kind: str, force: bool = False) -> Path:
    """Seal the finished folder ``tmp`` (from :func:`staging`) and move it to ``out``, replacing fosmc's old output.

    ``out`` is checked again first (it may have changed while the command ran). Two renames on
    the same file system: ``out`` → hidden ``.<name>.old-*``, ``tmp`` → ``out``; then the old
    folder's own files are deleted. If the process dies between the renames, the previous
    results survive in the hidden folder; a reader never sees a mixture of old and new files.

    Raises
    ------
    OutputFolderError
        If ``out`` may not be replaced (see :func:`check`); nothing is moved then.
    """
    tmp = Path(tmp)
    seal(tmp)
    state = check(out, kind, force)
    target = Path(out).resolve() if Path(out).is_symlink() else Path(out)
    old = None
    if target.exists():
        if state == "new":  # an empty folder: nothing to keep, and rename needs it gone or empty
            target.rmdir()
        else:
            old = _fresh(target, "old")
            old.rmdir()
            os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        marker = read_marker(old)
        left = _remove_owned(old, marker, keep=()) if marker is not None else ["?"]
        if not left:
            shutil.rmtree(old, ignore_errors=True)  # only the marker is left
        else:  # a file appeared in the old folder after the check: it is kept, and said
            import warnings

            warnings.warn(f"{old} holds paths fosmc did not write ({_listing(left)}); kept there", stacklevel=2)
    return target


# ---------------------------------------------------------------------------- in-place writes
class Ledger:
    """The manifest of a marked folder that fosmc writes in place (a study): records each write.

    Parameters
    ----------
    folder : path
        A folder with a marker (made by :func:`claim`).
    """

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)
        marker = read_marker(self.folder)
        if marker is None:
            raise OutputFolderError(f"{self.folder} has no {MARKER}; fosmc writes in place only into folders it "
                                    "made")
        self._marker = marker

    def _save(self) -> None:
        m = self._marker
        extra = {k: v for k, v in m.items() if k not in _STANDARD}
        _write_marker(self.folder, m["kind"], files=m["files"], dirs=m["dirs"], pending=m["pending"],
                      created=m.get("created"), extra=extra)

    def owns(self, rel: str) -> bool:
        """Whether the file ``rel`` (relative to the folder) exists and is fosmc's by the manifest."""
        path = self.folder / rel
        return path.is_file() and not path.is_symlink() and _owned_file(self.folder, rel, self._marker)

    def recorded(self, rel: str) -> str | None:
        """The checksum the manifest records for ``rel`` (None if none)."""
        return self._marker["files"].get(rel)

    def foreign(self) -> list[str]:
        """:func:`foreign` of the folder."""
        return foreign(self.folder, self._marker)

    def refuse_foreign(self, rels: Iterable[str], why: str) -> None:
        """Raise :class:`OutputFolderError` if any of ``rels`` exists and is not fosmc's."""
        taken = [r for r in rels if os.path.lexists(self.folder / r) and not self.owns(r)]
        if taken:
            raise OutputFolderError(
                f"{self.folder} holds {_listing(taken)}, which fosmc did not write (or which changed since it did), "
                f"where {why}; fosmc never overwrites your files, even with --force: move them out, or choose "
                "another --out")

    def write(self, items: Iterable[tuple[str, bytes]]) -> None:
        """Write each ``(rel, data)`` atomically, in order, recording it pending first and settled after.

        Raises
        ------
        OutputFolderError
            If a path exists and is not fosmc's (nothing is written then).
        """
        from fosmc.result import atomic_write_bytes

        items = list(items)
        rels = [rel for rel, _ in items]
        self.refuse_foreign(rels, "fosmc must write")
        m = self._marker
        m["pending"] = sorted(set(m["pending"]) | set(rels))
        for rel in rels:
            parts = rel.split("/")
            m["dirs"] = sorted(set(m["dirs"]) | {"/".join(parts[:i]) for i in range(1, len(parts))})
        self._save()
        for rel, data in items:
            atomic_write_bytes(self.folder / rel, data)
        for rel, data in items:
            m["files"][rel] = hashlib.sha256(data).hexdigest()
        m["pending"] = sorted(set(m["pending"]) - set(rels))
        self._save()

    def move_in(self, source: str | os.PathLike, rel: str) -> None:
        """Move the file ``source`` (written by fosmc outside the folder's records) to ``rel``, recorded.

        Raises
        ------
        OutputFolderError
            If ``rel`` exists and is not fosmc's (``source`` is left where it is).
        """
        self.refuse_foreign([rel], "fosmc must write")
        m = self._marker
        parts = rel.split("/")
        m["dirs"] = sorted(set(m["dirs"]) | {"/".join(parts[:i]) for i in range(1, len(parts))})
        m["pending"] = sorted(set(m["pending"]) | {rel})
        self._save()
        (self.folder / rel).parent.mkdir(parents=True, exist_ok=True)
        os.replace(source, self.folder / rel)
        m["files"][rel] = sha256(self.folder / rel)
        m["pending"] = [p for p in m["pending"] if p != rel]
        self._save()

    def remove(self, rels: Iterable[str]) -> list[str]:
        """Delete each of ``rels`` that is fosmc's and drop its record; return those kept (foreign)."""
        kept = []
        m = self._marker
        for rel in rels:
            path = self.folder / rel
            if not os.path.lexists(path):
                m["files"].pop(rel, None)
            elif self.owns(rel):
                path.unlink()
                m["files"].pop(rel, None)
            else:
                kept.append(rel)
        m["pending"] = [p for p in m["pending"] if os.path.lexists(self.folder / p)]
        self._save()
        return kept

    def settle(self) -> None:
        """Record the checksum of every pending file that exists (after an interrupted write), drop the rest."""
        m = self._marker
        if not m["pending"]:
            return
        for rel in m["pending"]:
            path = self.folder / rel
            if path.is_file() and not path.is_symlink():
                m["files"][rel] = sha256(path)
        m["pending"] = []
        self._save()

    def note(self, key: str, value) -> None:
        """Keep ``value`` under ``key`` in the marker (a study keeps its spec hash there)."""
        self._marker[key] = value
        self._save()

    def get(self, key: str):
        """A value kept by :meth:`note` (None if none)."""
        return self._marker.get(key)

    def files(self, prefix: str = "") -> dict[str, str]:
        """Recorded files (path → checksum) whose path starts with ``prefix``."""
        return {k: v for k, v in self._marker["files"].items() if k.startswith(prefix)}
