"""The fusion from Python gives exactly `labelfuse track`'s numbers, and
checks what it is given."""

import numpy as np
import pytest

import labelfuse as lf
from conftest import SCENARIO2, estimate_lines, scans_of
from test_filters import assert_same


def posteriors(recording, phd=False):
    """Every sensor's posterior per scan, stepped through the recording."""
    s = lf.Scenario.from_toml(SCENARIO2)
    make = lf.PhdFilter if phd else lf.LmbFilter
    filters = {k: make(s, sensor=k) for k in (1, 2, 3)}
    scans = {k: scans_of(recording, k) for k in filters}
    for i in range(65):
        yield [filters[k].step(*scans[k][i]) for k in filters]


@pytest.mark.parametrize("method", ["gci-lsm", "gci-lmb", "gci-gmb", "gci-phd"])
def test_consensus_equals_track_bit_for_bit(tracked, recording, method):
    lines = [l for l in estimate_lines(tracked / "estimates.jsonl") if l["method"] == method]
    consensus = lf.Consensus(method)
    for inputs, line in zip(posteriors(recording, phd=method == "gci-phd"), lines):
        fused = consensus.step(inputs)
        assert_same(fused.estimates(), line)


def test_fuse_is_one_scan_of_the_consensus(recording):
    for k, inputs in enumerate(posteriors(recording)):
        if k == 30:
            break
    fused = lf.fuse(inputs)
    again = lf.Consensus().step(inputs)
    assert np.array_equal(fused.mean, again.mean) and np.array_equal(fused.r, again.r)
    # fuse keeps sensor 1's labels; a consensus's first scan labels its tracks (scan, i)
    assert fused.ids == [f"{s[0][2][0]}:{s[0][2][1]}" for s in fused.sources]
    assert again.ids == [f"30:{i}" for i in range(len(again))]
    # every fused track names one local track of each sensor that sees it
    assert all(sorted(s[1] for s in src) == [1, 2, 3] for src in fused.sources[:5])
    # equal weights given explicitly are the default
    same = lf.fuse(inputs, weights=[1 / 3, 1 / 3, 1 / 3])
    assert np.array_equal(same.r, fused.r)
    # uneven weights move the fused states toward the heavier sensor
    heavy = lf.fuse(inputs, weights=[0.8, 0.1, 0.1])
    assert not np.array_equal(heavy.mean, fused.mean)


def test_fused_tracks_of_two_identical_posteriors_are_the_posterior(recording):
    # GCI of a density with itself, weights ω and 1 - ω, is the density.
    s = lf.Scenario.from_toml(SCENARIO2)
    a, b = lf.LmbFilter(s, sensor=1), lf.LmbFilter(s, sensor=2)
    for t, z in scans_of(recording, 1)[:15]:
        pa, pb = a.step(t, z), b.step(t, z)
    fused = lf.fuse([pa, pb], weights=[0.3, 0.7])
    # (tracks of several components fuse through the power of a mixture,
    # an approximation: the confirmed ones, Gaussian here, are exact)
    keep, keep_f = pa.r >= 0.5, fused.r >= 0.5
    assert keep.sum() >= 2
    np.testing.assert_allclose(np.sort(fused.r[keep_f]), np.sort(pa.r[keep]), rtol=1e-9)
    order, order_f = np.lexsort(pa.mean[keep].T[:2]), np.lexsort(fused.mean[keep_f].T[:2])
    np.testing.assert_allclose(fused.mean[keep_f][order_f], pa.mean[keep][order], atol=1e-6)
    np.testing.assert_allclose(fused.cov[keep_f][order_f], pa.cov[keep][order], rtol=1e-9)


def test_bad_fusion_inputs_are_named(recording):
    inputs = next(posteriors(recording))
    phd = next(posteriors(recording, phd=True))
    cases = [
        (lambda: lf.fuse(inputs, method="gci-xyz"), ValueError, "unknown fusion method"),
        (lambda: lf.fuse(inputs, method="local"), ValueError, "unknown fusion method"),
        (lambda: lf.fuse([]), ValueError, "no inputs"),
        (lambda: lf.fuse(inputs, weights=[0.5, 0.5]), ValueError, "2 given for 3 inputs"),
        (lambda: lf.fuse(inputs, weights=[0.5, 0.6, -0.1]), ValueError, "positive"),
        (lambda: lf.fuse(inputs, weights=[0.5, 0.4, 0.2]), ValueError, "sum to"),
        (lambda: lf.fuse(inputs, weights=[np.nan, 0.5, 0.5]), ValueError, "positive and finite"),
        (lambda: lf.fuse(phd, method="gci-lsm"), TypeError, "fuses an LmbFilter"),
        (lambda: lf.fuse(inputs, method="gci-phd"), TypeError, "fuses a PhdFilter"),
        (lambda: lf.fuse([inputs[0], inputs[0]]), ValueError, "same source"),
        (lambda: lf.fuse([inputs[0].estimates(), inputs[1]]), TypeError, "estimates"),
        (lambda: lf.fuse([1, 2]), TypeError, "Tracks"),
    ]
    for call, kind, text in cases:
        with pytest.raises(kind, match=text):
            call()


def test_inputs_at_different_times_are_refused(recording):
    s = lf.Scenario.from_toml(SCENARIO2)
    a, b = lf.LmbFilter(s, sensor=1), lf.LmbFilter(s, sensor=2)
    pa = a.step(0.0, np.empty((0, 2)))
    pb = b.step(0.5, np.empty((0, 2)))
    with pytest.raises(ValueError, match="posterior_at"):
        lf.fuse([pa, pb])
    lf.fuse([a.posterior_at(0.5), pb])
