"""labelfuse inside Stone Soup: a ``Tracker`` that is one sensor's LMB
filter, a ``FusionTracker`` that is GCI-LSM over several sensors, and the
conversions between labelfuse's recordings and Stone Soup's types.

Both trackers take Stone Soup detectors and yield ``(time, tracks)`` as
Stone Soup's own trackers do; their ``Track``s hold the full 4-D Gaussian
in Stone Soup's state order ``(x, vx, y, vy)`` (labelfuse's is ``(px, py,
vx, vy)``), so that Stone Soup's models and metrics apply unchanged, and
their ids are the labels ``"k:i"`` (consensus labels for the fusion).

Times: labelfuse counts seconds; a Stone Soup timestamp ``t`` is
``(t - epoch).total_seconds()`` (microsecond resolution), with ``epoch``
by default :data:`EPOCH`, 1970-01-01T00:00:00 UTC (naive), the epoch of
the ISO 8601 times a recording may carry, so real data keeps its dates. A
simulated recording starts at 0 s: give :func:`read_recording` the
``epoch`` it should start at; the trackers take it from its detectors.

Stone Soup is an optional dependency: ``pip install "./python[stonesoup]"``.
"""

from __future__ import annotations

import csv
import datetime
import os
from dataclasses import dataclass, field
from typing import Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Set, Tuple, Union

import numpy as np

try:
    from stonesoup.base import Property
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.measurement.nonlinear import CartesianToBearingRange
    from stonesoup.tracker.base import Tracker as _StoneSoupTracker
    from stonesoup.tracker.base import _TrackerMixInNext
    from stonesoup.types.detection import Detection
    from stonesoup.types.groundtruth import GroundTruthPath, GroundTruthState
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
except ImportError as e:  # pragma: no cover - said once, with the fix
    raise ImportError(
        "labelfuse.stonesoup needs Stone Soup: pip install stonesoup (or \"./python[stonesoup]\")"
    ) from e

from . import Consensus, LmbFilter, Scenario, Tracks

#: The epoch of a recording's seconds, unless told otherwise.
EPOCH = datetime.datetime(1970, 1, 1)

#: labelfuse's state (px, py, vx, vy) in Stone Soup's order (x, vx, y, vy).
ORDER = [0, 2, 1, 3]


def seconds(time: datetime.datetime, epoch: datetime.datetime = EPOCH) -> float:
    """A Stone Soup timestamp as labelfuse's seconds since ``epoch``."""
    return (time - epoch).total_seconds()


def timestamp(t: float, epoch: datetime.datetime = EPOCH) -> datetime.datetime:
    """labelfuse's seconds ``t`` as a Stone Soup timestamp."""
    return epoch + datetime.timedelta(seconds=t)


