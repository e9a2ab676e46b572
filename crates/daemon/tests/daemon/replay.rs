//! What `labelfuse replay` sends and in which order ([`replay_plan`]): scan
//! by scan on one clock; each sensor's own scans in time order on their
//! own clocks, as many as a fed sensor node steps; a recording short of
//! that is refused before anything is sent.

use std::path::Path;

use labelfuse::eval::simulate_run;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::producer::replay_plan;

/// A network of three fed sensors on the bundled `scenario`.
fn fed_network(dir: &Path, scenario: &str) -> Network {
    let scenario = labelfuse_testkit::bundled("config/scenarios").join(scenario);
    let sensors: String = (1..=3)
        .map(|id| format!("[[sensors]]\nid = {id}\nsource = \"service\"\n"))
        .collect();
    let file = dir.join("net.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"n\"\nscenario = \"{}\"\n{sensors}[[fusion]]\nid = \"c\"\nsensors = [1, 2, 3]\n",
            scenario.display()
        ),
    )
    .unwrap();
    Network::load(&file).unwrap()
}

#[test]
fn on_own_clocks_each_sensor_s_scans_go_in_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let net = fed_network(dir.path(), "async.toml");
    let data = simulate_run(&net.scenario, 0);
    let plan = replay_plan(&net, &data).unwrap();
    assert!(plan.windows(2).all(|w| w[0].time <= w[1].time), "in time order");
    let end = f64::from(net.scans()) * net.scenario.motion.period;
    for sensor in &net.scenario.sensors {
        let mine: Vec<_> = plan.iter().filter(|m| m.sensor == sensor.id).collect();
        // Every scan its clock has in the run, in its own order, each with
        // its recorded time and reports.
        assert_eq!(mine.len(), sensor.clock.scans_before(end), "sensor {}", sensor.id);
        let reports = data.reports(sensor.id).unwrap();
        for (j, m) in mine.iter().enumerate() {
            assert_eq!(m.scan as usize, j);
            assert_eq!(m.time, data.sensor_time(sensor.id, j, 1.0));
            let z: Vec<[f64; 2]> = reports[j].measurements.iter().map(|z| [z.x, z.y]).collect();
            assert_eq!(m.reports, z);
        }
    }
    // Interleaved, not sensor by sensor: at about 0, 0.2, 0.45, 0.5, 1.0
    // and 1.0 s (sensor 2's second scan; 1.0 s ± the jitter) come
    // sensors 1, 2, 3, 1, then 1 and 2 in either order.
    let first: Vec<u32> = plan.iter().take(4).map(|m| m.sensor).collect();
    assert_eq!(first, vec![1, 2, 3, 1]);
    let mut next: Vec<u32> = plan[4..6].iter().map(|m| m.sensor).collect();
    next.sort_unstable();
    assert_eq!(next, vec![1, 2]);
}

#[test]
fn on_own_clocks_a_recording_short_of_a_sensor_s_scans_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let net = fed_network(dir.path(), "async.toml");
    let mut data = simulate_run(&net.scenario, 0);
    data.sensors[1].1.truncate(40);
    let e = replay_plan(&net, &data).unwrap_err().to_string();
    assert!(
        e.contains("has 40 scans of sensor 2, fewer than the 81 its clock has in the network's 65 scans of 1 s"),
        "{e}"
    );
}

#[test]
fn on_one_clock_scans_go_scan_by_scan_to_every_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let net = fed_network(dir.path(), "scenario2.toml");
    let data = simulate_run(&net.scenario, 0);
    let plan = replay_plan(&net, &data).unwrap();
    let order: Vec<(u32, u32)> = plan.iter().map(|m| (m.scan, m.sensor)).collect();
    let expected: Vec<(u32, u32)> = (0..net.scans()).flat_map(|k| (1..=3).map(move |s| (k, s))).collect();
    assert_eq!(order, expected);
    assert!(plan.iter().all(|m| m.time == f64::from(m.scan)));
}
