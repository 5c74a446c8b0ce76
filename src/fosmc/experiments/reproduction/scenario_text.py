"""The comments of a scenario TOML file: the reason given for each value, and the notes between sections.

The reproduction's report lists every commented value of its scenario with the reason written
beside it (:func:`scenario_choices`): the choices made where the paper is silent. TOML parsers
drop comments, so this reads the text line by line: ``key = value  # reason``, ``[table]  #
reason``, ``[[array]]`` entries numbered (``disturbance.terms.0.kind``), and free-standing
comment paragraphs (:func:`scenario_notes`). Quoted ``#`` characters are not comments.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from fosmc.config import Scenario, get_path

__all__ = ["scenario_choices", "scenario_comments", "scenario_notes", "scenario_text"]


def scenario_comments(text: str) -> dict[str, str]:
    """Every key of a scenario TOML, in file order, with its trailing ``# comment`` ("" if none).

    A ``[table]`` header appears only when it carries a comment; ``[[array]]`` entries are
    numbered (``disturbance.terms.0.kind``).
    """
    comments: dict[str, str] = {}
    prefix = ""
    counts: dict[str, int] = {}
    for raw in text.splitlines():
        line, comment = _split_comment(raw)
        line = line.strip()
        if not line:
            continue
        if line.startswith("[["):
            name = line.strip("[] ")
            counts[name] = counts.get(name, -1) + 1
            prefix = f"{name}.{counts[name]}"
            if comment:
                comments[prefix] = comment
        elif line.startswith("["):
            prefix = line.strip("[] ")
            if comment:
                comments[prefix] = comment
        elif "=" in line:
            key = line.split("=", 1)[0].strip()
            comments[f"{prefix}.{key}" if prefix else key] = comment
    return comments



def scenario_notes(text: str) -> list[dict]:
    """The free-standing comment paragraphs of a scenario TOML, each with the section it precedes.

    The file's opening paragraph is ``section`` "" ; a paragraph just before ``[controller]``
    is ``section`` "controller".
    """
    notes: list[dict] = []
    block: list[str] = []
    for raw in text.splitlines():
        stripped = raw.strip()
        if stripped.startswith("#"):
            block.append(stripped.lstrip("#").strip())
            continue
        if block:
            line, _ = _split_comment(stripped)
            section = line.strip().strip("[] ") if line.strip().startswith("[") else ""
            notes.append({"section": section, "text": " ".join(x for x in block if x)})
            block = []
    if block:
        notes.append({"section": "", "text": " ".join(x for x in block if x)})
    return notes



def _split_comment(line: str) -> tuple[str, str]:
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[:i], line[i + 1:].strip()
    return line, ""



def scenario_text(source: str | os.PathLike) -> str | None:
    """The text of a scenario file or shipped scenario name; None when ``source`` is neither."""
    path = Path(source)
    if path.is_file():
        return path.read_text(encoding="utf-8")
    candidate = resources.files("fosmc") / "scenarios" / f"{source}.toml"
    return candidate.read_text(encoding="utf-8") if candidate.is_file() else None



def _format_value(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    return str(value)



def scenario_choices(scenario: Scenario, text: str | None, overrides: Mapping[str, Any] | None = None) -> list[dict]:
    """Every commented value of the scenario TOML: path, value used, and the reason given there."""
    if not text:
        return []
    rows = []
    overrides = dict(overrides or {})
    for path, reason in scenario_comments(text).items():
        try:
            value = get_path(scenario, path)
        except Exception:
            continue
        if path in ("name", "description"):
            continue
        if isinstance(value, dict):
            value = "(section)"  # a table: the reason covers the whole section
        note = " (quick mode)" if path in overrides else ""
        rows.append({"path": path, "value": _format_value(value) + note, "reason": reason})
    return rows
