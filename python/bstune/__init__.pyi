# Type stub of the package bstune for editors and type checkers (the signatures of
# python/bstune/*.py; tests/python/test_stub.py checks that it names every public name).
import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

PathLike = Union[str, os.PathLike]
Config = Union[PathLike, Mapping[str, Any]]
Table = Any  # a LOG.csv path, a pandas DataFrame, or a dict of 1-D arrays

__version__: str

class ConfigError(ValueError): ...
class DataError(ConfigError): ...

class Model:
    n: int
    r: int
    num_w: int
    def describe(self) -> str: ...
    def evaluate(self, x: Sequence[float], w: Optional[Sequence[float]] = ..., t: float = ...) -> tuple: ...

class SimulateResult:
    metrics: Dict[str, Any]
    summary: Dict[str, Any]
    status: str
    trace: Optional[Dict[str, np.ndarray]]
    warnings: List[str]
    run_time_s: float

class IdentifiedModel:
    coefficients: Dict[str, float]
    std: Dict[str, float]
    physical: Dict[str, float]
    physical_std: Dict[str, float]
    fit_percent: Dict[str, List[float]]
    residuals: Dict[str, Dict[str, str]]
    warnings: List[str]
    vx: float
    report: str
    data: Dict[str, Any]
    def to_json(self) -> str: ...
    def save(self, path: PathLike) -> None: ...

class TuneResult:
    gains: Dict[str, Any]
    cost: float
    breakdown: Dict[str, Any]
    history: Dict[str, Any]
    data: Dict[str, Any]
    interrupted: bool
    files: Optional[List[str]]
    warnings: List[str]
    restarts: Dict[str, Any]

class BenchResult:
    metrics: Dict[str, Any]
    paired: Dict[str, Any]
    frame: Any
    report: str
    controllers: List[str]
    notes: List[str]
    files: Optional[List[str]]

def simulate(scenario: Config, gains: Optional[PathLike] = ..., trace: bool = ..., seed: int = ...,
             mode: Optional[str] = ..., no_limit: bool = ..., threads: int = ...,
             plant: Union[None, Model, str] = ...) -> SimulateResult: ...
def log(maneuver: Config, seed: int = ...) -> Dict[str, np.ndarray]: ...
def identify(logs: Union[Table, Sequence[Table]], validate: Optional[Union[Table, Sequence[Table]]] = ...,
             mode: str = ..., vehicle: Optional[PathLike] = ..., columns: Union[None, str, Mapping[str, str]] = ...,
             *, brake_lag: Union[str, float] = ..., intersample: Any = ..., no_offsets: bool = ...,
             constant_coefficients: bool = ..., huber: bool = ..., ceres_covariance: bool = ...,
             segment_s: float = ..., cluster_s: float = ..., input_noise_replicates: int = ...,
             max_lateral_acceleration: float = ..., steering_ratio: float = ...,
             threads: int = ...) -> IdentifiedModel: ...
def tune(job: PathLike, out: Optional[PathLike] = ..., threads: int = ...,
         progress: Optional[Callable[[Dict[str, Any]], Any]] = ..., *, seed: int = ...,
         restarts: Optional[int] = ..., max_evals: Optional[int] = ..., max_time: Optional[float] = ..., validate: bool = ...,
         pareto: bool = ..., plots: bool = ..., no_limit: bool = ..., resume: bool = ...) -> TuneResult: ...
def export_fmu(gains: Optional[PathLike] = ..., *, scenario: PathLike, out: PathLike,
               fmi_version: int = ..., binary: Optional[PathLike] = ...) -> Dict[str, Any]: ...
def bench(job: PathLike, out: Optional[PathLike] = ..., gains: Optional[Mapping[str, PathLike]] = ...,
          threads: int = ..., *, plots: bool = ..., no_limit: bool = ..., resume: bool = ...) -> BenchResult: ...

def PaperExample81(a3: float = ..., a4: float = ...) -> Model: ...
def LateralModel(model: Union[PathLike, Mapping[str, float]], vx: Optional[float] = ...) -> Model: ...
def PythonModel(name: str, n: int, r: int, a: Sequence[float], f_r: Callable[..., float],
                f_n: Callable[..., float], g: Callable[..., float], num_w: int = ...,
                jacobian: Optional[Callable[..., tuple]] = ...) -> Model: ...

def PythonPlant(name: str, num_states: int, dxdt: Callable[..., Sequence[float]],
                num_outputs: Optional[int] = ..., output: Optional[Callable[..., Sequence[float]]] = ...,
                num_w: int = ..., state_names: Optional[Sequence[str]] = ...) -> None: ...

class Controller:
    model: Model
    def __init__(self, model: Model, gains: Any = ..., period_s: float = ..., u_min: float = ...,
                 u_max: float = ..., rate_max: float = ...) -> None: ...
    def reset(self) -> None: ...
    def step(self, t: float, x: Sequence[float], w: Optional[Sequence[float]] = ...,
             w_dot: Optional[Sequence[float]] = ..., y_d: Optional[Sequence[float]] = ...) -> Dict[str, Any]: ...

class LateralKalman:
    def __init__(self, model: Union[PathLike, Mapping[str, float]], vx: Optional[float] = ..., **options: Any) -> None: ...
    def reset(self) -> None: ...
    def step(self, **sample: Any) -> Dict[str, Any]: ...
