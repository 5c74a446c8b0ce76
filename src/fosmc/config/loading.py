"""Loading scenarios: a shipped one by name, a TOML file, or a dict, each validated into a Scenario."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from fosmc.config.errors import too_deep
from fosmc.config.paths import apply_overrides
from fosmc.config.rules import MAX_DEPTH, MAX_NAME, ScenarioError, nesting_depth
from fosmc.config.schema import Scenario

__all__ = ["parse_scenario", "shipped_scenarios", "load_scenario"]


def parse_scenario(data: dict, *, source: str = "") -> Scenario:
    """Validate a dict (parsed TOML) into a :class:`Scenario`; raise :class:`ScenarioError`."""
    if not isinstance(data, dict):
        raise ScenarioError(f"invalid scenario{f' {source}' if source else ''}: must be a table of settings, "
                            f"got {type(data).__name__}")
    if nesting_depth(data, MAX_DEPTH) > MAX_DEPTH:
        too_deep(source)
    return Scenario.from_dict(data, source)


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("fosmc") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(source: str | Path) -> Scenario:
    """Load a scenario from a TOML file, or a shipped scenario by name (``"paper"``).

    A file whose ``name`` is a shipped scenario's (a copy made with ``fosmc scenarios show
    paper > mine.toml`` and left so) is named after the file (``mine``): its results must not
    be titled as the shipped scenario's, whose values they may no longer have. A file saved
    under the shipped name (``paper.toml``) keeps it.

    Raises
    ------
    ScenarioError
        If the file is missing or malformed, or a value is invalid; the message names the
        field (dotted path) and the bad value.
    """
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        folder = resources.files("fosmc") / "scenarios"
        candidate = folder / f"{source}.toml"
        if not candidate.is_file():
            raise ScenarioError(
                f"`scenario` {str(source)!r} is neither a file nor a shipped scenario ({', '.join(shipped_scenarios())})"
            )
        raw, label = candidate.read_bytes(), f"{source!r} (shipped)"
    else:
        if not path.exists():
            raise ScenarioError(f"`scenario` file {str(path)!r} does not exist")
        if not path.is_file():
            raise ScenarioError(f"`scenario` {str(path)!r} is not a file")
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ScenarioError(f"`scenario` file {str(path)!r} cannot be read: {exc.strerror or exc}") from None
        label = str(path)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"`scenario` {label} is not UTF-8 text (TOML must be): byte 0x{raw[exc.start]:02x} at "
                            f"position {exc.start}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"`scenario` {label} is not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ScenarioError(f"`scenario` {label} nests arrays or tables too deeply to read (the schema needs "
                            f"4 levels)") from None
    waypoint_file = ((data.get("reference") or {}).get("path") or {}) if isinstance(data.get("reference"), dict) else {}
    if isinstance(waypoint_file, dict) and isinstance(waypoint_file.get("file"), str) and path.exists():
        # a plane path's waypoint CSV named relative to the scenario file
        waypoint_file["file"] = str((path.parent / waypoint_file["file"]).resolve())
    scenario = parse_scenario(data, source=label)
    if not label.endswith("(shipped)") and scenario.name != path.stem and scenario.name in shipped_scenarios():
        stem = "".join(c if c.isprintable() else "_" for c in path.stem)[:MAX_NAME] or "custom"
        scenario = apply_overrides(scenario, {"name": stem})
    return scenario

