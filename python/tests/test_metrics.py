"""OSPA and OSPA(2) from Python against brute force from their definitions."""

import itertools

import numpy as np
import pytest

import labelfuse as lf


def ospa_brute(x, y, p, c):
    n, m = len(x), len(y)
    if n == 0 and m == 0:
        return 0.0
    if n > m:
        x, y, n, m = y, x, m, n
    best = min(
        sum(min(c, np.linalg.norm(x[i] - y[j])) ** p for i, j in enumerate(perm))
        for perm in itertools.permutations(range(m), n)
    )
    return ((best + c**p * (m - n)) / m) ** (1 / p)


def test_ospa_equals_brute_force():
    rng = np.random.default_rng(1)
    for trial in range(200):
        n, m = rng.integers(0, 6, size=2)
        x = rng.uniform(-150, 150, size=(n, 2))
        y = rng.uniform(-150, 150, size=(m, 2))
        p = [1.0, 2.0, 3.5][trial % 3]
        c = [10.0, 100.0, 400.0][trial % 3]
        assert lf.ospa(x, y, p=p, c=c) == pytest.approx(ospa_brute(x, y, p, c), rel=1e-12, abs=1e-12)


def ospa2_brute(x, y, window, p, c):
    """Beard et al. 2017 at every scan, from the definition."""
    scans = x.shape[0]
    out = []
    for end in range(scans):
        lo = max(0, end + 1 - window)
        present = lambda a, i: [k for k in range(lo, end + 1) if not np.isnan(a[k, i, 0])]
        xs = [i for i in range(x.shape[1]) if present(x, i)]
        ys = [j for j in range(y.shape[1]) if present(y, j)]

        def base(i, j):
            ks = sorted(set(present(x, i)) | set(present(y, j)))
            d = [
                min(c, np.linalg.norm(x[k, i] - y[k, j])) ** p
                if not (np.isnan(x[k, i, 0]) or np.isnan(y[k, j, 0]))
                else c**p
                for k in ks
            ]
            return np.mean(d) ** (1 / p)

        n, m = len(xs), len(ys)
        if n == 0 and m == 0:
            out.append(0.0)
            continue
        a, b, swap = (xs, ys, False) if n <= m else (ys, xs, True)
        best = min(
            sum(min(c, base(b[j], a[i]) if swap else base(a[i], b[j])) ** p for i, j in enumerate(perm))
            for perm in itertools.permutations(range(len(b)), len(a))
        )
        out.append(((best + c**p * (len(b) - len(a))) / len(b)) ** (1 / p))
    return np.array(out)


def test_ospa2_equals_brute_force():
    rng = np.random.default_rng(2)
    for trial in range(30):
        scans = 8
        x = rng.uniform(-60, 60, size=(scans, rng.integers(1, 4), 2))
        y = rng.uniform(-60, 60, size=(scans, rng.integers(1, 4), 2))
        for a in (x, y):  # tracks that start late and end early
            for i in range(a.shape[1]):
                s, e = sorted(rng.integers(0, scans + 1, size=2))
                a[:s, i] = np.nan
                a[e:, i] = np.nan
        window, p, c = [(3, 1.0, 50.0), (5, 2.0, 30.0), (8, 1.0, 100.0)][trial % 3]
        got = lf.ospa2(x, y, window=window, p=p, c=c)
        np.testing.assert_allclose(got, ospa2_brute(x, y, window, p, c), rtol=1e-10, atol=1e-10)


def test_metric_inputs_are_checked():
    z = np.zeros((1, 2))
    with pytest.raises(ValueError, match="p must be"):
        lf.ospa(z, z, p=0.5)
    with pytest.raises(ValueError, match="c must be"):
        lf.ospa(z, z, c=-1)
    with pytest.raises(ValueError, match=r"x\[0, 1\] is inf"):
        lf.ospa(np.array([[0.0, np.inf]]), z)
    with pytest.raises(TypeError, match="float64"):
        lf.ospa([[0, 0]], z)
    with pytest.raises(ValueError, match="same scans"):
        lf.ospa2(np.zeros((3, 1, 2)), np.zeros((4, 1, 2)))
    with pytest.raises(ValueError, match="both NaN"):
        lf.ospa2(np.array([[[0.0, np.nan]]]), np.zeros((1, 1, 2)))
