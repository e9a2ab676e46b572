//! Property runs over arbitrary input for every reader of outside data: the
//! wire decoder, the recording CSV reader and the scenario and network TOML
//! readers must return a value or a typed error, never panic. The suite runs
//! a short property run; `PROPTEST_CASES=1000000 cargo test --release --test
//! fuzz` runs a long one.

use std::path::Path;

use labelfuse::daemon::network::Network;
use labelfuse::daemon::wire::{self, FORMAT_VERSION, Header, Payload, SenderKind};
use labelfuse::io::config::parse_scenario;
use labelfuse::io::recording::read_run;
use proptest::prelude::*;

fn header(bytes: &[u8], scan_time: f64) -> Header {
    Header {
        version: FORMAT_VERSION,
        network: "n".into(),
        kind: Some(SenderKind::Sensor),
        sender: "1".into(),
        scan: 0,
        scan_time,
        payload_len: bytes.len() as u64,
        checksum: crc32fast::hash(bytes),
        sent_ns: 0,
        nonce: 0,
        sequence: 0,
        mac: [0; 32],
    }
}

/// A valid encoded payload to mutate: random bytes rarely get past the
/// length prefix, flipped bytes of a real message reach the validator.
fn valid_payload() -> Vec<u8> {
    let data = labelfuse::eval::simulate_run(&scenario(), 0);
    let mut f = scenario().lmb_filter(1).unwrap();
    for (k, scan) in data.sensors[0].1.iter().enumerate().take(12) {
        labelfuse::filter::Filter::step(&mut f, k as u32, &scan.measurements).unwrap();
    }
    wire::encode_to_vec(&Payload::from_tracks(labelfuse::filter::Filter::posterior(&f))).0
}

fn scenario() -> labelfuse::eval::Scenario {
    labelfuse::io::config::load_scenario(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenarios/scenario2.toml"))
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn wire_decoder_never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let _ = wire::decode(&header(&bytes, 0.0), &bytes, 1 << 20);
    }

    #[test]
    fn wire_decoder_never_panics_on_a_mutated_message(
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..16),
        cut in any::<usize>(),
    ) {
        let mut bytes = valid_payload_cached().clone();
        for (at, value) in flips {
            let i = at % bytes.len();
            bytes[i] = value;
        }
        bytes.truncate(bytes.len() - cut % 8);
        if let Ok(p) = wire::decode(&header(&bytes, 1.0), &bytes, 1 << 20) {
            // Whatever passes is valid by the same checks senders run.
            prop_assert!(wire::validate(&p).is_ok());
        }
    }

    #[test]
    fn recording_reader_never_panics(text in "(scan,sensor,kind,id,x,y,vx,vy\n)?([0-9a-z,.\\-e ]{0,40}\n){0,8}") {
        let _ = read_run(text.as_bytes(), Path::new("fuzz.csv"));
    }

    #[test]
    fn scenario_reader_never_panics(text in "([a-z_.\\[\\]]{1,20} = [0-9a-z\\[\\]{},.\"\\-]{0,20}\n){0,8}") {
        let _ = parse_scenario(&text, Path::new("fuzz.toml"));
    }

    #[test]
    fn network_reader_never_panics(text in "(name = \"n\"\n)?(scenario = \"[a-z./]{0,12}\"\n)?([a-z_\\[\\]]{1,16} = [0-9a-z\\[\\]{},\"\\-]{0,16}\n){0,6}") {
        let _ = Network::from_toml(&text, &Path::new(env!("CARGO_MANIFEST_DIR")).join("config/networks/fuzz.toml"));
    }
}

/// 256 cases, or `PROPTEST_CASES` for a long run.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

fn valid_payload_cached() -> &'static Vec<u8> {
    static PAYLOAD: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    PAYLOAD.get_or_init(valid_payload)
}
