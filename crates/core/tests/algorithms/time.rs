//! Time-driven filters (docs/math.md section 17): the motion over any Δt
//! against the white-noise-acceleration closed forms, survival and birth
//! composing over split intervals, the reference period reproduced bit for
//! bit, and a scan that does not move forward in time refused.

use labelfuse::filter::{Filter, FilterError, LmbFilter, LmbParams};
use labelfuse::models::{BirthLocation, BirthModel, MotionModel, Region, SensorModel};
use labelfuse::numerics::gaussian::Mixture;
use labelfuse::types::{Label, Track};
use nalgebra::{Matrix4, Vector4};

const SIGMA_V: f64 = 2.0;

fn motion() -> MotionModel {
    MotionModel::constant_velocity(1.0, SIGMA_V, 0.9)
}

/// F and Q of one axis pair written out, entry by entry, for `dt`.
fn closed_form(dt: f64) -> (Matrix4<f64>, Matrix4<f64>) {
    let s2 = SIGMA_V * SIGMA_V;
    let mut f = Matrix4::identity();
    let mut q = Matrix4::zeros();
    for axis in 0..2 {
        let (p, v) = (axis, axis + 2);
        f[(p, v)] = dt;
        q[(p, p)] = s2 * dt * dt * dt * dt / 4.0;
        q[(p, v)] = s2 * dt * dt * dt / 2.0;
        q[(v, p)] = s2 * dt * dt * dt / 2.0;
        q[(v, v)] = s2 * dt * dt;
    }
    (f, q)
}

#[test]
fn the_motion_over_any_interval_is_the_closed_form() {
    let m = motion();
    for dt in [0.01, 0.25, 0.5, 0.8, 1.3, 2.0, 7.5] {
        let t = m.over(dt);
        let (f, q) = closed_form(dt);
        assert!((t.f - f).abs().max() < 1e-15, "F({dt})");
        assert!((t.q - q).abs().max() < 1e-12 * q.abs().max(), "Q({dt})");
        assert!((t.survival - 0.9f64.powf(dt)).abs() < 1e-15, "P_S over {dt}");
        assert!((t.periods - dt).abs() < 1e-15);
    }
}

/// Within 10⁻⁹ Δ of the reference period the transition is the model's own
/// F, Q and P_S, bit for bit (k·Δ − (k−1)·Δ is not Δ in floating point).
#[test]
fn the_reference_period_is_the_models_own_motion_bit_for_bit() {
    let mut m = MotionModel::constant_velocity(0.1, SIGMA_V, 0.99);
    // A model whose Q is not the closed form's: still taken as it is.
    m.q += Matrix4::identity() * 0.3;
    let dt = 3.0 * 0.1 - 2.0 * 0.1;
    assert_ne!(dt, 0.1, "the case this is about");
    let t = m.over(dt);
    assert_eq!(
        (t.f, t.q, t.survival, t.periods),
        (m.f, m.q, m.survival_probability, 1.0)
    );
    assert_eq!(t.per_interval(0.123), 0.123);
    // Further off, the closed form.
    assert_ne!(m.over(0.1 * (1.0 + 1e-6)).q, m.q);
}

