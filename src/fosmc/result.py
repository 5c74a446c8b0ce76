"""The result of a simulation: named time series for B runs, with how each run ended.

Every recorded series is shaped ``(n_t, B, ...)``: time first, then the batch axis. A run
that stopped early (``success[b]`` False) holds NaN after the sample where it stopped.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["Result", "COMPONENT_UNITS", "SERIES_COMPONENTS", "SERIES_UNITS", "atomic_write_bytes", "atomic_write_text"]

#: Component labels of the standard series (a series absent here is labelled 0, 1, ...).
SERIES_COMPONENTS: dict[str, tuple[str, ...]] = {
    "x": ("x", "y", "theta", "v", "omega"),
    "chi": ("y", "theta"),
    "chi_dot": ("y", "theta"),
    "chi_d": ("y", "theta"),
    "chi_d_dot": ("y", "theta"),
    "chi_d_ddot": ("y", "theta"),
    "x_d": ("x",),
    "error": ("y", "theta"),
    "error_rate": ("y", "theta"),
    "u": ("y", "theta"),
    "tau": ("right", "left"),
    "tau_command": ("right", "left"),
    "tau_d": ("x", "y", "theta"),
    "r": ("y", "theta"),
    "frac": ("y", "theta"),
    "h_hat": ("y", "theta"),
    "weight_norm": (),
    "lateral_slip": (),  # the MuJoCo plant's contact series (fosmc.plants.mujoco)
    "wheel_slip": ("right", "left"),
    "traction": ("right", "left"),
    "normal_force": ("right", "left"),
    # the full-pose task (fosmc.pose)
    "pose_error": ("x", "y", "theta"),  # Kanayama's error in the robot frame
    "pose_d": ("x", "y", "theta"),  # the path's pose x_d, y_d, Θ_d
    "position_error": (),
    "cross_track": (),
    "nu_c": ("v", "omega"),  # the pose controllers' velocity command and error
    "nu_c_dot": ("v", "omega"),
    "e_nu": ("v", "omega"),
    "zeta": ("v", "omega"),  # pose_fosmc's ζ = ∫ e_ν
    "grip_used": ("right", "left"),
}

#: SI unit of each component of the standard series (in :data:`SERIES_COMPONENTS` order; one
#: entry for a scalar series). u = TᵀB τ is a generalised force in the chart: N along y (a
#: torque over a length, (τ_R + τ_L)/(r_w sin Θ)) and N·m about the heading; Ĥᵀξ (``h_hat``)
#: estimates a part of it. D^{α+1}χ̄ (``frac``) carries the order: m/s^(1+α), rad/s^(1+α).
COMPONENT_UNITS: dict[str, tuple[str, ...]] = {
    "x": ("m", "m", "rad", "m/s", "rad/s"),
    "chi": ("m", "rad"),
    "chi_dot": ("m/s", "rad/s"),
    "chi_d": ("m", "rad"),
    "chi_d_dot": ("m/s", "rad/s"),
    "chi_d_ddot": ("m/s²", "rad/s²"),
    "x_d": ("m",),
    "error": ("m", "rad"),
    "error_rate": ("m/s", "rad/s"),
    "u": ("N", "N·m"),
    "tau": ("N·m", "N·m"),
    "tau_command": ("N·m", "N·m"),
    "tau_d": ("N", "N", "N·m"),
    "r": ("m/s", "rad/s"),
    "frac": ("m/s^(1+α)", "rad/s^(1+α)"),
    "h_hat": ("N", "N·m"),
    "weight_norm": ("N | N·m",),  # the Frobenius norm of Ĥ, whose two columns are in N and N·m
    "lateral_slip": ("m/s",),
    "wheel_slip": ("m/s", "m/s"),
    "traction": ("1", "1"),
    "normal_force": ("N", "N"),
    "pose_error": ("m", "m", "rad"),
    "pose_d": ("m", "m", "rad"),
    "position_error": ("m",),
    "cross_track": ("m",),
    "nu_c": ("m/s", "rad/s"),
    "nu_c_dot": ("m/s²", "rad/s²"),
    "e_nu": ("m/s", "rad/s"),
    "zeta": ("m", "rad"),
    "grip_used": ("1", "1"),
}

#: Units of the standard series, for tables and axis labels (components joined by " | ").
SERIES_UNITS: dict[str, str] = {name: " | ".join(dict.fromkeys(units)) for name, units in COMPONENT_UNITS.items()}


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A reader never sees a half-written file: either the old content or the new.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The suffix is fosmc's own (fosmc.outdir.LEFTOVER_SUFFIX): a leftover of a killed write is told
    # from a user's file by it, and only such leftovers are ever tidied away.
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".fosmc-tmp", dir=path.parent)
    try:
        os.fchmod(fd, _FILE_MODE)  # mkstemp makes 0600; give what open() would give
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _paths(base: Path) -> tuple[Path, Path]:
    """``<stem>.npz`` and ``<stem>.json``, appending (a stem such as ``alpha_0.5`` keeps its dot)."""
    return base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")


def _json_default(obj: Any):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__} as JSON")


@dataclass(frozen=True)
class Result:
    """Named time series of B simulated runs.

    Parameters
    ----------
    t : (n_t,) array
        Sample times in s (the control grid).
    series : mapping of str to array
        Each array shaped ``(n_t, B, ...)``; see :data:`SERIES_COMPONENTS` for the
        standard names (``x``, ``chi``, ``error``, ``tau``, ``r``, ...). A series is also
        reachable as an attribute: ``result.error``.
    success : (B,) bool array
        Whether each run reached the final time.
    message : tuple of str
        One line per run saying how it ended (and when and why, for a failed run).
    controller : str
        Registry name of the controller that produced it.
    metadata : dict
        JSON-compatible description: the scenario(s), package version, seeds, integrator,
        fractional-derivative method and initial form, wall time.
    """

    t: np.ndarray
    series: Mapping[str, np.ndarray]
    success: np.ndarray
    message: tuple[str, ...]
    controller: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        success = np.atleast_1d(np.asarray(self.success, dtype=bool))
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "success", success)
        object.__setattr__(self, "message", tuple(self.message))
        object.__setattr__(self, "series", dict(self.series))
        if t.ndim != 1:
            raise ValueError(f"`t` must be 1-D, got shape {t.shape}")
        if len(self.message) != success.shape[0]:
            raise ValueError(f"`message` must hold one line per run ({success.shape[0]}), got {len(self.message)}")
        for name, values in self.series.items():
            if values.shape[:2] != (t.shape[0], success.shape[0]):
                raise ValueError(
                    f"series `{name}` must be shaped (n_t, B, ...) = ({t.shape[0]}, {success.shape[0]}, ...), "
                    f"got {values.shape}"
                )

    # ------------------------------------------------------------------ access
    def __getattr__(self, name: str) -> np.ndarray:
        series = self.__dict__.get("series", {})
        if name in series:
            return series[name]
        raise AttributeError(f"Result has no series or attribute `{name}` (series: {', '.join(sorted(series))})")

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.series[name]
        except KeyError:
            raise KeyError(f"no series `{name}` in this result (series: {', '.join(sorted(self.series))})") from None

    def __contains__(self, name: str) -> bool:
        return name in self.series

    @property
    def batch_size(self) -> int:
        """Number of runs B."""
        return int(self.success.shape[0])

    @property
    def all_success(self) -> bool:
        """True when every run reached the final time."""
        return bool(self.success.all())

    @property
    def dt(self) -> float:
        """The spacing of the recorded grid: h, or h·every when only every k-th sample was kept."""
        return float(self.t[1] - self.t[0]) if self.t.shape[0] > 1 else float("nan")

    def run(self, index: int) -> "Result":
        """The single run ``index`` as a Result with B = 1."""
        if not -self.batch_size <= index < self.batch_size:
            raise IndexError(f"`index` must lie in [-{self.batch_size}, {self.batch_size}), got {index}")
        index %= self.batch_size
        meta = dict(self.metadata)
        runs = meta.get("runs")
        if isinstance(runs, list) and len(runs) == self.batch_size:
            meta["runs"] = [runs[index]]
        return Result(
            t=self.t,
            series={k: v[:, index : index + 1] for k, v in self.series.items()},
            success=self.success[index : index + 1],
            message=(self.message[index],),
            controller=self.controller,
            metadata=meta,
        )

    def components(self, name: str) -> tuple[str, ...]:
        """Labels of the trailing components of series ``name``."""
        values = self[name]
        shape = values.shape[2:]
        labels = SERIES_COMPONENTS.get(name)
        size = int(np.prod(shape)) if shape else 0
        if labels is not None and len(labels) == size:
            return labels
        return tuple(str(i) for i in range(size))

    # ------------------------------------------------------------------ export
    def units(self, name: str) -> tuple[str, ...]:
        """SI unit of each component of series ``name`` (:data:`COMPONENT_UNITS`; "" when unknown)."""
        labels = self.components(name)
        units = COMPONENT_UNITS.get(name)
        if units is not None and len(units) == max(len(labels), 1):
            return units
        return ("",) * max(len(labels), 1)

    def _columns(self):
        """(series, component, column name, (n_t, B) values) of every series component."""
        n_t, B = self.t.shape[0], self.batch_size
        for name, values in self.series.items():
            flat = values.reshape(n_t, B, -1)
            labels = self.components(name) or ("",)
            for k, (label, unit) in enumerate(zip(labels, self.units(name))):
                column = f"{name}_{label}" if label else name
                yield name, label, f"{column} ({unit})" if unit else column, flat[:, :, k]

    def to_pandas(self):
        """A wide table with time as the index: one column per series component, SI unit in its name.

        Columns are named ``<series>_<component> (<unit>)`` (``error_y (m)``, ``tau_right (N·m)``;
        a scalar series ``weight_norm (N | N·m)``); the index is ``t (s)`` for one run, and
        (``run``, ``t (s)``) for a batch. :meth:`to_long` gives the tidy form.
        """
        import pandas as pd

        n_t, B = self.t.shape[0], self.batch_size
        data = {column: values.T.reshape(-1) for _, _, column, values in self._columns()}
        if B == 1:
            index = pd.Index(self.t, name="t (s)")
        else:
            index = pd.MultiIndex.from_arrays([np.repeat(np.arange(B), n_t), np.tile(self.t, B)], names=["run", "t (s)"])
        return pd.DataFrame(data, index=index)

    def to_long(self):
        """A long ("tidy") table: one row per (t, run, series, component), with the value and its unit.

        Columns ``t (s)``, ``run``, ``series``, ``component``, ``unit``, ``value``; the form a
        batch of runs takes in a plotting or grouping library (one column per quantity would
        multiply the columns by B). xarray is not a dependency of fosmc, so this, not a
        ``Dataset``, is the batch export.
        """
        import pandas as pd

        n_t, B = self.t.shape[0], self.batch_size
        parts = []
        for name, label, _, values in self._columns():
            unit = self.units(name)[self.components(name).index(label) if label else 0]
            parts.append(pd.DataFrame({
                "t (s)": np.tile(self.t, B), "run": np.repeat(np.arange(B), n_t),
                "series": name, "component": label, "unit": unit,
                "value": values.T.reshape(-1),
            }))
        if not parts:
            return pd.DataFrame(columns=["t (s)", "run", "series", "component", "unit", "value"])
        return pd.concat(parts, ignore_index=True)

    def save(self, path: str | os.PathLike) -> Path:
        """Save as ``<path>.npz`` (arrays) plus ``<path>.json`` (metadata), each written atomically.

        Returns the path of the ``.npz`` file. The JSON is written last, so a reader that
        finds it finds complete arrays.
        """
        import io

        base = Path(path)
        if base.suffix in (".npz", ".json"):
            base = base.with_suffix("")
        npz, js = _paths(base)
        buffer = io.BytesIO()
        arrays = {f"series__{k}": v for k, v in self.series.items()}
        np.savez_compressed(buffer, t=self.t, success=self.success, **arrays)
        atomic_write_bytes(npz, buffer.getvalue())
        meta = {
            "controller": self.controller,
            "message": list(self.message),
            "series": list(self.series),
            "metadata": self.metadata,
        }
        atomic_write_text(js, json.dumps(meta, indent=2, default=_json_default))
        return npz

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Result":
        """Load a result written by :meth:`save` (give either file, or the common stem)."""
        base = Path(path)
        if base.suffix in (".npz", ".json"):
            base = base.with_suffix("")
        npz, js = _paths(base)
        meta = json.loads(js.read_text(encoding="utf-8"))
        with np.load(npz) as data:
            series = {k: data[f"series__{k}"] for k in meta["series"]}
            return cls(
                t=data["t"],
                series=series,
                success=data["success"],
                message=tuple(meta["message"]),
                controller=meta["controller"],
                metadata=meta["metadata"],
            )
