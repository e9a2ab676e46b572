//! Scenario generation (`labelfuse generate`): random straight-line targets
//! in a region whose area grows with the number of targets, so that target
//! density, and with it the difficulty per target, stays that of scenario 2
//! (five targets in 2 km × 2 km) at any size.
//!
//! The output is a scenario file: the same seed gives the same file.

use std::fmt::Write as _;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::models::{BirthKind, BirthLocation, MeasurementKind};
use crate::types::TargetSpec;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateSpec {
    pub targets: usize,
    pub sensors: usize,
    /// λc, mean clutter reports per scan and sensor.
    pub clutter_rate: f64,
    pub birth: BirthKind,
    pub scans: u32,
    pub seed: u64,
    /// Where the sensors look from and how: on the region's border, facing
    /// its centre.
    pub sensor_view: SensorView,
}

/// The generated sensors' model and field of view.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorView {
    pub model: MeasurementKind,
    /// Field of view, full angle (degrees); `None` with no `max_range`: the
    /// whole region.
    pub fov_deg: Option<f64>,
    /// Field of view's range (m); default with `fov_deg`: the region's diagonal.
    pub max_range: Option<f64>,
}

impl GenerateSpec {
    /// Every option that cannot make a scenario, as `--option: why`.
    pub fn problems(&self) -> Vec<String> {
        use super::config::ceilings;
        let mut out = Vec::new();
        if self.targets > ceilings::TARGETS {
            out.push(format!(
                "--targets: at most {}, found {}",
                ceilings::TARGETS,
                self.targets
            ));
        }
        if self.targets == 0 && self.birth == BirthKind::Prior {
            out.push("--targets: prior birth puts its locations at target birth points; give at least 1 target or --birth adaptive".into());
        }
        if !(1..=ceilings::SENSORS).contains(&self.sensors) {
            out.push(format!(
                "--sensors: expected 1 to {}, found {}",
                ceilings::SENSORS,
                self.sensors
            ));
        }
        if !(self.clutter_rate.is_finite() && (0.0..=ceilings::CLUTTER_RATE).contains(&self.clutter_rate)) {
            out.push(format!(
                "--clutter: expected a rate from 0 to {}, found {}",
                ceilings::CLUTTER_RATE,
                self.clutter_rate
            ));
        }
        if let Some(f) = self.sensor_view.fov_deg.filter(|f| !(*f > 0.0 && *f <= 360.0)) {
            out.push(format!("--fov-deg: expected an angle in (0, 360] degrees, found {f}"));
        }
        if let Some(r) = self.sensor_view.max_range.filter(|r| !(r.is_finite() && *r > 0.0)) {
            out.push(format!("--max-range: expected a positive range (m), found {r}"));
        }
        if self.scans == 0 || self.scans as usize > ceilings::SCANS {
            out.push(format!(
                "--scans: expected 1 to {}, found {}",
                ceilings::SCANS,
                self.scans
            ));
        }
        out
    }
}

/// Side of the square region (m): 2000 m for 5 targets, scaled by √(N/5).
pub fn region_side(targets: usize) -> f64 {
    2000.0 * (targets.max(1) as f64 / 5.0).sqrt()
}

/// Targets' speeds are drawn from this range (m/s), scenario 2's speeds.
const SPEED: [f64; 2] = [5.0, 25.0];