/// Two steps of Δt/2 make one of Δt in F, P_S and the birth probability.
/// Q does not compose: the acceleration is constant within a step, so two
/// half steps have two independent accelerations; per axis their Q is
/// σv² [[5h⁴/2, 2h³], [2h³, 2h²]] with h = Δt/2, against one step's
/// σv² [[4h⁴, 4h³], [4h³, 4h²]].
#[test]
fn survival_and_birth_compose_over_split_intervals_and_q_as_derived() {
    let m = motion();
    for dt in [0.4, 1.0, 2.6] {
        let (whole, half) = (m.over(dt), m.over(dt / 2.0));
        assert!((half.f * half.f - whole.f).abs().max() < 1e-15);
        assert!((half.survival * half.survival - whole.survival).abs() < 1e-15);
        for r_b in [0.001, 0.03, 0.5] {
            let (rw, rh) = (whole.per_interval(r_b), half.per_interval(r_b));
            // No birth in either half is no birth in the whole.
            assert!(
                ((1.0 - rh) * (1.0 - rh) - (1.0 - rw)).abs() < 1e-15,
                "r_B {r_b} over {dt}"
            );
        }
        let two = half.f * half.q * half.f.transpose() + half.q;
        let (h, s2) = (dt / 2.0, SIGMA_V * SIGMA_V);
        let expected = [(0, 0, 2.5 * h.powi(4)), (0, 2, 2.0 * h.powi(3)), (2, 2, 2.0 * h * h)];
        for (i, j, v) in expected {
            assert!(
                (two[(i, j)] - s2 * v).abs() < 1e-12 * s2 * v.max(1.0),
                "({i},{j}) over {dt}"
            );
        }
        assert!(whole.q[(0, 0)] > two[(0, 0)]);
    }
}

fn filter(birth: BirthModel) -> LmbFilter {
    let region = Region {
        x: [-1000.0, 1000.0],
        y: [-1000.0, 1000.0],
    };
    let sensor = SensorModel::position(5.0, 0.9, 1.0, region);
    LmbFilter::new(motion(), sensor, LmbParams::default(), birth)
}

fn one_track_filter() -> LmbFilter {
    let mut f = filter(BirthModel::prior(Vec::new()));
    f.set_posterior(vec![Track {
        label: Label::new(0, 0),
        existence: 0.8,
        density: Mixture::single(Vector4::new(0.0, 0.0, 10.0, -4.0), Matrix4::identity() * 4.0),
    }]);
    f
}

/// The prediction over Δt = 0.5 s: the mean moved by half the velocity,
/// P⁺ = F P Fᵀ + Q(Δt), r⁺ = P_S^½ r.
#[test]
fn a_track_is_predicted_over_the_time_since_the_last_scan() {
    let f = one_track_filter();
    let predicted = f.predict(1, &motion().over(0.5));
    let c = &predicted[0].density.components[0];
    assert!((c.mean - Vector4::new(5.0, -2.0, 10.0, -4.0)).abs().max() < 1e-12);
    let (ff, q) = closed_form(0.5);
    let p = ff * Matrix4::identity() * 4.0 * ff.transpose() + q;
    assert!((c.cov - p).abs().max() < 1e-12);
    assert!((predicted[0].existence - 0.8 * 0.9f64.sqrt()).abs() < 1e-15);
}

/// Prior birth over a shorter interval: r_B per reference period made
/// r_B(Δt) = 1 − (1 − r_B)^(Δt/Δ), so a sensor twice as fast adds
/// births at the same rate per second.
#[test]
fn prior_birth_existence_follows_the_interval() {
    let f = filter(BirthModel::prior(vec![BirthLocation {
        position: [0.0, 0.0],
        velocity: [0.0, 0.0],
        position_std: 10.0,
        velocity_std: 1.0,
        existence: 0.2,
    }]));
    let born = f.predict(0, &motion().over(0.25));
    assert!((born[0].existence - (1.0 - 0.8f64.powf(0.25))).abs() < 1e-15);
    assert_eq!(f.predict(0, &motion().over(1.0))[0].existence, 0.2);
}

/// A scan at or before the last one's time, or at a time that is not a
/// number, is refused, naming the scan and both times; the filter is left
/// as it was.
#[test]
fn a_scan_not_after_the_previous_one_is_refused_with_both_times() {
    let mut f = one_track_filter();
    f.step(0, 10.0, &[]).unwrap();
    let before = f.posterior().to_vec();
    for t in [10.0, 9.5, f64::NAN] {
        let e = f.step(1, t, &[]).unwrap_err();
        assert!(
            matches!(e, FilterError::Time { scan: 1, previous: Some(p), .. } if p == 10.0),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains("scan 1") && text.contains("10 s"), "{text}");
        assert_eq!(f.posterior(), &before[..]);
    }
    f.step(1, 10.5, &[]).unwrap();
}
