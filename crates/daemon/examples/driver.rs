//! A sensor driver feeding labelfuse: it publishes each scan's detections on
//! the measurement services of the sensor nodes of
//! `config/networks/scenario2-service.toml` (start them first with
//! `labelfuse launch`). A real driver would read its hardware; this one
//! stands in with scenario 2's simulated detections, one scan per period.

use std::time::Duration;

use labelfuse_daemon::network::Network;
use labelfuse_daemon::producer::MeasurementFeed;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("config/networks/scenario2-service.toml".into());
    let net = Network::load(path.as_ref())?;
    let sensors: Vec<u32> = net.config.sensors.iter().map(|s| s.id).collect();
    let feed = MeasurementFeed::open(&net, &sensors, "driver")?;
    if !feed.wait_for_sensors(Duration::from_secs(30))? {
        return Ok(()); // interrupted
    }
    let period = net.scenario.motion.period;
    let detections = labelfuse::eval::simulate_run(&net.scenario, 0); // stands in for the hardware
    for scan in 0..net.scans() {
        for (sensor, scans) in &detections.sensors {
            let reports: Vec<[f64; 2]> = scans[scan as usize].measurements.iter().map(|z| [z.x, z.y]).collect();
            feed.publish(*sensor, scan, scan as f64 * period, &reports)?;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    feed.finish(Duration::from_secs(10));
    Ok(())
}