/// The generated targets: half are present from scan 0, the others are born
/// at staggered scans over the first third of the run; a quarter die during
/// the last third. Each moves in a straight line at up to 25 m/s between two
/// points of the region (kept 5 % from its edges), so it never leaves it.
pub fn generate_targets(spec: &GenerateSpec) -> Vec<TargetSpec> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let half = region_side(spec.targets) / 2.0;
    let inner = 0.95 * half;
    let scans = spec.scans.max(1);
    (0..spec.targets)
        .map(|i| {
            let born = if i % 2 == 0 {
                0
            } else {
                rng.random_range(0..scans.div_ceil(3))
            };
            let dies = if i % 4 == 3 {
                rng.random_range((2 * scans / 3).max(born + 1)..=scans)
            } else {
                scans
            };
            let duration = f64::from(dies - born - 1).max(1.0);
            let start = [rng.random_range(-inner..=inner), rng.random_range(-inner..=inner)];
            // A random heading and speed whose end point is inside; after a
            // few misses, towards a random point of the region, slowed down
            // if needed so as to stop short of it. Either way the segment
            // lies in the (convex) region.
            let mut velocity = None;
            for _ in 0..16 {
                let heading = rng.random_range(0.0..std::f64::consts::TAU);
                let speed = rng.random_range(SPEED[0]..=SPEED[1]);
                let v = [speed * heading.cos(), speed * heading.sin()];
                let end = [start[0] + v[0] * duration, start[1] + v[1] * duration];
                if end.iter().all(|e| e.abs() <= inner) {
                    velocity = Some(v);
                    break;
                }
            }
            let v = velocity.unwrap_or_else(|| {
                let aim = [rng.random_range(-inner..=inner), rng.random_range(-inner..=inner)];
                let (dx, dy) = (aim[0] - start[0], aim[1] - start[1]);
                let distance = dx.hypot(dy).max(f64::MIN_POSITIVE);
                let speed = SPEED[1].min(distance / duration);
                [speed * dx / distance, speed * dy / distance]
            });
            TargetSpec {
                born,
                dies,
                state: [start[0], start[1], v[0], v[1]],
            }
        })
        .collect()
}

/// Prior birth: one location at every target's birth point, with a velocity
/// spread that covers the generated speeds.
pub fn birth_locations(targets: &[TargetSpec]) -> Vec<BirthLocation> {
    targets
        .iter()
        .map(|t| BirthLocation {
            velocity_std: SPEED[1] / 2.0,
            ..BirthLocation::at([t.state[0], t.state[1]])
        })
        .collect()
}

/// The scenario's name: `generated-n<N>-s<S>-c<λ>-<birth>`.
pub fn scenario_name(spec: &GenerateSpec) -> String {
    let birth = match spec.birth {
        BirthKind::Adaptive => "adaptive",
        BirthKind::Prior => "prior",
    };
    format!(
        "generated-n{}-s{}-c{}-{birth}",
        spec.targets, spec.sensors, spec.clutter_rate
    )
}

/// The scenario file's text: the generated keys, every other key at its
/// default (docs/math.md section 11).
pub fn scenario_toml(spec: &GenerateSpec) -> String {
    let targets = generate_targets(spec);
    let half = region_side(spec.targets) / 2.0;
    let mut s = String::new();
    let w = &mut s;
    // Writing to a String cannot fail.
    let _ = writeln!(
        w,
        "# Generated by `labelfuse generate --targets {} --sensors {} --clutter {} --birth {} --scans {} --seed {}{}`.",
        spec.targets,
        spec.sensors,
        spec.clutter_rate,
        if spec.birth == BirthKind::Prior {
            "prior"
        } else {
            "adaptive"
        },
        spec.scans,
        spec.seed,
        view_flags(&spec.sensor_view)
    );
    let _ = writeln!(
        w,
        "# Region side 2000·√(N/5) m keeps scenario 2's target density. Every key\n\
         # not written here takes its default (docs/math.md section 11).\n"
    );
    let _ = writeln!(w, "name = \"{}\"", scenario_name(spec));
    let _ = writeln!(w, "scans = {}", spec.scans);
    let _ = writeln!(w, "seed = {}", spec.seed);
    let _ = writeln!(w, "runs = 20\n");
    let _ = writeln!(
        w,
        "[region]\nx = [{:?}, {:?}]\ny = [{:?}, {:?}]\n",
        -half, half, -half, half
    );
    sensors_toml(w, spec, half);
    for t in &targets {
        let [px, py, vx, vy] = t.state;
        let _ = writeln!(
            w,
            "[[targets]]\nborn = {}\ndies = {}\nstate = [{px:.3}, {py:.3}, {vx:.3}, {vy:.3}]\n",
            t.born, t.dies
        );
    }
    match spec.birth {
        BirthKind::Adaptive => {
            let _ = writeln!(w, "[birth]\nkind = \"adaptive\"");
        }
        BirthKind::Prior => {
            let _ = writeln!(w, "[birth]\nkind = \"prior\"\n");
            for l in birth_locations(&targets) {
                let _ = writeln!(
                    w,
                    "[[birth.locations]]\nposition = [{:.3}, {:.3}]\nvelocity_std = {:?}\n",
                    l.position[0], l.position[1], l.velocity_std
                );
            }
        }
    }
    s
}

