"""Stone Soup's own GM-PHD tracker and labelfuse's LMB tracker on the same
detections (scenario 2, sensor 1, from `labelfuse export`), both scored by
Stone Soup's OSPA metric (p = 1, c = 100 m, on position) and timed.

    python python/examples/stonesoup_compare.py [--recording run0.csv]

Without --recording, run 0 is exported (labelfuse.export). The
GM-PHD is Stone Soup's tutorial set-up with scenario 2's models: the same
P_D, P_S, clutter density and measurement noise, a broad birth component
over the region carrying the same expected births (0.3 per scan), and
Stone Soup's continuous white-noise constant-velocity model with q = σv².
"""

import argparse
import datetime
import pathlib
import tempfile
import time

import numpy as np
from stonesoup.hypothesiser.distance import DistanceHypothesiser
from stonesoup.hypothesiser.gaussianmixture import GaussianMixtureHypothesiser
from stonesoup.measures import Euclidean, Mahalanobis
from stonesoup.metricgenerator.manager import MultiManager
from stonesoup.metricgenerator.ospametric import OSPAMetric
from stonesoup.mixturereducer.gaussianmixture import GaussianMixtureReducer
from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.tracker.pointprocess import PointProcessMultiTargetTracker
from stonesoup.types.state import TaggedWeightedGaussianState
from stonesoup.updater.kalman import KalmanUpdater
from stonesoup.updater.pointprocess import PHDUpdater

import labelfuse as lf
import labelfuse.stonesoup as ls

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenarios" / "scenario2.toml"
EPOCH = datetime.datetime(2026, 12, 18, 10, 0, 0)


def gm_phd(detector, scenario, sensor):
    m, s = scenario.motion, scenario.sensor_model(sensor)
    q = m["acceleration_std"] ** 2
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q), ConstantVelocity(q)])
    measurement_model = next(d for _, dets in detector for d in dets).measurement_model
    (x0, x1), (y0, y1) = s["region"]["x"], s["region"]["y"]
    area = (x1 - x0) * (y1 - y0)
    updater = PHDUpdater(
        KalmanUpdater(measurement_model),
        clutter_spatial_density=s["clutter_rate"] / area,
        prob_detection=s["detection_probability"],
        prob_survival=m["survival_probability"],
    )
    hypothesiser = GaussianMixtureHypothesiser(
        DistanceHypothesiser(KalmanPredictor(transition), updater.updater, Mahalanobis(), missed_distance=15),
        order_by_detection=True,
    )
    birth = TaggedWeightedGaussianState(
        [[(x0 + x1) / 2], [0.0], [(y0 + y1) / 2], [0.0]],
        np.diag([((x1 - x0) / 2) ** 2, 30.0**2, ((y1 - y0) / 2) ** 2, 30.0**2]),
        weight=0.3,
        tag=TaggedWeightedGaussianState.BIRTH,
        timestamp=EPOCH,
    )
    return PointProcessMultiTargetTracker(
        detector=detector,
        updater=updater,
        hypothesiser=hypothesiser,
        reducer=GaussianMixtureReducer(prune_threshold=1e-5, merge_threshold=4, max_number_components=100),
        extraction_threshold=0.5,
        birth_component=birth,
    )


def run(tracker):
    """Every track the tracker reported, and its wall time per scan (s)."""
    tracks, scans = set(), 0
    start = time.perf_counter()
    for _, current in tracker:
        tracks |= current
        scans += 1
    return tracks, (time.perf_counter() - start) / scans


def ospa(tracks, truths):
    metric = OSPAMetric(c=100, p=1, measure=Euclidean((0, 2)), generator_name="ospa",
                        tracks_key="tracks", truths_key="truths")
    manager = MultiManager([metric])
    manager.add_data({"tracks": tracks, "truths": truths})
    values = manager.generate_metrics()["ospa"]["OSPA distances"].value
    return float(np.mean([float(v.value) for v in values]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--recording", type=pathlib.Path, help="a recording of scenario 2 (default: run 0 exported)")
    parser.add_argument("--sensor", type=int, default=1)
    args = parser.parse_args()
    scenario = lf.Scenario.from_toml(SCENARIO)
    recording = args.recording
    if recording is None:
        recording = pathlib.Path(tempfile.mkdtemp()) / "run0.csv"
        lf.export(SCENARIO, recording)
    rec = ls.read_recording(recording, scenario, epoch=EPOCH)
    detector = rec.detector(args.sensor)
    results = {
        "Stone Soup GM-PHD": run(gm_phd(detector, scenario, args.sensor)),
        "labelfuse LMB (labelfuse.stonesoup.Tracker)": run(
            ls.Tracker(detector=detector, scenario=scenario, sensor=args.sensor, epoch=EPOCH)
        ),
    }
    print(f"scenario 2, sensor {args.sensor}, {len(detector.scans)} scans, "
          f"{sum(len(d) for _, d in detector)} detections; Stone Soup's OSPA (p = 1, c = 100 m)")
    print(f"{'tracker':<46} {'mean OSPA (m)':>14} {'ms per scan':>12} {'tracks':>7}")
    for name, (tracks, per_scan) in results.items():
        print(f"{name:<46} {ospa(tracks, rec.truths):>14.2f} {per_scan * 1e3:>12.3f} {len(tracks):>7}")
    (_, phd), (_, lmb) = results.values()
    print(f"labelfuse is {phd / lmb:.0f}x faster per scan")


if __name__ == "__main__":
    main()