def to_stonesoup(mean: np.ndarray, cov: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """A labelfuse state and covariance in Stone Soup's order."""
    m = np.asarray(mean, dtype=float)[ORDER]
    c = np.asarray(cov, dtype=float)[np.ix_(ORDER, ORDER)]
    return m, c


def states(tracks: Tracks, time: datetime.datetime) -> Dict[str, GaussianState]:
    """labelfuse tracks as Stone Soup Gaussian states at ``time``, by label."""
    out = {}
    for i, (name, mean, cov) in enumerate(zip(tracks.ids, tracks.mean, tracks.cov)):
        m, c = to_stonesoup(mean, cov)
        out[name if name is not None else f"phd:{i}"] = GaussianState(m.reshape(4, 1), c, timestamp=time)
    return out


def _is_bearing_range(detection: Detection) -> bool:
    model = detection.measurement_model
    return model is not None and type(model).__name__.endswith("BearingRange")


def scan_of(detections: Iterable[Detection], kind: str = "position") -> np.ndarray:
    """One scan's detections as the (n, 2) array a filter steps on:
    positions (x, y), or for ``kind="range_bearing"`` (range, bearing).

    A range–bearing detection's state vector is Stone Soup's
    ``(bearing, range)``; a position detection's is ``(x, y)``. The
    detections are taken in the order of ``metadata["row"]`` when they all
    carry it (as :func:`read_recording` sets), else by their coordinates,
    so that a set's order never changes the result."""
    dets = list(detections)
    if all("row" in d.metadata for d in dets):
        dets.sort(key=lambda d: d.metadata["row"])
    else:
        dets.sort(key=lambda d: tuple(float(v) for v in np.ravel(d.state_vector)))
    z = np.empty((len(dets), 2))
    for i, d in enumerate(dets):
        v = np.asarray(d.state_vector, dtype=float).ravel()
        if v.size < 2:
            raise ValueError(f"detection {d!r}: a state vector of 2 values was expected, found {v.size}")
        if kind == "range_bearing":
            if not _is_bearing_range(d) and d.measurement_model is not None:
                raise ValueError(
                    f"a range-bearing sensor was given a detection of {type(d.measurement_model).__name__}"
                )
            z[i] = (v[1], v[0])
        else:
            if _is_bearing_range(d):
                raise ValueError("a position sensor was given a bearing-range detection")
            z[i] = (v[0], v[1])
    return z


@dataclass
class Recording:
    """A labelfuse recording in Stone Soup's types, the truth apart from
    the detections: ``truths`` as ground-truth paths (id = the target's
    id), ``detections`` per sensor as ``(time, set of Detection)`` per scan,
    every scan of the run (an empty set where the sensor saw nothing)."""

    truths: Set[GroundTruthPath] = field(default_factory=set)
    detections: Dict[int, List[Tuple[datetime.datetime, Set[Detection]]]] = field(default_factory=dict)
    #: The time of the recording's 0 s.
    epoch: datetime.datetime = EPOCH

    def detector(self, sensor: int) -> "ScanDetector":
        """A detector of one sensor's scans, to give a tracker (which takes
        the recording's epoch from it)."""
        if sensor not in self.detections:
            raise KeyError(f"the recording has no sensor {sensor} (its sensors: {sorted(self.detections)})")
        return ScanDetector(self.detections[sensor], self.epoch)


class ScanDetector:
    """A detector over given scans: iterating it yields ``(time, set of
    Detection)`` per scan, as Stone Soup's detection readers do, and it can
    be iterated again."""

    def __init__(self, scans: Sequence[Tuple[datetime.datetime, Set[Detection]]],
                 epoch: datetime.datetime = EPOCH):
        self.scans = list(scans)
        self.epoch = epoch

    def __iter__(self) -> Iterator[Tuple[datetime.datetime, Set[Detection]]]:
        return iter(self.scans)

    @property
    def detections(self) -> Set[Detection]:
        return set().union(*(d for _, d in self.scans)) if self.scans else set()


def _number(row: Mapping[str, str], key: str, where: str) -> Optional[float]:
    text = (row.get(key) or "").strip()
    if not text:
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: column {key}: {text!r} is not a number") from None


def _integer(row: Mapping[str, str], key: str, where: str) -> int:
    value = _number(row, key, where)
    if value is None or value != int(value):
        raise ValueError(f"{where}: column {key}: {row.get(key)!r} is not an integer")
    return int(value)


def _measurement_model(scenario: Optional[Scenario], sensor: int):
    if scenario is None:
        return None
    m = scenario.sensor_model(sensor)
    r = np.asarray(m["noise_cov"], dtype=float)
    if m["kind"] == "range_bearing":
        # Stone Soup measures (bearing, range); labelfuse's R is (range, bearing).
        return CartesianToBearingRange(
            ndim_state=4,
            mapping=(0, 2),
            noise_covar=np.array([[r[1, 1], r[1, 0]], [r[0, 1], r[0, 0]]]),
            translation_offset=np.array([[m["position"][0]], [m["position"][1]]]),
        )
    return LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=r)


