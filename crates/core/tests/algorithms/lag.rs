//! Fixed-lag estimates (docs/math.md section 14) against enumeration of a
//! Bernoulli target's death times, each with its exact batch Gaussian
//! posterior; lag 0 against the filtering estimates.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use rand::RngExt;

use labelfuse::filter::lag::{FixedLag, ReportRule, lagged_estimates, one_report, smoothed_existence};
use labelfuse::models::MotionModel;
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{Estimate, Label, Track, extract_estimates};

use crate::common;

/// Constant velocity with a process noise made invertible, so that the
/// batch solution below can weigh the dynamics by Q⁻¹.
fn motion(survival: f64) -> MotionModel {
    let mut m = MotionModel::constant_velocity(1.0, 2.0, survival);
    m.q += Matrix4::identity() * 0.3;
    m
}

const H: [[f64; 4]; 2] = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]];

fn h() -> Matrix2x4<f64> {
    Matrix2x4::from_fn(|i, j| H[i][j])
}

/// A Bernoulli target seen with P_D = 1 and measurement noise R at scans
/// 1..=L, after a prior N(m0, P0) with existence r0 at scan 0: a
/// measurement is the target's (density g) or clutter (density κ). The
/// exact Bernoulli filter: its existence and its density given existence
/// (a Kalman filter) per scan.
struct Case {
    motion: MotionModel,
    r0: f64,
    m0: Vector4<f64>,
    p0: Matrix4<f64>,
    rn: Matrix2<f64>,
    kappa: f64,
    z: Vec<Vector2<f64>>,
}

fn normal2(z: &Vector2<f64>, m: &Vector2<f64>, s: &Matrix2<f64>) -> f64 {
    let d = z - m;
    let inv = s.try_inverse().unwrap();
    (-0.5 * (d.transpose() * inv * d)[0]).exp() / (2.0 * std::f64::consts::PI * s.determinant().sqrt())
}

impl Case {
    /// `(r_j, m_j, P_j)` for j = 0..=L.
    fn filter(&self) -> Vec<(f64, Vector4<f64>, Matrix4<f64>)> {
        let (f, q, ps) = (self.motion.f, self.motion.q, self.motion.survival_probability);
        let mut out = vec![(self.r0, self.m0, self.p0)];
        for z in &self.z {
            let (r, m, p) = *out.last().unwrap();
            let (mp, pp) = (f * m, f * p * f.transpose() + q);
            let s = h() * pp * h().transpose() + self.rn;
            let ratio = normal2(z, &(h() * mp), &s) / self.kappa;
            let rp = ps * r;
            let r_new = rp * ratio / (1.0 - rp + rp * ratio);
            let k = pp * h().transpose() * s.try_inverse().unwrap();
            let m_new = mp + k * (z - h() * mp);
            let p_new = (Matrix4::identity() - k * h()) * pp;
            out.push((r_new, m_new, 0.5 * (p_new + p_new.transpose())));
        }
        out
    }

    /// Mean and covariance of x_0 given the prior and the measurements
    /// z_1..z_n (the target alive through scan n), from the normal
    /// equations of all the states x_0..x_n at once.
    fn batch(&self, n: usize) -> (Vector4<f64>, Matrix4<f64>) {
        let dim = 4 * (n + 1);
        let mut info = DMatrix::<f64>::zeros(dim, dim);
        let mut vec = DVector::<f64>::zeros(dim);
        let add = |info: &mut DMatrix<f64>, i: usize, j: usize, m: &Matrix4<f64>| {
            for a in 0..4 {
                for b in 0..4 {
                    info[(4 * i + a, 4 * j + b)] += m[(a, b)];
                }
            }
        };
        let p0i = self.p0.try_inverse().unwrap();
        add(&mut info, 0, 0, &p0i);
        let b0 = p0i * self.m0;
        for a in 0..4 {
            vec[a] += b0[a];
        }
        let (f, qi) = (self.motion.f, self.motion.q.try_inverse().unwrap());
        let ri = self.rn.try_inverse().unwrap();
        for j in 1..=n {
            // (x_j − F x_{j−1})ᵀ Q⁻¹ (x_j − F x_{j−1})
            add(&mut info, j, j, &qi);
            add(&mut info, j - 1, j - 1, &(f.transpose() * qi * f));
            add(&mut info, j, j - 1, &(-qi * f));
            add(&mut info, j - 1, j, &(-(f.transpose() * qi)));
            // (z_j − H x_j)ᵀ R⁻¹ (z_j − H x_j)
            add(&mut info, j, j, &(h().transpose() * ri * h()));
            let b = h().transpose() * ri * self.z[j - 1];
            for a in 0..4 {
                vec[4 * j + a] += b[a];
            }
        }
        let cov = info.try_inverse().unwrap();
        let mean = &cov * vec;
        (Vector4::from_fn(|a, _| mean[a]), Matrix4::from_fn(|a, b| cov[(a, b)]))
    }

