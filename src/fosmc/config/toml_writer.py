"""The TOML writer: a scenario dict back to text (``fosmc scenarios show``, the tuned gain tables)."""

from __future__ import annotations

__all__ = ["to_toml"]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as a TOML value")


def to_toml(data: dict, prefix: str = "") -> str:
    """TOML text of a JSON-compatible dict (tables, arrays of tables, scalars, lists) that tomllib reads back equal."""
    scalars, tables, arrays = [], [], []
    for key, value in data.items():
        if value is None:
            continue
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            arrays.append((key, value))
        else:
            scalars.append(f"{key} = {_toml_value(value)}")
    out = []
    if scalars:
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(scalars)
        out.append("")
    for key, value in tables:
        out.append(to_toml(value, f"{prefix}.{key}" if prefix else key))
    for key, items in arrays:
        name = f"{prefix}.{key}" if prefix else key
        for item in items:
            out.append(f"[[{name}]]")
            out.extend(f"{k} = {_toml_value(v)}" for k, v in item.items() if v is not None)
            out.append("")
    return "\n".join(out)

