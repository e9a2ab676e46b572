//! The checks of a network file's values: names, connections, no cycle
//! of fusion nodes, and (through [`super::hosts::check`]) the hosts.

use labelfuse::io::config::{Checker, Problem};

use super::config::{MeasurementSource, NetworkConfig, valid_name};

/// Ceiling of every time of a network file (ms): an hour. A longer scan
/// period, deadline or restart wait is a typo, and values near `u64::MAX`
/// overflow the schedule's arithmetic (a node would wait for ever).
pub const TIME_CEILING_MS: usize = 3_600_000;

/// Ceiling of `max_message_bytes`: 256 MiB, past the largest posterior of
/// the scenario ceilings' size that is worth sending as one message.
pub const MESSAGE_BYTES_CEILING: usize = 1 << 28;

impl NetworkConfig {
    /// Every problem of the values, given the scenario's sensor ids.
    pub fn check(&self, scenario_sensors: &[u32]) -> Vec<Problem> {
        let mut c = Checker::default();
        if !valid_name(&self.name) {
            c.fail(
                "name",
                format!("expected 1-32 letters, digits, '-' or '_', found {:?}", self.name),
            );
        }
        if !valid_name(&self.domain) {
            c.fail(
                "domain",
                format!("expected 1-32 letters, digits, '-' or '_', found {:?}", self.domain),
            );
        }
        if let Some(s) = self.scans {
            c.count("scans", s as usize, 1, labelfuse::io::config::ceilings::SCANS);
        }
        let ms = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
        c.count("scan_period_ms", ms(self.scan_period_ms), 0, TIME_CEILING_MS);
        c.count("deadline_ms", ms(self.deadline_ms), 1, TIME_CEILING_MS);
        c.count("restart_backoff_ms", ms(self.restart_backoff_ms), 0, TIME_CEILING_MS);
        c.count(
            "max_message_bytes",
            ms(self.max_message_bytes),
            1024,
            MESSAGE_BYTES_CEILING,
        );
        c.count(
            "scan_window",
            self.scan_window as usize,
            1,
            labelfuse::io::config::ceilings::SCANS,
        );
        if self.sensors.is_empty() {
            c.fail("sensors", "expected at least one [[sensors]] entry");
        }
        for (i, s) in self.sensors.iter().enumerate() {
            if !scenario_sensors.contains(&s.id) {
                c.fail(
                    format!("sensors[{i}].id"),
                    format!(
                        "sensor {} is not in the scenario's [[sensors]] (has {scenario_sensors:?})",
                        s.id
                    ),
                );
            }
            if self.sensors[..i].iter().any(|o| o.id == s.id) {
                c.fail(format!("sensors[{i}].id"), format!("duplicate sensor {}", s.id));
            }
            if s.source == MeasurementSource::Service && s.measurements.is_some() {
                c.fail(
                    format!("sensors[{i}].measurements"),
                    "a sensor with source = \"service\" takes its measurements from its service: remove `measurements`, or the source",
                );
            }
        }
        if self.consensus.is_none() || !self.fusion.is_empty() {
            self.check_fusion(&mut c);
        }
        super::hosts::check(self, &mut c);
        c.problems
    }

    /// The `[[fusion]]` nodes: names, connections, and no cycle.
    fn check_fusion(&self, c: &mut Checker) {
        if self.fusion.is_empty() {
            c.fail("fusion", "expected at least one [[fusion]] node");
        }
        for (i, f) in self.fusion.iter().enumerate() {
            let p = format!("fusion[{i}]");
            if !valid_name(&f.id) {
                c.fail(
                    format!("{p}.id"),
                    format!("expected 1-32 letters, digits, '-' or '_', found {:?}", f.id),
                );
            }
            if self.fusion[..i].iter().any(|o| o.id == f.id) {
                c.fail(format!("{p}.id"), format!("duplicate fusion node {:?}", f.id));
            }
            if f.sensors.is_empty() && f.fusion_inputs.is_empty() {
                c.fail(
                    p.clone(),
                    format!(
                        "fusion node {:?} is not connected: it lists no sensors and no fusion_inputs",
                        f.id
                    ),
                );
            }
            for (j, s) in f.sensors.iter().enumerate() {
                if !self.sensors.iter().any(|n| n.id == *s) {
                    c.fail(
                        format!("{p}.sensors[{j}]"),
                        format!("unknown sensor {s} (not in [[sensors]])"),
                    );
                }
            }
            for (j, g) in f.fusion_inputs.iter().enumerate() {
                if g == &f.id {
                    c.fail(
                        format!("{p}.fusion_inputs[{j}]"),
                        "a fusion node cannot take its own consensus",
                    );
                } else if !self.fusion.iter().any(|n| &n.id == g) {
                    c.fail(format!("{p}.fusion_inputs[{j}]"), format!("unknown fusion node {g:?}"));
                }
            }
        }
        if self.fusion_cycle() {
            c.fail(
                "fusion",
                "fusion_inputs form a cycle: each node would wait for the other",
            );
        }
    }

    fn fusion_cycle(&self) -> bool {
        // Depth-first search over fusion_inputs edges.
        fn visit(cfg: &NetworkConfig, i: usize, state: &mut [u8]) -> bool {
            state[i] = 1;
            for g in &cfg.fusion[i].fusion_inputs {
                if let Some(j) = cfg.fusion.iter().position(|n| &n.id == g)
                    && (state[j] == 1 || (state[j] == 0 && visit(cfg, j, state)))
                {
                    return true;
                }
            }
            state[i] = 2;
            false
        }
        let mut state = vec![0u8; self.fusion.len()];
        (0..self.fusion.len()).any(|i| state[i] == 0 && visit(self, i, &mut state))
    }
}
