//! Helpers of the process tests: a network file, and a rogue publisher.
#![allow(dead_code)]

pub mod rogue;

/// The text of a network file of the bundled scenario 2: three sensors, one
/// fusion node `center`, no restarts, in the iceoryx2 domain `domain`;
/// `extra` lines go at the top (`scans = 400`, a key file).
pub fn scenario2_network(domain: &str, period_ms: u64, deadline_ms: u64, extra: &str) -> String {
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/scenario2.toml");
    format!(
        r#"name = "s2"
scenario = "{}"
scan_period_ms = {period_ms}
deadline_ms = {deadline_ms}
domain = "{domain}"
restart = "never"
{extra}

[[sensors]]
id = 1
[[sensors]]
id = 2
[[sensors]]
id = 3

[[fusion]]
id = "center"
sensors = [1, 2, 3]
"#,
        scenario.display()
    )
}