/// `[sensor]` and the `[[sensors]]`: evenly around the region's border
/// (half side `half`), facing its centre.
fn sensors_toml(w: &mut String, spec: &GenerateSpec, half: f64) {
    let view = &spec.sensor_view;
    let _ = write!(w, "[sensor]\nclutter_rate = {:?}\n", spec.clutter_rate);
    if view.model == MeasurementKind::RangeBearing {
        let _ = write!(w, "model = \"range_bearing\"\nrange_std = 10.0\nbearing_std = 0.01\n");
    }
    let _ = writeln!(w);
    let fov = (view.fov_deg.is_some() || view.max_range.is_some()).then(|| {
        let half_angle = view.fov_deg.map_or(std::f64::consts::PI, |d| (d / 2.0).to_radians());
        (
            half_angle,
            view.max_range.unwrap_or(2.0 * half * std::f64::consts::SQRT_2),
        )
    });
    for id in 1..=spec.sensors {
        // Sensors evenly around the region's border, facing its centre.
        let angle = std::f64::consts::TAU * (id - 1) as f64 / spec.sensors as f64;
        let _ = write!(
            w,
            "[[sensors]]\nid = {id}\nposition = [{:.1}, {:.1}]\n",
            half * angle.cos(),
            half * angle.sin()
        );
        if let Some((half_angle, max_range)) = fov {
            let facing = crate::numerics::kalman::wrap_angle(angle + std::f64::consts::PI);
            let _ = writeln!(
                w,
                "field_of_view = {{ max_range = {max_range:?}, orientation = {facing:?}, half_angle = {half_angle:?} }}"
            );
        }
        let _ = writeln!(w);
    }
}

/// The command-line flags of a sensor view that is not the default.
fn view_flags(view: &SensorView) -> String {
    let mut out = String::new();
    if view.model == MeasurementKind::RangeBearing {
        out.push_str(" --sensor-model range-bearing");
    }
    if let Some(d) = view.fov_deg {
        let _ = write!(out, " --fov-deg {d}");
    }
    if let Some(r) = view.max_range {
        let _ = write!(out, " --max-range {r}");
    }
    out
}

/// A network file running the generated scenario as processes: one sensor
/// node per sensor and one fusion node fusing them all, at `period_ms` per
/// scan, in iceoryx2 domain `domain`. `scenario` is the scenario file's path
/// relative to the network file.
pub fn network_toml(spec: &GenerateSpec, scenario: &str, period_ms: u64, domain: &str) -> String {
    let ids: Vec<String> = (1..=spec.sensors).map(|i| i.to_string()).collect();
    let mut s = String::new();
    let w = &mut s;
    let _ = writeln!(
        w,
        "# The generated scenario as processes (`labelfuse launch --config <this file>`);\n\
         # every key not written here takes its default (see config/networks/scenario2.toml).\n"
    );
    // Node names are part of service names: short, from the sizes.
    let _ = writeln!(w, "name = \"gen-n{}-s{}\"", spec.targets, spec.sensors);
    let _ = writeln!(w, "scenario = \"{scenario}\"");
    let _ = writeln!(w, "domain = \"{domain}\"");
    let _ = writeln!(w, "scan_period_ms = {period_ms}");
    // Many sensor nodes share the host's cores, so one scan's messages
    // spread over most of a period: wait for them up to 80 % of it.
    let _ = writeln!(w, "deadline_ms = {}", (period_ms * 4 / 5).max(20));
    // A posterior of a thousand targets and their births is about a megabyte.
    let _ = writeln!(w, "max_message_bytes = {}\n", 16 << 20);
    for id in &ids {
        let _ = writeln!(w, "[[sensors]]\nid = {id}\n");
    }
    let _ = writeln!(w, "[[fusion]]\nid = \"center\"\nsensors = [{}]", ids.join(", "));
    s
}
