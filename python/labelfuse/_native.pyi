"""Type stubs of labelfuse's Rust module (``labelfuse._native``)."""

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, os.PathLike]
_F64 = npt.NDArray[np.float64]

class Scenario:
    """A scenario: models, filter and fusion parameters, targets and seed."""

    @staticmethod
    def from_toml(source: _Path, **overrides: Any) -> "Scenario":
        """From a file's path or its TOML text; each keyword replaces (a
        dict: is laid over) the top-level key of that name."""
    @property
    def name(self) -> str: ...
    @property
    def scans(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def runs(self) -> int: ...
    @property
    def period(self) -> float: ...
    @property
    def sensors(self) -> List[int]: ...
    @property
    def synchronous(self) -> bool: ...
    @property
    def motion(self) -> Dict[str, Any]: ...
    def measurement(self, id: int) -> str:
        """"position" or "range_bearing"."""
    def sensor_model(self, id: int) -> Dict[str, Any]: ...

class Tracks:
    """Tracks at one scan: a posterior, its estimates, or a fusion's."""

    def __len__(self) -> int: ...
    @property
    def labels(self) -> npt.NDArray[np.int64]:
        """(n, 2): birth scan and index; -1 for PHD components."""
    @property
    def ids(self) -> List[Optional[str]]:
        """Labels as "k:i"."""
    @property
    def r(self) -> _F64:
        """(n,): existence probabilities (a PHD component's weight)."""
    @property
    def mean(self) -> _F64:
        """(n, 4): [px, py, vx, vy], each track's heaviest component's mean."""
    @property
    def cov(self) -> _F64:
        """(n, 4, 4): its covariance."""
    @property
    def sources(self) -> List[List[Tuple[str, int, Tuple[int, int]]]]:
        """A fusion's contributors per track: (kind, id, (k, i))."""
    @property
    def sensor(self) -> Optional[int]: ...
    @property
    def scan(self) -> int: ...
    @property
    def time(self) -> float: ...
    @property
    def kind(self) -> str:
        """"lmb", "phd" or "estimates"."""
    def estimates(self) -> "Tracks":
        """What labelfuse reports of them (the estimate threshold's rule)."""

class LmbFilter:
    """One sensor's labeled multi-Bernoulli filter."""

    def __init__(self, scenario: Union[Scenario, _Path], sensor: int = 1) -> None: ...
    def step(self, time: float, z: _F64) -> Tracks:
        """One scan at ``time`` (s) with reports ``z`` (n, 2) float64."""
    def posterior(self) -> Tracks: ...
    def posterior_at(self, time: float) -> Tracks: ...
    def estimates(self) -> Tracks: ...
    @property
    def scan(self) -> int: ...
    @property
    def sensor(self) -> int: ...

class PhdFilter:
    """One sensor's GM-PHD filter."""

    def __init__(self, scenario: Union[Scenario, _Path], sensor: int = 1) -> None: ...
    def step(self, time: float, z: _F64) -> Tracks: ...
    def estimates(self) -> Tracks: ...
    @property
    def scan(self) -> int: ...
    @property
    def sensor(self) -> int: ...

class Consensus:
    """A fusion scan after scan, with persistent consensus labels."""

    def __init__(self, method: str = "gci-lsm", weights: Optional[Sequence[float]] = None) -> None: ...
    def step(self, inputs: Sequence[Tracks]) -> Tracks: ...
    @property
    def method(self) -> str: ...

class MeasurementFeed:
    """Publishes scans to a running network's sensors fed by their service."""

    def __init__(self, network_file: _Path, sensors: Optional[Sequence[int]] = None, name: str = "python") -> None: ...
    def wait_for_sensors(self, timeout: float = 30.0) -> bool: ...
    def publish(self, sensor: int, scan: int, time: float, z: _F64) -> None: ...
    def finish(self, timeout: float = 10.0) -> None: ...
    @property
    def sensors(self) -> List[int]: ...
    @property
    def scans(self) -> int: ...
    def __enter__(self) -> "MeasurementFeed": ...
    def __exit__(self, *args: object) -> bool: ...

def fuse(inputs: Sequence[Tracks], method: str = "gci-lsm", weights: Optional[Sequence[float]] = None) -> Tracks:
    """One scan's fusion by gci-lsm, gci-lmb, gci-gmb or gci-phd."""

def ospa(x: _F64, y: _F64, p: float = 1.0, c: float = 100.0) -> float:
    """OSPA between (n, 2) and (m, 2) positions."""

def ospa2(x: _F64, y: _F64, window: int = 10, p: float = 1.0, c: float = 100.0) -> _F64:
    """OSPA(2) per scan between (scans, tracks, 2) arrays, NaN where absent."""

def _simulate(
    config: Any, methods: Optional[str], runs: Optional[int], seed: Optional[int], lag: Optional[int], out: Optional[str]
) -> Dict[str, str]: ...
def _track(recording: str, config: Any, methods: Optional[str], lag: Optional[int], out: Optional[str]) -> Dict[str, str]: ...
def _read_consensus(path: str) -> List[str]: ...
def _rust_step_seconds(scenario: Any, sensor: int, scans: Sequence[Tuple[float, _F64]], repeats: int) -> float: ...
def export(config: Union[Scenario, _Path], out: _Path, run: int = 0, seed: Optional[int] = None) -> None:
    """Run ``run`` simulated and written as a recording, as ``labelfuse export``."""
def read_scans(recording: _Path, config: Union[Scenario, _Path], sensor: int = 1) -> List[Tuple[float, _F64]]:
    """One sensor's scans of a recording as ``labelfuse track`` reads them: (time, z) per scan."""