def read_recording(
    path: Union[str, "os.PathLike[str]"],
    scenario: Optional[Scenario] = None,
    epoch: datetime.datetime = EPOCH,
    period: Optional[float] = None,
) -> Recording:
    """A labelfuse recording (CSV, docs/formats.md) as Stone Soup ground
    truth and detections, kept apart: ``truth`` rows become the paths, and
    only report rows (``measurement``, ``target``, ``clutter``) become
    detections, with nothing of their origin (a detection's metadata is its
    ``sensor``, ``scan`` and ``row``). Times are the ``time`` column (else
    scan · ``period``, by default the scenario's Δ or 1 s) from ``epoch``.
    With ``scenario``, each detection carries its sensor's measurement
    model (position: Stone Soup's ``LinearGaussian`` on x and y;
    range–bearing: ``CartesianToBearingRange`` from the sensor's position).
    For labelfuse's own reading and checks of the file, see
    :func:`labelfuse.track`."""
    path = os.fspath(path)
    if period is None:
        period = scenario.period if scenario is not None else 1.0
    reports: Dict[int, Dict[int, Set[Detection]]] = {}
    times: Dict[int, float] = {}
    truth: Dict[int, List[GroundTruthState]] = {}
    models: Dict[int, object] = {}
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        for missing in ("scan", "kind"):
            if reader.fieldnames is None or missing not in reader.fieldnames:
                raise ValueError(f"{path}: no {missing!r} column (found {reader.fieldnames})")
        for n, row in enumerate(reader, start=2):
            where = f"{path}: line {n}"
            scan = _integer(row, "scan", where)
            t = _number(row, "time", where)
            when = timestamp(t if t is not None else scan * period, epoch)
            if t is not None:
                times[scan] = t
            kind = (row["kind"] or "").strip()
            if kind not in ("measurement", "target", "clutter", "truth"):
                raise ValueError(f"{where}: kind {kind!r} is not measurement, target, clutter or truth")
            x, y = _number(row, "x", where), _number(row, "y", where)
            rng, bearing = _number(row, "range", where), _number(row, "bearing", where)
            if (x is None or y is None) and (kind == "truth" or rng is None or bearing is None):
                gives = "x and y" if kind == "truth" else "x and y, or range and bearing"
                raise ValueError(f"{where}: a {kind} row gives {gives}")
            if kind == "truth":
                target = _integer(row, "id", where)
                vx, vy = _number(row, "vx", where) or 0.0, _number(row, "vy", where) or 0.0
                state = GroundTruthState([[x], [vx], [y], [vy]], timestamp=when, metadata={"scan": scan})
                truth.setdefault(target, []).append(state)
                continue
            sensor = _integer(row, "sensor", where)
            vector = [[x], [y]] if x is not None else [[bearing], [rng]]
            if sensor not in models:
                models[sensor] = _measurement_model(scenario, sensor)
            detection = Detection(
                vector,
                timestamp=when,
                measurement_model=models[sensor],
                metadata={"sensor": sensor, "scan": scan, "row": n},
            )
            reports.setdefault(sensor, {}).setdefault(scan, set()).add(detection)
    seen = [*times, *(k for r in reports.values() for k in r)]
    seen += [s.metadata["scan"] for p in truth.values() for s in p]
    scans = 1 + max(seen, default=-1)
    sensors = sorted(set(reports) | (set(scenario.sensors) if scenario is not None else set()))
    detections = {}
    for s in sensors:
        by_scan = reports.get(s, {})
        detections[s] = [
            (timestamp(times.get(k, k * period), epoch), by_scan.get(k, set())) for k in range(scans)
        ]
    paths = {GroundTruthPath(states, id=str(target)) for target, states in sorted(truth.items())}
    return Recording(truths=paths, detections=detections, epoch=epoch)


class _Labelled:
    """Stone Soup tracks by label, grown scan by scan from labelfuse
    estimates."""

    def __init__(self):
        self.by_id: Dict[str, Track] = {}
        self.current: Set[Track] = set()

    def update(self, estimates: Tracks, time: datetime.datetime) -> Set[Track]:
        current = set()
        for name, state in states(estimates, time).items():
            track = self.by_id.get(name)
            if track is None:
                track = self.by_id[name] = Track([], id=name)
            track.append(state)
            current.add(track)
        self.current = current
        return current


class _Reporting:
    """What both trackers share: the tracks of the last scan and of every
    scan so far."""

    _tracks: _Labelled

    @property
    def tracks(self) -> Set[Track]:
        return self._tracks.current

    @property
    def all_tracks(self) -> Set[Track]:
        """Every track reported so far (what a metric takes)."""
        return set(self._tracks.by_id.values())


