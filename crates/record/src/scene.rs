//! What Foxglove draws of a consensus: a `foxglove.SceneUpdate` (JSON, on
//! the schema in `schemas/scene_update.json`) with one entity per reported
//! track (its 2σ position ellipse, a dot, and a text with its label,
//! existence and sources) and one for the sensors (where they stand, their
//! fields of view) and the region. Every update first deletes all earlier
//! entities, so a track that ends disappears. No I/O here.

use std::collections::HashMap;
use std::f64::consts::PI;

use serde_json::{Value, json};

use labelfuse::eval::Scenario;
use labelfuse::io::colour::label_rgb;
use labelfuse::types::{Ellipse, Source, extract_estimates};
use labelfuse_daemon::wire::WireTrack;

/// The frame every entity is drawn in: the scenario's plane, z up.
pub const FRAME: &str = "map";

/// The schema of [`scene_update`]'s messages: its name and JSON Schema.
pub const SCHEMA: (&str, &str) = ("foxglove.SceneUpdate", include_str!("../schemas/scene_update.json"));

/// Points on an arc of a field of view's outline.
const ARC_POINTS: usize = 48;

/// The fixed part of the picture: the region and the sensors.
#[derive(Clone, Debug)]
pub struct Geometry {
    /// `[x_min, x_max, y_min, y_max]` (m).
    pub region: [f64; 4],
    pub sensors: Vec<SensorDrawing>,
    /// Tracks below this existence are not drawn (the scenario's
    /// estimate threshold, as the page and the consensus file use).
    pub threshold: f64,
}

/// A sensor as drawn.
#[derive(Clone, Debug)]
pub struct SensorDrawing {
    pub id: u32,
    /// Where it stands, if the scenario says.
    pub position: Option<[f64; 2]>,
    /// Its field of view's outline; none: the whole region.
    pub outline: Option<Vec<[f64; 2]>>,
}

impl Geometry {
    pub fn of_scenario(sc: &Scenario) -> Self {
        let r = &sc.region;
        Self {
            region: [r.x[0], r.x[1], r.y[0], r.y[1]],
            sensors: sc
                .sensors
                .iter()
                .map(|s| {
                    let origin = s.position.unwrap_or(s.model.origin);
                    let outline = s
                        .model
                        .field_of_view
                        .map(|f| fov_outline(origin, f.min_range, f.max_range, f.orientation, f.half_angle));
                    SensorDrawing {
                        id: s.id,
                        position: s.position,
                        outline,
                    }
                })
                .collect(),
            threshold: sc.filter.estimate_threshold,
        }
    }
}

/// The closed outline of the annular sector `[min, max]` in range within
/// `±half` of `orientation`, seen from `origin`: the outer arc, then the
/// inner one back (a point when `min` is 0). All around (`half ≥ π`), the
/// outer circle alone.
pub fn fov_outline(origin: [f64; 2], min: f64, max: f64, orientation: f64, half: f64) -> Vec<[f64; 2]> {
    let at = |r: f64, a: f64| [origin[0] + r * a.cos(), origin[1] + r * a.sin()];
    let half = half.min(PI);
    let step = |i: usize| orientation - half + 2.0 * half * i as f64 / ARC_POINTS as f64;
    let mut points: Vec<[f64; 2]> = (0..=ARC_POINTS).map(|i| at(max, step(i))).collect();
    if half < PI {
        points.extend((0..=ARC_POINTS).rev().map(|i| at(min, step(i))));
    }
    points
}

fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn rgba(rgb: [u8; 3], a: f64) -> Value {
    let c = |v: u8| f64::from(v) / 255.0;
    json!({ "r": c(rgb[0]), "g": c(rgb[1]), "b": c(rgb[2]), "a": a })
}

/// A pose at `(x, y, 0)` turned by `yaw` about z (a unit quaternion).
fn pose(x: f64, y: f64, yaw: f64) -> Value {
    json!({
        "position": { "x": x, "y": y, "z": 0.0 },
        "orientation": { "x": 0.0, "y": 0.0, "z": (0.5 * yaw).sin(), "w": (0.5 * yaw).cos() },
    })
}

fn entity(
    ns: u64,
    id: String,
    metadata: Vec<Value>,
    spheres: Vec<Value>,
    lines: Vec<Value>,
    texts: Vec<Value>,
) -> Value {
    json!({
        "timestamp": time(ns),
        "frame_id": FRAME,
        "id": id,
        "lifetime": time(0),
        "frame_locked": false,
        "metadata": metadata,
        "arrows": [], "cubes": [], "spheres": spheres, "cylinders": [],
        "lines": lines, "triangles": [], "texts": texts, "models": [],
    })
}

