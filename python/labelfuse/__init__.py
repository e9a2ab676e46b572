"""labelfuse: labeled multi-Bernoulli tracking and distributed fusion by
label-space matching (GCI-LSM), numpy arrays in and out.

    import numpy as np, labelfuse
    scenario = labelfuse.Scenario.from_toml("config/scenarios/scenario2.toml")
    f = labelfuse.LmbFilter(scenario, sensor=1)
    tracks = f.step(0.0, np.array([[10.0, 20.0]]))
    tracks.labels, tracks.r, tracks.mean, tracks.cov   # (n, 2), (n,), (n, 4), (n, 4, 4)

States are ``[px, py, vx, vy]`` (m, m/s); times in seconds; scans numbered
from 0, sensors from 1. The maths is in docs/math.md, every format in
docs/formats.md. ``labelfuse.stonesoup`` has the Stone Soup tracker.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Union

from ._native import (
    Consensus,
    LmbFilter,
    MeasurementFeed,
    PhdFilter,
    Scenario,
    Tracks,
    __version__,
    export,
    fuse,
    ospa,
    ospa2,
    read_scans,
)
from . import _native

__all__ = [
    "Consensus",
    "Evaluation",
    "LmbFilter",
    "MeasurementFeed",
    "PhdFilter",
    "Scenario",
    "Tracks",
    "__version__",
    "export",
    "fuse",
    "ospa",
    "ospa2",
    "read_consensus",
    "read_estimates",
    "read_scans",
    "simulate",
    "track",
]

PathLike = Union[str, "os.PathLike[str]"]


def _pandas():
    try:
        import pandas

        return pandas
    except ImportError:
        return None


def _table(columns: Dict[str, list]):
    """A DataFrame of the columns when pandas is installed, else the dict
    of numpy arrays."""
    pd = _pandas()
    if pd is not None:
        return pd.DataFrame(columns)
    import numpy as np

    return {k: np.asarray(v) for k, v in columns.items()}


def _column(values: List[str]):
    """A CSV column typed: integers, else floats (Python's own parsing, so
    that every number is the one written), else strings; an empty cell is
    None (NaN, or <NA> in an integer column, under pandas)."""
    present = [v for v in values if v != ""]
    for kind in (int, float):
        try:
            typed = [kind(v) for v in present]
        except ValueError:
            continue
        it = iter(typed)
        return kind, [next(it) if v != "" else None for v in values]
    return str, [v if v != "" else None for v in values]


def _csv_table(text: str):
    """A CSV text (as labelfuse writes it) as a DataFrame, or a dict of
    arrays without pandas; numbers read back exactly."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, [])
    rows = list(reader)
    columns = {name: [r[i] for r in rows] for i, name in enumerate(header)}
    typed = {name: _column(values) for name, values in columns.items()}
    pd = _pandas()
    if pd is None:
        import numpy as np

        return {k: np.array([np.nan if v is None else v for v in vs]) if kind is float else np.array(vs)
                for k, (kind, vs) in typed.items()}
    frame = {}
    for name, (kind, values) in typed.items():
        if kind is int:
            frame[name] = pd.array(values, dtype="Int64") if None in values else pd.array(values, dtype="int64")
        elif kind is float:
            frame[name] = pd.array([float("nan") if v is None else v for v in values], dtype="float64")
        else:
            frame[name] = pd.array(values, dtype="string")
    return pd.DataFrame(frame)


@dataclass
class Evaluation:
    """What ``simulate`` and ``track`` return.

    summary: summary.json as a dict (docs/formats.md); ospa and cardinality:
    one row per scan, a column per method (cardinality with the truth's,
    when known); tracks: run 0's estimates as tracks.csv has them;
    estimates: run 0 as estimates.jsonl, flat (see ``read_estimates``).
    Tables are pandas DataFrames when pandas is installed, else dicts of
    numpy arrays.
    """

    summary: Dict[str, Any]
    ospa: Any
    cardinality: Any
    tracks: Any
    estimates: Any

    def mean_ospa(self) -> Dict[str, Optional[float]]:
        """Each method's mean OSPA (m) over scans and runs."""
        return {m: s.get("mean_ospa") for m, s in self.summary["methods"].items()}