    /// The exact smoothed existence at scan 0 and the moments of x_0 given
    /// it, by enumerating the death time d (alive at scans 0..d).
    fn enumerate(&self) -> (f64, Vector4<f64>, Matrix4<f64>) {
        let l = self.z.len();
        let ps = self.motion.survival_probability;
        let filtered = self.filter();
        // Predictive likelihood ratio of z_j given alive through j.
        let ratio: Vec<f64> = (1..=l)
            .map(|j| {
                let (_, m, p) = filtered[j - 1];
                let (mp, pp) = (
                    self.motion.f * m,
                    self.motion.f * p * self.motion.f.transpose() + self.motion.q,
                );
                normal2(&self.z[j - 1], &(h() * mp), &(h() * pp * h().transpose() + self.rn)) / self.kappa
            })
            .collect();
        let mut weights = Vec::new(); // (weight, alive through scan n)
        for n in 0..=l {
            let p_death = if n < l {
                ps.powi(n as i32) * (1.0 - ps)
            } else {
                ps.powi(l as i32)
            };
            let lik: f64 = ratio[..n].iter().product();
            weights.push((self.r0 * p_death * lik, n));
        }
        let absent = 1.0 - self.r0;
        let alive: f64 = weights.iter().map(|(w, _)| w).sum();
        let existence = alive / (alive + absent);
        let parts: Vec<(f64, Vector4<f64>, Matrix4<f64>)> = weights
            .iter()
            .map(|&(w, n)| {
                let (m, p) = self.batch(n);
                (w / alive, m, p)
            })
            .collect();
        let mean: Vector4<f64> = parts.iter().map(|(w, m, _)| m * *w).sum();
        let cov: Matrix4<f64> = parts
            .iter()
            .map(|(w, m, p)| (p + (m - mean) * (m - mean).transpose()) * *w)
            .sum();
        (existence, mean, cov)
    }

    fn tracks(&self) -> Vec<Vec<Track>> {
        self.filter()
            .into_iter()
            .map(|(r, m, p)| {
                vec![Track {
                    label: Label::new(0, 0),
                    existence: r,
                    density: Mixture::single(m, p),
                }]
            })
            .collect()
    }
}

fn random_case(rng: &mut rand_chacha::ChaCha8Rng, lag: usize) -> Case {
    let motion = motion(rng.random_range(0.5..0.99));
    let m0 = common::random_vector::<4>(rng, 20.0);
    let mut z = Vec::new();
    let mut x = m0;
    for _ in 0..lag {
        x = motion.f * x;
        // Measurements near the track (detections) or far from it (the
        // target is likely gone), so that existence moves both ways.
        let off = if rng.random_bool(0.7) { 2.0 } else { 40.0 };
        z.push(Vector2::new(x[0], x[1]) + common::random_vector::<2>(rng, off));
    }
    Case {
        motion,
        r0: rng.random_range(0.05..0.95),
        m0,
        p0: common::random_spd::<4>(rng, 3.0),
        rn: Matrix2::identity() * rng.random_range(1.0..9.0),
        kappa: rng.random_range(1e-4..1e-2),
        z,
    }
}

