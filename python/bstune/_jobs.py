"""tune and bench from Python: the command's own functions (RunTuneJob, RunBench), writing into
the directory given, or into a temporary one that is removed once its files are read back."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from typing import Any, Callable, Dict, Mapping, Optional, Union

from . import _bstune

PathLike = Union[str, os.PathLike]


def _table_of_text(text: str) -> Dict[str, Any]:
    """A CSV's columns (after its '#' lines): float64 arrays where every cell is a number (or
    empty / nan), else lists of strings."""
    import csv

    import numpy as np

    rows = list(csv.reader(l for l in text.splitlines() if l.strip() and not l.startswith("#")))
    header, body = rows[0], rows[1:]
    out: Dict[str, Any] = {}
    for i, name in enumerate(header):
        cells = [r[i] if i < len(r) else "" for r in body]
        try:
            out[name] = np.array([float(c) if c not in ("", "null") else np.nan for c in cells])
        except ValueError:
            out[name] = cells
    return out


def _table(path: str) -> Dict[str, Any]:
    """_table_of_text of the file at `path`."""
    with open(path, newline="") as f:
        return _table_of_text(f.read())


class TuneResult:
    """A tuning run: ``gains`` (GAINS.json's gains block, or a tuned baseline's controller),
    ``cost`` (the tuned cost on the tuning set), ``breakdown`` (its terms), ``history``
    (GAINS_history.csv's columns as arrays), ``data`` (all of GAINS.json), ``interrupted``
    (stopped by Ctrl-C: the best gains so far), ``files`` (kept when ``out`` was given),
    ``warnings``, ``restarts`` (GAINS.json's restarts block: each restart's seed, start, best cost
    and gains, and the spread of the best costs; one entry without restarts)."""

    def __init__(self, data: dict, history: Dict[str, Any], info: dict, files):
        self.data = data
        self.restarts = data.get("restarts", {})
        self.gains = data.get("gains", data.get("controller"))
        tuned = data.get("cost", {}).get("tuned", data.get("cost", {}))
        self.breakdown = tuned if isinstance(tuned, dict) else {}
        self.cost = self.breakdown.get("total") if isinstance(self.breakdown, dict) else None
        self.history = history
        self.interrupted = bool(info.get("interrupted"))
        self.warnings = list(info.get("warnings", []))
        self.files = files

    def __repr__(self):
        return "<bstune.TuneResult cost=%r%s>" % (self.cost, " interrupted" if self.interrupted else "")


def tune(job: PathLike, out: Optional[PathLike] = None, threads: int = 0,
         progress: Optional[Callable[[dict], Any]] = None, *, seed: int = 0,
         restarts: Optional[int] = None, max_evals: Optional[int] = None, max_time: Optional[float] = None,
         validate: bool = False, pareto: bool = False, plots: bool = False,
         no_limit: bool = False, resume: bool = False) -> TuneResult:
    """Runs a tuning JOB.json as ``bstune tune JOB --out GAINS.json`` does, and returns a
    TuneResult.

    out: GAINS.json (its history and, with plots, the figures beside it); None: a temporary
      directory, removed after its files are read.
    threads: 0 = all cores. progress: called with a dict per evaluation (evaluation, budget,
      phase, elapsed_s, eta_s, cost and best: total, tracking, effort, noise, chatter,
      saturation), on the calling thread (each ṡ₂d source of the job counts its evaluations
      from 1); an exception it raises stops the run and is raised.
    The keyword options are the command's flags of the same names: seed, restarts (None: the
    job's algorithm.restarts), max_evals (per restart), max_time [s], validate, pareto, plots,
    no_limit, resume.
    The stage lines the command prints ("tuning 21 runs …") go to the logger "bstune" (INFO);
    the job's and the run's warnings to warnings.warn.
    Ctrl-C (KeyboardInterrupt) stops the run as the command's first Ctrl-C does: GAINS.json
    holds the best gains so far, and the KeyboardInterrupt raised carries that TuneResult as
    its ``result``. The GIL is released while the run works.
    """
    if restarts is not None and not 1 <= int(restarts) <= 100:
        raise ValueError("restarts: must be in 1..100 (%r)" % (restarts,))
    tmp = None if out is not None else tempfile.mkdtemp(prefix="bstune-tune-")
    gains_path = os.fspath(out) if out is not None else os.path.join(tmp, "GAINS.json")
    _bstune._take_model_error()
    try:
        info = _bstune._tune(os.fspath(job), gains_path, int(threads), int(seed),
                             0 if restarts is None else int(restarts), -1 if max_evals is None else int(max_evals),
                             -1.0 if max_time is None else float(max_time), bool(validate),
                             bool(pareto), bool(plots), bool(no_limit), bool(resume), progress)
        with open(gains_path) as f:
            data = json.load(f)
        stem = os.path.splitext(gains_path)[0]
        history = _table(stem + "_history.csv")
        result = TuneResult(data, history, info, None if tmp else info["files"])
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    error = _bstune._take_model_error()
    if error is not None:
        raise RuntimeError(error)
    import warnings

    for w in list(info.get("job_warnings", [])) + list(info.get("warnings", [])):
        warnings.warn(w, stacklevel=2)
    if info.get("keyboard_interrupt"):
        e = KeyboardInterrupt("tune stopped by Ctrl-C; the best gains so far are on .result")
        e.result = result
        raise e
    return result


class BenchResult:
    """A bench sweep: ``metrics`` (metrics.csv's columns: numbers as arrays, names as lists),
    ``paired`` (paired.csv's: each controller against the job's reference, per metric),
    ``frame`` (the same as a pandas DataFrame where pandas is installed, else None), ``report``
    (report.md's text), ``controllers``, ``notes``, ``files`` (kept when ``out`` was given)."""

    def __init__(self, metrics, report: str, info: dict, files):
        self.metrics = metrics
        try:
            import pandas  # noqa: F401

            self.frame = pandas.DataFrame(metrics)
        except ImportError:
            self.frame = None
        self.report = report
        self.controllers = list(info.get("controllers", []))
        self.notes = list(info.get("notes", []))
        self.files = files

    def __repr__(self):
        return "<bstune.BenchResult %d controllers>" % len(self.controllers)


def bench(job: PathLike, out: Optional[PathLike] = None, gains: Optional[Mapping[str, PathLike]] = None,
          threads: int = 0, *, plots: bool = False, no_limit: bool = False,
          resume: bool = False) -> BenchResult:
    """Runs a BENCH.json as ``bstune bench BENCH --out DIR`` does, and returns a BenchResult.

    out: the output directory (None: a temporary one, removed after its files are read).
    gains: {controller name: GAINS.json} replacing a controller's tuned gains (``--gains``).
    threads: 0 = all cores. plots, no_limit, resume: the command's flags.
    """
    tmp = None if out is not None else tempfile.mkdtemp(prefix="bstune-bench-")
    directory = os.fspath(out) if out is not None else tmp
    try:
        pairs = [(str(k), os.fspath(v)) for k, v in (gains or {}).items()]
        info = _bstune._bench(os.fspath(job), directory, int(threads), pairs, bool(plots),
                              bool(no_limit), bool(resume))
        metrics = _table(os.path.join(directory, "metrics.csv"))
        paired = _table(os.path.join(directory, "paired.csv"))
        with open(os.path.join(directory, "report.md")) as f:
            report = f.read()
        result = BenchResult(metrics, report, info, None if tmp else info["files"])
        result.paired = paired
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return result


def export_fmu(gains: Optional[PathLike] = None, *, scenario: PathLike, out: PathLike,
               fmi_version: int = 2, binary: Optional[PathLike] = None) -> dict:
    """Writes the scenario's controller (with the gains of a GAINS.json) as an FMI 2.0 or 3.0
    co-simulation FMU, as ``bstune export-fmu GAINS --scenario S --out FMU`` does; returns the
    controller's kind and its numbers of inputs, outputs and parameters (docs/fmi.md).

    binary: the generic controller binary (default: this build's or the installed one).
    Raises ConfigError naming the file and the field.
    """
    if fmi_version not in (2, 3):
        raise ValueError("fmi_version: expected 2 or 3, got %r" % (fmi_version,))
    return _bstune._export_fmu(os.fspath(scenario), os.fspath(gains) if gains else "",
                               os.fspath(out), int(fmi_version),
                               os.fspath(binary) if binary else "")