fn text(x: f64, y: f64, rgb: [u8; 3], text: String) -> Value {
    json!({
        "pose": pose(x, y, 0.0), "billboard": true, "font_size": 12.0,
        "scale_invariant": true, "color": rgba(rgb, 1.0), "text": text,
    })
}

fn line(kind: u8, points: &[[f64; 2]], thickness: f64, rgb: [u8; 3]) -> Value {
    json!({
        "type": kind, "pose": pose(0.0, 0.0, 0.0), "thickness": thickness,
        "scale_invariant": true,
        "points": points.iter().map(|p| json!({ "x": p[0], "y": p[1], "z": 0.0 })).collect::<Vec<_>>(),
        "color": rgba(rgb, 1.0), "colors": [], "indices": [],
    })
}

const LINE_STRIP: u8 = 0;
const LINE_LOOP: u8 = 1;
const GREY: [u8; 3] = [120, 120, 120];

fn source_name(s: Source) -> String {
    match s {
        Source::Sensor(id) => format!("s{id}"),
        Source::Fusion(i) => format!("f{i}"),
    }
}

/// The scene of one consensus sent at `sent_ns`: the region and sensors,
/// and every track of existence at least the threshold.
pub fn scene_update(geometry: &Geometry, sent_ns: u64, tracks: &[WireTrack]) -> Vec<u8> {
    let [x0, x1, y0, y1] = geometry.region;
    // A dot big enough to see in the whole region's view.
    let dot = 0.004 * (x1 - x0).max(y1 - y0);
    let mut entities = Vec::with_capacity(tracks.len() + 1);
    let region = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
    let mut lines = vec![line(LINE_LOOP, &region, 1.0, GREY)];
    let mut texts = Vec::new();
    for s in &geometry.sensors {
        if let Some(o) = &s.outline {
            lines.push(line(LINE_STRIP, o, 1.0, GREY));
        }
        if let Some([x, y]) = s.position {
            texts.push(text(x, y, GREY, format!("sensor {}", s.id)));
        }
    }
    entities.push(entity(sent_ns, "sensors".into(), vec![], vec![], lines, texts));
    // Drawn as every other output reports a track (`extract_estimates`:
    // existence at least the threshold, at the mean of the heaviest
    // component, with its covariance), with the wire's sources beside.
    let owned: Vec<_> = tracks.iter().map(WireTrack::to_track).collect();
    let sources_of: HashMap<[u32; 2], &[(Source, [u32; 2])]> =
        tracks.iter().map(|t| (t.label, t.sources.as_slice())).collect();
    for e in extract_estimates(&owned, geometry.threshold) {
        let Some(l) = e.label else { continue };
        let key = [l.birth_scan, l.index];
        let (mx, my) = (e.state[0], e.state[1]);
        let rgb = label_rgb(key);
        let label = format!("{}:{}", key[0], key[1]);
        let sources: Vec<String> = sources_of
            .get(&key)
            .copied()
            .unwrap_or_default()
            .iter()
            .map(|&(s, l)| format!("{}/{}:{}", source_name(s), l[0], l[1]))
            .collect();
        let mut spheres = vec![json!({
            "pose": pose(mx, my, 0.0), "size": { "x": dot, "y": dot, "z": dot }, "color": rgba(rgb, 1.0),
        })];
        if let Some(el) = Ellipse::of_state_cov(&e.covariance) {
            spheres.push(json!({
                "pose": pose(mx, my, el.angle),
                "size": { "x": 2.0 * el.a, "y": 2.0 * el.b, "z": 0.01 * el.b },
                "color": rgba(rgb, 0.35),
            }));
        }
        let metadata = vec![
            json!({ "key": "label", "value": label }),
            json!({ "key": "existence", "value": format!("{:.4}", e.existence) }),
            json!({ "key": "sources", "value": sources.join(" ") }),
        ];
        let texts = vec![text(mx, my, rgb, format!("{label} r={:.2}", e.existence))];
        entities.push(entity(
            sent_ns,
            format!("track/{label}"),
            metadata,
            spheres,
            vec![],
            texts,
        ));
    }
    let update = json!({
        "deletions": [{ "timestamp": time(sent_ns), "type": 1, "id": "" }],
        "entities": entities,
    });
    serde_json::to_vec(&update).expect("a scene serialises")
}