#[test]
fn the_lagged_estimate_is_the_exact_posterior_of_a_bernoulli_target() {
    let mut rng = common::rng(41);
    for case_no in 0..200 {
        let lag = 1 + case_no % 5;
        let case = random_case(&mut rng, lag);
        let (existence, mean, cov) = case.enumerate();
        let tracks = case.tracks();
        let window: Vec<&[Track]> = tracks.iter().map(Vec::as_slice).collect();
        let r: Vec<f64> = tracks.iter().map(|t| t[0].existence).collect();
        assert!(
            (smoothed_existence(&r, case.motion.survival_probability) - existence).abs() < 1e-10,
            "case {case_no}"
        );
        let est = lagged_estimates(&window, &case.motion, 0.0, true);
        assert_eq!(est.len(), 1);
        let e = &est[0];
        assert!(
            (e.existence - existence).abs() < 1e-10,
            "case {case_no}: {} vs {existence}",
            e.existence
        );
        assert!(
            (e.state - mean).norm() < 1e-7 * (1.0 + mean.norm()),
            "case {case_no}: {} vs {mean}",
            e.state
        );
        assert!(
            (e.covariance - cov).norm() < 1e-7 * (1.0 + cov.norm()),
            "case {case_no}"
        );
    }
}

#[test]
fn a_track_that_vanishes_keeps_the_chance_it_existed() {
    // Gone at the next scan: r(k | k+1) = r (1 − P_S) / (1 − r P_S).
    let (r, ps) = (0.6, 0.9);
    let expected = r * (1.0 - ps) / (1.0 - r * ps);
    assert!((smoothed_existence(&[r, 0.0], ps) - expected).abs() < 1e-15);
    // Confirmed at the next scan: it existed.
    assert!((smoothed_existence(&[0.3, 1.0], ps) - 1.0).abs() < 1e-15);
    // The formula at lag 1.
    let (r0, r1) = (0.4975, 0.98);
    let formula = r1 + (1.0 - r1) * r0 * (1.0 - ps) / (1.0 - r0 * ps);
    assert!((smoothed_existence(&[r0, r1], ps) - formula).abs() < 1e-15);
}

fn random_scans(rng: &mut rand_chacha::ChaCha8Rng, scans: usize) -> Vec<Vec<Track>> {
    // Labels born, kept and dropped at random, as a filter's posteriors.
    let mut alive: Vec<Label> = Vec::new();
    (0..scans)
        .map(|k| {
            alive.retain(|_| rng.random_bool(0.85));
            for i in 0..rng.random_range(0..3) {
                alive.push(Label::new(k as u32, i));
            }
            alive
                .iter()
                .map(|&label| Track {
                    label,
                    existence: rng.random_range(0.0..1.0),
                    density: Mixture::single(
                        common::random_vector::<4>(rng, 100.0),
                        common::random_spd::<4>(rng, 2.0),
                    ),
                })
                .collect()
        })
        .collect()
}

#[test]
fn lag_zero_is_the_filtering_estimate_and_every_scan_is_reported_once() {
    let mut rng = common::rng(7);
    let scans = random_scans(&mut rng, 30);
    let m = motion(0.95);
    let rule = ReportRule {
        threshold: 0.5,
        one_report: false,
    };
    let mut zero = FixedLag::new(0, m.clone(), rule, true);
    for (k, tracks) in scans.iter().enumerate() {
        assert_eq!(
            zero.push(k as f64, tracks.clone()),
            Some(extract_estimates(tracks, 0.5))
        );
    }
    assert!(zero.finish().is_empty());

    for lag in 1..4 {
        let mut fl = FixedLag::new(lag, m.clone(), rule, false);
        let mut out: Vec<_> = scans
            .iter()
            .enumerate()
            .filter_map(|(k, t)| fl.push(k as f64, t.clone()))
            .collect();
        assert_eq!(out.len(), scans.len() - lag);
        out.extend(fl.finish());
        assert_eq!(out.len(), scans.len());
        for (k, est) in out.iter().enumerate() {
            let window: Vec<&[Track]> = scans[k..(k + lag + 1).min(scans.len())]
                .iter()
                .map(Vec::as_slice)
                .collect();
            assert_eq!(*est, lagged_estimates(&window, &m, 0.5, false), "lag {lag}, scan {k}");
            // A label reported at k was in scan k's posterior.
            assert!(est.iter().all(|e| scans[k].iter().any(|t| Some(t.label) == e.label)));
        }
    }
}

