"""Output folders: fosmc writes only into a folder that is new or that it made itself.

Every command that writes results (``reproduce``, ``simulate``, ``montecarlo``, ``sweep``)
goes through this module, so one rule holds everywhere:

* **new** — the path does not exist (or is an empty folder: nothing in it can be lost): it
  is created, with the user's umask, and marked;
* **fosmc's own** — a folder holding the marker :data:`MARKER` (``.fosmc-output.json``, with
  the kind of output and the fosmc version) that this module wrote when it made the folder.
  An output of the same kind is replaced (``reproduce``, ``simulate``) or resumed (a study);
  one of a different kind only with ``force``;
* **anything else** — an existing file, a folder without the marker (someone's data), a path
  below a file, a folder fosmc cannot write — is refused with :class:`OutputFolderError`
  naming the path, *whatever* ``force`` says: ``force`` replaces only what fosmc made.

A study folder written by fosmc before the marker existed (a ``study.json`` of format
``fosmc-study/1``) counts as fosmc's own study folder and gets its marker on first use.

**Atomic replacement.** :func:`staging` makes a hidden sibling folder ``.<name>.tmp-XXXX``
(mode 0777 minus the umask — ``tempfile.mkdtemp`` would give 0700, which would then leak
into the published results), the command writes everything there, and :func:`publish`
swaps it into place with two renames (old → hidden ``.<name>.old-XXXX``, new → path) and
then deletes the old folder, which is fosmc's own by the check above. A reader never sees
a half-written folder; an interrupted command leaves the old folder as it was.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import time
from pathlib import Path

from fosmc._version import __version__

__all__ = ["MARKER", "OutputFolderError", "check", "claim", "publish", "read_marker", "staging"]

#: The file that marks a folder as made by fosmc.
MARKER = ".fosmc-output.json"
#: Kinds of output folders ("tune" writes none today: it prints TOML; the kind is here for when it does).
KINDS = ("reproduce", "simulate", "study", "tune", "regimes")


class OutputFolderError(RuntimeError):
    """``--out`` names a path fosmc must not write (the message names it and says why)."""


def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of ``folder`` (a dict with ``kind``), or None if it is not fosmc's."""
    folder = Path(folder)
    try:
        data = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        data = None
    if isinstance(data, dict) and data.get("format") == "fosmc-output/1" and data.get("kind") in KINDS:
        return data
    if data is None and _legacy_study(folder):
        return {"format": "fosmc-output/1", "kind": "study", "legacy": True}
    return None


def _legacy_study(folder: Path) -> bool:
    try:
        manifest = json.loads((folder / "study.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(manifest, dict) and manifest.get("format") == "fosmc-study/1"


def _marker_text(kind: str) -> str:
    return json.dumps({"format": "fosmc-output/1", "kind": kind, "fosmc_version": __version__,
                       "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                       "note": "made by fosmc; fosmc may replace this folder (and only such folders)"}, indent=2) + "\n"


def _write_marker(folder: Path, kind: str) -> None:
    from fosmc.result import atomic_write_text

    atomic_write_text(folder / MARKER, _marker_text(kind))


def _writable_parent(path: Path, shown: str) -> None:
    """Refuse a path whose nearest existing ancestor is a file or cannot be written."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(f"`--out` {shown}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputFolderError(f"`--out` {shown}: the folder {parent} is not writable (permission denied)")


def check(out: str | os.PathLike, kind: str, force: bool = False) -> str:
    """Classify ``out`` for an output of ``kind``; raise :class:`OutputFolderError` if it is not ours.

    Returns
    -------
    str
        ``"new"`` (absent or an empty folder) or ``"ours"`` (fosmc's own folder, to replace or resume).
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
    return "new" if marker is None else "ours"


def claim(out: str | os.PathLike, kind: str, force: bool = False) -> Path:
    """Make sure ``out`` is a marked fosmc folder of ``kind`` to write into in place (studies).

    A new path is created with the user's umask; fosmc's own folder is kept as it is (its
    marker rewritten if ``force`` changes its kind). Raises :class:`OutputFolderError` as
    :func:`check` does.
    """
    state = check(out, kind, force)
    path = Path(out).resolve() if Path(out).is_symlink() else Path(out)
    try:
        marker = read_marker(path) if state == "ours" else None
        if marker is not None and marker["kind"] != kind:  # force: fosmc output of another kind, replaced
            old = _fresh(path, "old")
            old.rmdir()
            os.replace(path, old)
            shutil.rmtree(old, ignore_errors=True)
            marker = None
        path.mkdir(parents=True, exist_ok=True)  # mode 0777 & ~umask
        if marker is None or marker.get("legacy"):
            _write_marker(path, kind)
    except OSError as exc:
        raise OutputFolderError(f"`--out` {out}: cannot write there: {exc.strerror or exc}") from None
    assert state in ("new", "ours")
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
    """Move the finished folder ``tmp`` (from :func:`staging`) to ``out``, replacing fosmc's old output.

    ``out`` is checked again first (it may have changed while the command ran). Two renames on
    the same file system: ``out`` → hidden ``.<name>.old-*``, ``tmp`` → ``out``; then the old
    folder is deleted. If the process dies between the renames, the previous results survive
    in the hidden folder; a reader never sees a mixture of old and new files.
    """
    tmp = Path(tmp)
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
        shutil.rmtree(old, ignore_errors=True)
    return target