def _evaluation(raw: Dict[str, str]) -> Evaluation:
    summary = json.loads(raw["summary"])
    methods = summary["methods"]
    scans = max((len(s["cardinality"]) for s in methods.values()), default=0)
    ospa_columns: Dict[str, list] = {"scan": list(range(scans))}
    card_columns: Dict[str, list] = {"scan": list(range(scans))}
    truth = summary.get("truth_cardinality")
    if truth is not None and len(truth) == scans:
        card_columns["truth"] = truth
    for name, s in methods.items():
        if len(s["ospa"]) == scans:
            ospa_columns[name] = s["ospa"]
        if len(s["cardinality"]) == scans:
            card_columns[name] = s["cardinality"]
    return Evaluation(
        summary=summary,
        ospa=_table(ospa_columns),
        cardinality=_table(card_columns),
        tracks=_csv_table(raw["tracks_csv"]),
        estimates=_estimate_rows(raw["estimates_jsonl"].splitlines(), "estimates"),
    )


def _methods(methods: Union[None, str, Sequence[str]]) -> Optional[str]:
    if methods is None or isinstance(methods, str):
        return methods
    return ",".join(methods)


def simulate(
    config: Union[Scenario, PathLike],
    methods: Union[None, str, Sequence[str]] = None,
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    lag: Optional[int] = None,
    out: Optional[PathLike] = None,
) -> Evaluation:
    """The Monte Carlo evaluation of ``labelfuse simulate``: ``runs`` runs
    (default the scenario's) of ``methods`` (names as ``--methods``, a
    list or a comma-separated string; default local, gci-lsm, gci-lmb,
    gci-gmb, gci-phd). With ``out``, the command's files are written there
    too. The numbers equal the command's for the same seed."""
    raw = _native._simulate(config, _methods(methods), runs, seed, lag, None if out is None else os.fspath(out))
    return _evaluation(raw)


def track(
    recording: PathLike,
    config: Union[Scenario, PathLike],
    methods: Union[None, str, Sequence[str]] = None,
    lag: Optional[int] = None,
    out: Optional[PathLike] = None,
) -> Evaluation:
    """The methods of ``labelfuse track`` on a recording (CSV, docs/formats.md),
    with the models of ``config``; scored when the recording has truth rows."""
    raw = _native._track(os.fspath(recording), config, _methods(methods), lag, None if out is None else os.fspath(out))
    return _evaluation(raw)


_COV = ("pxx", "pxy", "pxvx", "pxvy", "pyy", "pyvx", "pyvy", "pvxvx", "pvxvy", "pvyvy")
_UPPER = [(i, j) for i in range(4) for j in range(i, 4)]


def _estimate_rows(lines: List[str], where: str):
    """Flat rows of estimates.jsonl or consensus.jsonl lines: one per track
    (method, sensor, scan, time, label "k:i", r, x, y, vx, vy and the upper
    triangle of the covariance)."""
    columns: Dict[str, list] = {
        k: [] for k in ("method", "sensor", "scan", "time", "label", "r", "x", "y", "vx", "vy") + _COV
    }
    for n, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        try:
            line = json.loads(text)
            tracks = line["tracks"]
            for t in tracks:
                label = t.get("label")
                x = t["x"]
                cov = t.get("cov")
                columns["method"].append(line.get("method"))
                columns["sensor"].append(line.get("sensor"))
                columns["scan"].append(line["scan"])
                columns["time"].append(line.get("time"))
                columns["label"].append(None if label is None else f"{label[0]}:{label[1]}")
                columns["r"].append(t.get("r"))
                for k, v in zip(("x", "y", "vx", "vy"), x):
                    columns[k].append(v)
                for name, (i, j) in zip(_COV, _UPPER):
                    columns[name].append(None if cov is None else cov[i][j])
        except (ValueError, KeyError, TypeError, IndexError) as e:
            raise ValueError(f"{where}: line {n}: not an estimates line ({e!r})") from None
    return _table(columns)


def read_estimates(path: PathLike):
    """``estimates.jsonl`` (written by simulate and track) as a table, one
    row per estimate: method (``sensor`` for a sensor's local filter, with
    its id in ``sensor``), scan, time, label ``k:i``, r, x, y, vx, vy and the
    covariance's upper triangle (pxx, pxy, ..., pvyvy)."""
    path = os.fspath(path)
    with open(path, encoding="utf-8") as f:
        return _estimate_rows(f.read().splitlines(), path)


def read_consensus(path: PathLike):
    """A fusion node's ``consensus.jsonl`` as a table, one row per consensus
    track, with the columns of ``read_estimates`` (the file is checked by the
    library's reader: a bad line is named)."""
    lines = _native._read_consensus(os.fspath(path))
    return _estimate_rows(lines, os.fspath(path))