#[test]
fn an_adaptive_birth_is_reported_at_the_scan_of_its_measurement() {
    let m = motion(0.95);
    let mean = Vector4::new(100.0, -50.0, 10.0, 5.0);
    let cov = Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 25.0, 25.0));
    let born = |r: f64| Track {
        label: Label::new(1, 0),
        existence: r,
        density: Mixture::single(mean, cov),
    };
    let old = Track {
        label: Label::new(0, 0),
        existence: 0.99,
        density: Mixture::single(Vector4::new(-300.0, 0.0, 0.0, 0.0), cov),
    };
    let scan0 = vec![old.clone()];
    let scan1 = vec![old.clone(), born(0.9)];
    let est = lagged_estimates(&[&scan0, &scan1], &m, 0.5, true);
    assert_eq!(est.len(), 2);
    let b = est.iter().find(|e| e.label == Some(Label::new(1, 0))).unwrap();
    // Carried back one scan: x_k = F⁻¹ (x_{k+1} − w), w ~ N(0, Q).
    let back = m.f.try_inverse().unwrap();
    assert_eq!(b.existence, 0.9);
    assert!((b.state - Vector4::new(100.0 - 10.0, -50.0 - 5.0, 10.0, 5.0)).norm() < 1e-12);
    assert!((b.covariance - back * (cov + m.q) * back.transpose()).norm() < 1e-9);
    // Not with prior birth (a prior birth is no measurement of the scan
    // before), nor below the threshold.
    assert_eq!(lagged_estimates(&[&scan0, &scan1], &m, 0.5, false).len(), 1);
    assert_eq!(lagged_estimates(&[&scan0, &[old, born(0.3)]], &m, 0.5, true).len(), 1);
}

fn at(label: u32, r: f64, x: f64, y: f64, var: f64) -> Estimate {
    Estimate {
        label: Some(Label::new(0, label)),
        existence: r,
        state: Vector4::new(x, y, 0.0, 0.0),
        covariance: Matrix4::identity() * var,
    }
}

