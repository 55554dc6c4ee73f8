"""bstune from Python: the workflows of the command line with Python values in and out.

Every function calls the C++ libraries that the ``bstune`` command calls (one implementation):

- ``simulate(scenario, ...)``: one closed-loop run; metrics, summary and the trace as numpy
  arrays (views of the run's own rows, no copy).
- ``log(maneuver, ...)``: the truth vehicle's log as a dict of numpy arrays.
- ``identify(logs, ...)``: the lateral model (83) from paths, pandas DataFrames or dicts of arrays.
- ``tune(job, ...)``: a tuning job; its gains, cost, breakdown and history.
- ``bench(job, ...)``: a benchmark sweep; its metrics table.
- ``export_fmu(gains, scenario=..., out=...)``: the controller as an FMI 2.0 or 3.0 FMU.
- ``Controller``: the paper's controller as a real-time object, stepped by your own loop.

Errors are exceptions with the command's message: ``ConfigError`` (a file, dict or option, with
the field), ``DataError`` (a log: its file, line and column), ``ValueError`` for a bad argument.
SI units throughout (docs/formats.md). Guide: docs/python.md.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
import warnings as _warnings
from typing import Any, Dict, List, Mapping, Optional, Union

from . import _bstune

__version__ = _bstune.__version__
ConfigError = _bstune.ConfigError
DataError = _bstune.DataError
Model = _bstune.Model

__all__ = [
    "simulate", "log", "identify", "tune", "bench", "export_fmu", "Controller", "PaperExample81",
    "LateralModel", "LateralKalman", "PythonModel", "PythonPlant", "SimulateResult", "IdentifiedModel", "TuneResult", "BenchResult",
    "ConfigError", "DataError", "Model", "__version__",
]

PathLike = Union[str, os.PathLike]


def _config(value: Union[PathLike, Mapping[str, Any]], what: str):
    """(name, text) of a JSON config given as a path or a dict ("" text: read the file)."""
    if isinstance(value, Mapping):
        return "<%s dict>" % what, json.dumps(value)
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value), ""
    raise ValueError("%s: expected a path or a dict, got %s" % (what, type(value).__name__))


# ---------------------------------------------------------------------------------------------
# simulate


class SimulateResult:
    """One run: ``metrics`` (summary.json's metrics), ``summary`` (all of summary.json),
    ``status`` ("completed" or "diverged"), ``trace`` (trace.csv's columns as 1-D float64
    arrays, read-only views of the run's rows; None with trace=False), ``warnings`` and
    ``run_time_s`` (the run itself, in seconds)."""

    def __init__(self, summary: dict, trace, warnings: List[str], run_time_s: float):
        self.summary = summary
        self.metrics = summary.get("metrics", {})
        self.status = summary.get("status")
        self.trace = trace
        self.warnings = warnings
        self.run_time_s = run_time_s

    def __repr__(self):
        return "<bstune.SimulateResult %s, e1_max_abs=%r>" % (self.status, self.metrics.get("e1_max_abs"))


def _raise_model_error() -> None:
    """Raises the first error a PythonModel's callable raised during the last workflow."""
    error = _bstune._take_model_error()
    if error is not None:
        raise RuntimeError(error)


def simulate(scenario: Union[PathLike, Mapping[str, Any]], gains: Optional[PathLike] = None,
             trace: bool = True, seed: int = 0, mode: Optional[str] = None,
             no_limit: bool = False, threads: int = 0, plant: Any = None) -> SimulateResult:
    """Runs a SCENARIO.json (a path, or the same configuration as a dict) as ``bstune simulate``
    does, and returns a SimulateResult instead of writing files.

    gains: a GAINS.json replacing the scenario's gains (or a tuned baseline's controller).
    trace: record the trace (False: the metrics alone, as a tuning evaluation).
    seed: the measurement-noise seed replacing the scenario's (0 keeps it).
    mode: "sampled" or "continuous", replacing timing.mode (None keeps it).
    no_limit: allow more than 1e8 plant steps. threads: for the run (0 = all cores).
    plant: a PythonModel replacing the scenario's plant (and, where the scenario gives no model
    of its own, the controller's model), or the name of a PythonPlant (whose dxdt holds the
    disturbances: the scenario's plant block becomes the controller's model where it gives none,
    and its "disturbances" are dropped).
    Relative paths inside a dict are relative to the working directory.
    Raises ConfigError naming the file or dict and the field.
    """
    if mode not in (None, "sampled", "continuous"):
        raise ValueError("mode: expected 'sampled' or 'continuous', got %r" % (mode,))
    name, text = _config(scenario, "scenario")
    if plant is not None:
        if text:
            config = json.loads(text)
        else:
            with open(name) as f:
                config = json.load(f)
        if isinstance(plant, str):  # a PythonPlant: the scenario's plant becomes the model
            config.setdefault("model", config.get("plant"))
            config.pop("disturbances", None)  # (inside its dxdt)
        config["plant"] = {"type": "python", "name": _registered_name(plant)}
        text = json.dumps(config)
    _bstune._take_model_error()
    summary, columns, warns, seconds = _bstune._simulate(
        name, text, os.fspath(gains) if gains is not None else "", int(seed), mode or "",
        bool(trace), bool(no_limit), int(threads))
    _raise_model_error()
    for w in warns:
        _warnings.warn(w, stacklevel=2)
    return SimulateResult(json.loads(summary), columns, warns, seconds)


def _registered_name(model) -> str:
    if isinstance(model, str):
        return model
    d = model.describe()
    if not d.startswith('python "'):
        raise ValueError("plant: expected a bstune.PythonModel, got %s" % d)
    return d[len('python "'):-1]


# ---------------------------------------------------------------------------------------------
# log


def log(maneuver: Union[PathLike, Mapping[str, Any]], seed: int = 0) -> Dict[str, Any]:
    """Drives the truth vehicle through a MANEUVER.json (a path or a dict), as ``bstune log``
    does, and returns the log's columns (the DESIGN log schema: t, vx, delta, psi_dot_des, F_bs,
    e1 … e4, e1_true …, yaw_rate, ay, c0 … c3, bank, steering_wheel) as float64 arrays.
    seed: the sensor-noise seed replacing the maneuver's (0 keeps it)."""
    name, text = _config(maneuver, "maneuver")
    csv_text, _, _ = _bstune._log(name, text, int(seed))
    return _table_of_text(csv_text)


# ---------------------------------------------------------------------------------------------
# identify


def _csv_of_table(table: Any, name: str) -> str:
    """A DataFrame or a dict of 1-D arrays as CSV text, every number in round-trip digits (so
    the same log as its CSV gives the same model)."""
    if hasattr(table, "columns") and hasattr(table, "to_numpy"):  # a pandas DataFrame
        columns = [str(c) for c in table.columns]
        arrays = [table[c].to_numpy(dtype=float) for c in table.columns]
    elif isinstance(table, Mapping):
        columns = [str(c) for c in table.keys()]
        arrays = [list(map(float, v)) for v in table.values()]
    else:
        raise ValueError("%s: a log is a path, a pandas DataFrame or a dict of arrays" % name)
    lengths = {len(a) for a in arrays}
    if len(lengths) > 1:
        raise ValueError("%s: the columns have different lengths %s" % (name, sorted(lengths)))
    out = io.StringIO()
    out.write(",".join(columns) + "\n")
    for row in zip(*arrays):
        out.write(",".join(repr(float(v)) for v in row) + "\n")  # nan, inf as the CSV has them
    return out.getvalue()


def _log_items(logs: Any, what: str) -> List[tuple]:
    if logs is None:
        return []
    if isinstance(logs, (str, os.PathLike, Mapping)) or hasattr(logs, "to_numpy"):
        logs = [logs]
    items = []
    for i, l in enumerate(logs):
        if isinstance(l, (str, os.PathLike)):
            items.append((os.fspath(l), None))
        else:
            name = "%s_%d" % (what, i + 1)
            items.append((name, _csv_of_table(l, name)))
    return items


def _columns_spec(columns: Any) -> str:
    if columns is None:
        return ""
    if isinstance(columns, str):
        return columns
    if isinstance(columns, Mapping):  # {"delta": "steer_deg:deg", ...}
        return ", ".join("%s=%s" % (k, v) for k, v in columns.items())
    raise ValueError("columns: a --columns string or a dict from schema names to 'column:unit'")


class IdentifiedModel:
    """An identified model (83): ``coefficients`` (11, by name), ``std`` (their standard
    deviations; NaN where not identifiable), ``physical`` and ``physical_std`` (C_f, C_r, I_z in
    grey-box mode, else empty), ``fit_percent`` (by log: e1 … e4 [%]), ``residuals`` (by log and
    output: the residual test's verdict, e.g. ``residuals[log]["e1"] == "white"``; MODEL.json's
    ``fit_percent[].residuals`` in ``data`` holds the correlations), ``warnings``, ``vx`` [m/s],
    ``data`` (all of MODEL.json as a dict),
    ``report`` (MODEL_report.md's text), ``to_json()`` (MODEL.json's text) and ``save(path)``."""

    def __init__(self, model_json: str, report: str, warnings: List[str]):
        self._json = model_json
        self.report = report
        self.warnings = warnings
        j = json.loads(model_json)
        self.data = j
        nan = float("nan")
        self.coefficients = {k: (nan if v is None else v) for k, v in j.get("coefficients", {}).items()}
        self.std = {k: (nan if v is None else v) for k, v in j.get("std", {}).items()}
        self.physical = {k: (nan if v is None else v) for k, v in (j.get("physical") or {}).items()}
        self.physical_std = {k: (nan if v is None else v)
                             for k, v in (j.get("physical_std") or {}).items()}
        self.vx = j.get("vx")
        self.fit_percent = {f["log"]: [nan if f.get(k) is None else f[k] for k in ("e1", "e2", "e3", "e4")]
                            for f in j.get("fit_percent", [])}
        self.residuals = {f["log"]: {k: f["residuals"][k]["verdict"] for k in ("e1", "e2", "e3", "e4")}
                          for f in j.get("fit_percent", []) if "residuals" in f}

    def to_json(self) -> str:
        """MODEL.json's text, as `bstune identify` writes it."""
        return self._json

    def save(self, path: PathLike) -> None:
        """Writes MODEL.json (atomically: a temporary beside it, renamed into place)."""
        path = os.fspath(path)
        d = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp", dir=d)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(self._json)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def __repr__(self):
        return "<bstune.IdentifiedModel vx=%r m/s>" % self.vx


def identify(logs: Any, validate: Any = None, mode: str = "grey-box",
             vehicle: Optional[PathLike] = None, columns: Any = None, *,
             brake_lag: Union[str, float] = "estimate", intersample: Any = None,
             no_offsets: bool = False, constant_coefficients: bool = False, huber: bool = False,
             ceres_covariance: bool = False, segment_s: float = 2.0, cluster_s: float = 5.0,
             input_noise_replicates: int = 16, max_lateral_acceleration: float = math.inf,
             steering_ratio: float = 0.0, threads: int = 1) -> IdentifiedModel:
    """Identifies eq. (83) from logs as ``bstune identify`` does, and returns the model.

    logs, validate: estimation and validation logs, each a LOG.csv path, a pandas DataFrame or
      a dict of 1-D arrays (a table is read exactly as its CSV would be).
    mode: "grey-box" (C_f, C_r, I_z; needs ``vehicle``) or "free" (the 11 coefficients).
    vehicle: VEHICLE.json (m, l_f, l_r, t_w).
    columns: the column map of ``--columns``: "delta=steer_deg:deg, vx=speed_kmh:km/h" or the
      same as a dict {"delta": "steer_deg:deg", ...}.
    The keyword options are the command's flags of the same names (``bstune identify --help``):
    brake_lag ("estimate", "vehicle" or seconds), intersample ({"delta": "zoh"} or a list of
    "NAME=KIND"), no_offsets, constant_coefficients, huber, ceres_covariance, segment_s [s],
    cluster_s [s], input_noise_replicates, max_lateral_acceleration [m/s²], steering_ratio
    (for a log with a steering_wheel column and no delta; 0: the vehicle's), threads.
    The method's warnings are also issued with warnings.warn. Raises DataError for a log that
    cannot be read, ConfigError for an invalid option or vehicle.
    """
    args = _bstune._IdentifyArgs()
    args.mode = mode
    args.vehicle = os.fspath(vehicle) if vehicle is not None else ""
    args.brake_lag = brake_lag if isinstance(brake_lag, str) else repr(float(brake_lag))
    if isinstance(intersample, Mapping):
        args.intersample = ["%s=%s" % kv for kv in intersample.items()]
    elif intersample is not None:
        args.intersample = list(intersample)
    args.no_offsets = bool(no_offsets)
    args.constant_coefficients = bool(constant_coefficients)
    numbers = {"segment_s": float(segment_s), "cluster_s": float(cluster_s),
               "input_noise_replicates": int(input_noise_replicates),
               "max_lateral_acceleration": float(max_lateral_acceleration),
               "steering_ratio": float(steering_ratio), "threads": int(threads)}
    model_json, report, warns, nothing = _bstune._identify(
        _log_items(logs, "log"), _log_items(validate, "validation"), _columns_spec(columns),
        args, numbers, bool(huber), bool(ceres_covariance))
    for w in warns:
        _warnings.warn(w, stacklevel=2)
    if nothing:
        _warnings.warn("nothing identified: no input was excited", stacklevel=2)
    return IdentifiedModel(model_json, report, list(warns))


# ---------------------------------------------------------------------------------------------
# tune and bench: the command's own function, into the directory given (or a temporary one)

from ._jobs import tune, bench, export_fmu, TuneResult, BenchResult, _table_of_text  # noqa: E402
from ._realtime import (  # noqa: E402
    Controller, LateralKalman, LateralModel, PaperExample81, PythonModel, PythonPlant)