#[cfg(test)]
mod tests {
    use super::*;
    use labelfuse_daemon::wire::WireComponent;

    fn component(weight: f64, mean: [f64; 4], p: f64, q: f64, s: f64) -> WireComponent {
        let mut cov = [0.0; 16];
        cov[0] = p;
        cov[1] = q;
        cov[4] = q;
        cov[5] = s;
        cov[10] = 1.0;
        cov[15] = 1.0;
        WireComponent { weight, mean, cov }
    }

    #[test]
    fn a_track_is_drawn_at_its_heaviest_component() {
        let t = WireTrack {
            label: [1, 0],
            existence: 0.9,
            components: vec![
                component(0.25, [0.0, 0.0, 0.0, 0.0], 4.0, 1.0, 2.0),
                component(0.75, [4.0, -2.0, 0.0, 0.0], 9.0, 0.0, 1.0),
            ],
            sources: vec![],
        };
        let geometry = Geometry {
            region: [-10.0, 10.0, -10.0, 10.0],
            sensors: vec![],
            threshold: 0.5,
        };
        let v: Value = serde_json::from_slice(&scene_update(&geometry, 0, &[t])).unwrap();
        let ellipse = &v["entities"][1]["spheres"][1];
        assert_eq!(ellipse["pose"]["position"], json!({"x": 4.0, "y": -2.0, "z": 0.0}));
        // The heavier component's P = diag(9, 1): semi-axes 2·3 and 2·1.
        assert_eq!(
            (ellipse["size"]["x"].as_f64(), ellipse["size"]["y"].as_f64()),
            (Some(12.0), Some(4.0))
        );
    }

    #[test]
    fn a_sector_outline_stays_on_its_arcs_and_within_its_angles() {
        let (o, min, max, dir, half) = ([10.0, -5.0], 50.0, 400.0, 0.7, 0.4);
        let pts = fov_outline(o, min, max, dir, half);
        assert_eq!(pts.len(), 2 * (ARC_POINTS + 1));
        for p in &pts {
            let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
            let r = dx.hypot(dy);
            assert!((r - max).abs() < 1e-9 || (r - min).abs() < 1e-9, "range {r}");
            let off = (dy.atan2(dx) - dir + PI).rem_euclid(2.0 * PI) - PI;
            assert!(off.abs() <= half + 1e-12, "bearing off by {off}");
        }
        let all_around = fov_outline(o, 0.0, max, 0.0, PI);
        assert_eq!(all_around.len(), ARC_POINTS + 1);
        let (first, last) = (all_around[0], all_around[ARC_POINTS]);
        assert!((first[0] - last[0]).abs() < 1e-9 && (first[1] - last[1]).abs() < 1e-9);
    }

    #[test]
    fn a_scene_draws_tracks_above_the_threshold_with_their_ellipse_turned_by_its_angle() {
        let geometry = Geometry {
            region: [-100.0, 100.0, -100.0, 100.0],
            sensors: vec![SensorDrawing {
                id: 1,
                position: Some([0.0, 0.0]),
                outline: None,
            }],
            threshold: 0.5,
        };
        let track = |label, existence| WireTrack {
            label,
            existence,
            components: vec![component(1.0, [5.0, 6.0, 0.0, 0.0], 9.0, 0.0, 1.0)],
            sources: vec![(Source::Sensor(1), [0, 2])],
        };
        let bytes = scene_update(&geometry, 3_000_000_007, &[track([1, 0], 0.9), track([2, 0], 0.1)]);
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        let entities = v["entities"].as_array().unwrap();
        assert_eq!(entities.len(), 2, "the sensors, and the one track above 0.5");
        assert_eq!(entities[1]["id"], "track/1:0");
        assert_eq!(entities[1]["timestamp"], json!({"sec": 3, "nsec": 7}));
        // P = diag(9, 1): semi-axes 2·3 and 2·1 along x, no turn.
        let ellipse = &entities[1]["spheres"][1];
        assert_eq!(ellipse["size"]["x"], 12.0);
        assert_eq!(ellipse["size"]["y"], 4.0);
        assert_eq!(ellipse["pose"]["orientation"]["w"], 1.0);
        assert_eq!(entities[1]["metadata"][2]["value"], "s1/0:2");
        assert_eq!(v["deletions"][0]["type"], 1);
    }
}