/// The groups of mutually gated candidates, by brute force over all pairs.
fn groups_brute(c: &[Estimate]) -> Vec<Vec<usize>> {
    let gated = |a: &Estimate, b: &Estimate| {
        let d = Vector2::new(a.state[0] - b.state[0], a.state[1] - b.state[1]);
        let s = Matrix2::new(
            a.covariance[(0, 0)] + b.covariance[(0, 0)],
            a.covariance[(0, 1)] + b.covariance[(0, 1)],
            a.covariance[(1, 0)] + b.covariance[(1, 0)],
            a.covariance[(1, 1)] + b.covariance[(1, 1)],
        );
        (d.transpose() * s.try_inverse().unwrap() * d)[0] <= 9.21
    };
    let mut group: Vec<usize> = (0..c.len()).collect();
    // Relabel until stable: each element takes the smallest group id among
    // the elements gated with it.
    loop {
        let mut changed = false;
        for i in 0..c.len() {
            for j in 0..c.len() {
                if gated(&c[i], &c[j]) && group[j] < group[i] {
                    group[i] = group[j];
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    let mut out: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for (i, g) in group.into_iter().enumerate() {
        out.entry(g).or_default().push(i);
    }
    out.into_values().collect()
}

#[test]
fn a_split_target_is_reported_once() {
    // The split birth: 0.4989 and 0.0108 at one place, 1 − (1 − r1)(1 − r2) = 0.5043.
    let split = vec![at(0, 0.4989, 10.0, 10.0, 2.0), at(1, 0.0108, 11.0, 9.5, 2.0)];
    let out = one_report(split.clone(), 0.5);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].label, Some(Label::new(0, 0)));
    assert!((out[0].existence - (1.0 - 0.5011 * 0.9892)).abs() < 1e-12);
    // Far apart, they are two unconfirmed tracks.
    let apart = vec![at(0, 0.4989, 10.0, 10.0, 2.0), at(1, 0.0108, 110.0, 9.5, 2.0)];
    assert!(one_report(apart, 0.5).is_empty());
    // Two confirmed tracks side by side are both reported, and a weak one
    // beside a confirmed one adds nothing.
    let pair = vec![
        at(0, 0.9, 0.0, 0.0, 2.0),
        at(1, 0.8, 1.0, 0.0, 2.0),
        at(2, 0.45, 0.5, 0.5, 2.0),
    ];
    assert_eq!(one_report(pair, 0.5).len(), 2);

    // Random scenes against the rule applied to brute-force groups.
    let mut rng = common::rng(5);
    for _ in 0..300 {
        let n = rng.random_range(0..12);
        let c: Vec<Estimate> = (0..n)
            .map(|i| {
                at(
                    i,
                    rng.random_range(0.0..0.8),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(1.0..20.0),
                )
            })
            .collect();
        let mut expected: Vec<(Option<Label>, f64)> = c
            .iter()
            .filter(|e| e.existence >= 0.5)
            .map(|e| (e.label, e.existence))
            .collect();
        for g in groups_brute(&c) {
            if g.len() < 2 || g.iter().any(|&i| c[i].existence >= 0.5) {
                continue;
            }
            let union = 1.0 - g.iter().map(|&i| 1.0 - c[i].existence).product::<f64>();
            let best = *g
                .iter()
                .max_by(|&&a, &&b| c[a].existence.total_cmp(&c[b].existence))
                .unwrap();
            if union >= 0.5 {
                expected.push((c[best].label, union));
            }
        }
        let mut got: Vec<(Option<Label>, f64)> = one_report(c.clone(), 0.5)
            .iter()
            .map(|e| (e.label, e.existence))
            .collect();
        expected.sort_by_key(|e| e.0);
        got.sort_by_key(|e| e.0);
        assert_eq!(got.len(), expected.len());
        for (g, e) in got.iter().zip(&expected) {
            assert_eq!(g.0, e.0);
            assert!((g.1 - e.1).abs() < 1e-12);
        }
    }
}

/// Scans 0.5 s apart under a model of period 1 s are smoothed as under a
/// model of period 0.5 s with P_S^½: the smoother takes each step's own
/// motion (docs/math.md section 17).
#[test]
fn scans_at_half_the_period_are_smoothed_with_the_motion_over_half_a_period() {
    let mut rng = common::rng(11);
    let scans = random_scans(&mut rng, 6);
    let (whole, half) = (
        MotionModel::constant_velocity(1.0, 2.0, 0.9),
        MotionModel::constant_velocity(0.5, 2.0, 0.9f64.sqrt()),
    );
    let rule = ReportRule {
        threshold: 0.0,
        one_report: false,
    };
    let mut timed = FixedLag::new(2, whole, rule, true);
    for (k, tracks) in scans.iter().enumerate() {
        let Some(est) = timed.push(0.5 * k as f64, tracks.clone()) else {
            continue;
        };
        let window: Vec<&[Track]> = scans[k - 2..=k].iter().map(Vec::as_slice).collect();
        let want = lagged_estimates(&window, &half, 0.0, true);
        assert_eq!(est.len(), want.len());
        for (a, b) in est.iter().zip(&want) {
            assert_eq!(a.label, b.label);
            assert!((a.existence - b.existence).abs() < 1e-12);
            assert!((a.state - b.state).abs().max() < 1e-9 * (1.0 + b.state.abs().max()));
            assert!((a.covariance - b.covariance).abs().max() < 1e-9 * (1.0 + b.covariance.abs().max()));
        }
    }
}