def _scenario(scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else Scenario.from_toml(scenario)


class Tracker(_Reporting, _TrackerMixInNext, _StoneSoupTracker):
    """One sensor's labelfuse LMB filter as a Stone Soup tracker: iterate it
    for ``(time, tracks)``, the tracks reported at that scan (those whose
    existence reaches the scenario's ``filter.estimate_threshold``), each a
    Stone Soup ``Track`` with id ``"k:i"`` that grows by one Gaussian state
    per scan it is reported. The numbers are ``labelfuse track``'s local
    filter's on the same detections."""

    detector: object = Property(doc="Stone Soup detector: an iterable of (time, set of Detection)")
    scenario: object = Property(doc="labelfuse Scenario (or a scenario file's path) giving every model")
    sensor: int = Property(default=1, doc="which of the scenario's sensors the detections are")
    epoch: datetime.datetime = Property(
        default=None, doc="the time of labelfuse's 0 s (default: the detector's epoch, else EPOCH)")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.epoch is None:
            self.epoch = getattr(self.detector, "epoch", EPOCH)
        self.scenario = _scenario(self.scenario)
        self.filter = LmbFilter(self.scenario, sensor=self.sensor)
        self._kind = self.scenario.measurement(self.sensor)
        self._tracks = _Labelled()
        self.posterior: Optional[Tracks] = None

    def __next__(self) -> Tuple[datetime.datetime, Set[Track]]:
        time, detections = next(self.detector_iter)
        self.posterior = self.filter.step(seconds(time, self.epoch), scan_of(detections, self._kind))
        return time, self._tracks.update(self.posterior.estimates(), time)


class FusionTracker(_Reporting, _TrackerMixInNext, _StoneSoupTracker):
    """Several sensors' LMB filters fused by GCI-LSM (or another of
    labelfuse's methods) as one Stone Soup tracker: one detector per sensor,
    each yielding the same scan times; yields ``(time, tracks)`` with the
    consensus tracks reported at that scan (ids: consensus labels, which
    persist from scan to scan). The numbers are ``labelfuse track``'s for
    the method on the same detections."""

    detectors: object = Property(doc="{sensor id: detector}, or a list of detectors for sensors 1, 2, ...")
    scenario: object = Property(doc="labelfuse Scenario (or a scenario file's path)")
    method: str = Property(default="gci-lsm", doc="gci-lsm, gci-lmb or gci-gmb")
    epoch: datetime.datetime = Property(
        default=None, doc="the time of labelfuse's 0 s (default: the first detector's epoch, else EPOCH)")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.scenario = _scenario(self.scenario)
        if not isinstance(self.detectors, Mapping):
            self.detectors = {i + 1: d for i, d in enumerate(self.detectors)}
        if not self.detectors:
            raise ValueError("FusionTracker: no detector")
        if self.epoch is None:
            self.epoch = getattr(next(iter(self.detectors.values())), "epoch", EPOCH)
        self.filters = {s: LmbFilter(self.scenario, sensor=s) for s in self.detectors}
        self.consensus = Consensus(self.method)
        self._tracks = _Labelled()
        self.posterior: Optional[Tracks] = None

    @property
    def detector(self):
        """The sensors' detectors read together, one scan of each at a time."""
        return zip(*self.detectors.values())

    def __next__(self) -> Tuple[datetime.datetime, Set[Track]]:
        scans = next(self.detector_iter)
        time = scans[0][0]
        posteriors = []
        for (sensor, f), (t, detections) in zip(self.filters.items(), scans):
            if t != time:
                raise ValueError(
                    f"sensor {sensor}'s scan is at {t}, sensor {next(iter(self.filters))}'s at {time}: "
                    "FusionTracker fuses sensors that scan together"
                )
            kind = self.scenario.measurement(sensor)
            posteriors.append(f.step(seconds(time, self.epoch), scan_of(detections, kind)))
        self.posterior = self.consensus.step(posteriors)
        return time, self._tracks.update(self.posterior.estimates(), time)
