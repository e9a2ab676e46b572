//! Property runs over arbitrary input for every reader of outside data: the
//! wire decoder, the recording CSV reader and the scenario and network TOML
//! readers must return a value or a typed error, never panic. The suite runs
//! a short property run; `PROPTEST_CASES=1000000 cargo test --release --test
//! fuzz` runs a long one.

use std::path::Path;

use labelfuse::io::config::parse_scenario;
use labelfuse::io::recording::read_run;
use labelfuse::types::Source;
use labelfuse_daemon::network::Network;
use labelfuse_daemon::wire::{self, FORMAT_VERSION, Header, Payload, SenderKind, WireComponent, WireTrack};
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
        labelfuse::filter::Filter::step(&mut f, k as u32, k as f64, &scan.measurements).unwrap();
    }
    wire::encode_to_vec(&wire::Posterior(labelfuse::filter::Filter::posterior(&f))).0
}

/// A covariance: `B Bᵀ + εI` (ε may be negative, so not always positive
/// definite), sometimes made asymmetric or given a NaN or an infinity.
fn arbitrary_cov() -> impl Strategy<Value = [f64; 16]> {
    (
        proptest::array::uniform16(-3.0..3.0f64),
        prop_oneof![9 => 0.01..10.0f64, 1 => -10.0..-0.01f64],
        0..30u8,
        0..16usize,
    )
        .prop_map(|(b, eps, fault, at)| {
            let mut a = [0.0; 16];
            for i in 0..4 {
                for j in 0..4 {
                    a[4 * i + j] =
                        (0..4).map(|k| b[4 * i + k] * b[4 * j + k]).sum::<f64>() + if i == j { eps } else { 0.0 };
                }
            }
            match fault {
                0 => a[at] = f64::NAN,
                1 => a[at] = f64::INFINITY,
                2 if at % 5 != 0 => a[at] += 0.5,
                _ => {}
            }
            a
        })
}

fn arbitrary_payload() -> impl Strategy<Value = Payload> {
    let component = (
        prop_oneof![30 => 0.01..1.0f64, 1 => Just(0.0), 1 => Just(f64::NAN)],
        proptest::array::uniform4(prop_oneof![100 => -1e3..1e3f64, 1 => Just(f64::INFINITY)]),
        arbitrary_cov(),
    )
        .prop_map(|(weight, mean, cov)| WireComponent { weight, mean, cov })
        .boxed();
    let track = (
        (0..4u32, 0..4u32),
        prop_oneof![30 => 0.0..=1.0f64, 1 => 1.0..2.0f64, 1 => Just(f64::NAN)],
        prop_oneof![20 => proptest::collection::vec(component.clone(), 1..3), 1 => Just(vec![])],
        proptest::collection::vec((any::<bool>(), 0..5u32, 0..4u32, 0..4u32), 0..3),
    )
        .prop_map(|((b, i), existence, components, sources)| WireTrack {
            label: [b, i],
            existence,
            components,
            sources: sources
                .into_iter()
                .map(|(sensor, id, lb, li)| (if sensor { Source::Sensor(id) } else { Source::Fusion(id) }, [lb, li]))
                .collect(),
        });
    (
        proptest::collection::vec(track, 0..6),
        proptest::collection::vec("[a-z/0-9]{0,12}", 0..3),
    )
        .prop_map(|(tracks, contributors)| Payload { tracks, contributors })
}

/// The rules of `wire::check_payload`, computed another way.
fn reference_accepts(p: &Payload) -> bool {
    let mut labels: Vec<[u32; 2]> = p.tracks.iter().map(|t| t.label).collect();
    labels.sort_unstable();
    labels.dedup();
    labels.len() == p.tracks.len()
        && p.tracks.iter().all(|t| {
            (0.0..=1.0).contains(&t.existence)
                && !t.components.is_empty()
                && t.components.iter().all(|c| {
                    let cov = nalgebra::Matrix4::from_row_slice(&c.cov);
                    c.weight > 0.0
                        && c.weight.is_finite()
                        && c.mean.iter().chain(&c.cov).all(|v| v.is_finite())
                        && (cov - cov.transpose()).abs().max() <= 1e-9 * cov.abs().max()
                        && nalgebra::Cholesky::new(cov).is_some()
                })
        })
}

fn scenario() -> labelfuse::eval::Scenario {
    labelfuse::io::config::load_scenario(&labelfuse_testkit::bundled("config/scenarios/scenario2.toml")).unwrap()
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
            // Whatever passes is the one encoding of what it decodes to, so
            // no byte of it escaped the checks (padding included).
            prop_assert_eq!(wire::encode_to_vec(&p).0, bytes);
        }
    }

    /// The in-place checks accept exactly the payloads an independent
    /// reference accepts: nalgebra's Cholesky for positive definiteness,
    /// a sort for distinct labels, over payloads that break every rule
    /// now and then.
    #[test]
    fn in_place_checks_agree_with_a_reference(p in arbitrary_payload()) {
        let (bytes, crc) = wire::encode_to_vec(&p);
        let aligned = wire::AlignedBytes::copy_from(&bytes);
        let h = Header { checksum: crc, ..header(&bytes, 1.0) };
        let checked = wire::view(&h, &aligned, 1 << 20);
        prop_assert_eq!(checked.is_ok(), reference_accepts(&p), "{:?}", checked.err());
        if let Ok(v) = checked {
            prop_assert_eq!(v.to_payload(), p);
        }
    }

    /// The measurement check accepts exactly the payloads whose count
    /// matches their length, whose reserved word is zero and whose values
    /// are finite, and never panics on arbitrary bytes.
    #[test]
    fn measurement_checks_agree_with_a_reference(words in proptest::collection::vec(
        prop_oneof![Just(0u64), Just(1), Just(2), any::<u64>(), Just(f64::NAN.to_bits()), Just(1.5f64.to_bits())],
        0..12,
    )) {
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_ne_bytes()).collect();
        let aligned = wire::AlignedBytes::copy_from(&bytes);
        let reference = words.len() >= 2
            && words[1] == 0
            && usize::try_from(words[0]).is_ok_and(|n| n.checked_mul(2).is_some_and(|w| w + 2 == words.len()))
            && words[2..].iter().all(|&w| f64::from_bits(w).is_finite());
        prop_assert_eq!(wire::check_measurements(&aligned).is_ok(), reference);
    }

    #[test]
    fn recording_reader_never_panics(text in "(scan,sensor,kind,id,x,y,vx,vy,time\n)?([0-9a-z,.\\-e ]{0,40}\n){0,8}") {
        let _ = read_run(text.as_bytes(), Path::new("fuzz.csv"));
    }

    #[test]
    fn scenario_reader_never_panics(text in "([a-z_.\\[\\]]{1,20} = [0-9a-z\\[\\]{},.\"\\-]{0,20}\n){0,8}") {
        let _ = parse_scenario(&text, Path::new("fuzz.toml"));
    }

    #[test]
    fn network_reader_never_panics(text in "(name = \"n\"\n)?(scenario = \"[a-z./]{0,12}\"\n)?([a-z_\\[\\]]{1,16} = [0-9a-z\\[\\]{},\"\\-]{0,16}\n){0,6}") {
        let _ = Network::from_toml(&text, &labelfuse_testkit::bundled("config/networks/fuzz.toml"));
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

/// Values a mutation puts in place of a key's value: out of range, of the
/// wrong type, not finite, huge, empty.
const MUTANT_VALUES: &[&str] = &[
    "0",
    "-1",
    "1.5",
    "-0.5",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "9223372036854775807",
    "\"x\"",
    "\"\"",
    "true",
    "[]",
    "[1.0]",
    "[1.0, 2.0, 3.0]",
    "{}",
    "0.0",
    "2",
];

/// The bundled file at `path` with one of its `key = value` lines given a
/// mutant value, or removed, by `choice`; and the key it touched.
fn mutate(text: &str, choice: (usize, usize, bool)) -> (String, String) {
    let lines: Vec<&str> = text.lines().collect();
    let assignments: Vec<usize> = (0..lines.len())
        .filter(|&i| {
            let l = lines[i].trim_start();
            !l.starts_with('#') && !l.starts_with('[') && l.contains(" = ")
        })
        .collect();
    let at = assignments[choice.0 % assignments.len()];
    let key = lines[at].split(" = ").next().unwrap().trim().to_string();
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    if choice.2 {
        out.remove(at);
    } else {
        out[at] = format!("{key} = {}", MUTANT_VALUES[choice.1 % MUTANT_VALUES.len()]);
    }
    (out.join("\n") + "\n", key)
}

/// Whatever a file's reader says of it: accepted, or refused with every
/// problem located by a key path; never a panic.
fn refusal_is_located(result: Result<(), labelfuse::io::config::ConfigError>, key: &str, text: &str) -> bool {
    match result {
        Ok(()) => false,
        // A key naming a file (`scenario`, `measurements`) that cannot be
        // read: the error names the file.
        Err(labelfuse::io::config::ConfigError::Io { file, .. }) => {
            assert!(
                ["scenario", "measurements", "zenoh_config"].contains(&key),
                "{} unreadable after mutating `{key}`",
                file.display()
            );
            true
        }
        Err(e) => {
            let problems = e.problems();
            assert!(!problems.is_empty(), "refused with no problem: {e}\n{text}");
            assert!(
                problems.iter().all(|p| !p.path.is_empty() && !p.message.is_empty()),
                "a problem without its key: {problems:?}"
            );
            problems.iter().any(|p| p.path.contains(key))
        }
    }
}

/// Every bundled file of `dir` in `files` mutated `cases()` times (seeded
/// by `seed`) and given to `read`: how many mutants were refused, and how
/// many of those refusals name the key mutated.
fn mutants_refused(
    dir: &str,
    files: &[&str],
    seed: u64,
    read: impl Fn(&str, &Path) -> Result<(), labelfuse::io::config::ConfigError>,
) -> (usize, usize) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut refused, mut at_key) = (0, 0);
    for file in files {
        let path = labelfuse_testkit::bundled(&format!("{dir}/{file}"));
        let text = std::fs::read_to_string(&path).unwrap();
        for _ in 0..cases() {
            let choice = (
                rng.random::<u32>() as usize,
                rng.random::<u32>() as usize,
                rng.random_bool(0.1),
            );
            let (mutant, key) = mutate(&text, choice);
            let result = read(&mutant, &path);
            refused += usize::from(result.is_err());
            at_key += usize::from(refusal_is_located(result, &key, &mutant));
        }
    }
    eprintln!(
        "{dir}: {refused} of {} mutants refused, {at_key} at the mutated key",
        files.len() * cases() as usize
    );
    (refused, at_key)
}

/// Mutations of the bundled scenario files, one value at a time: every
/// refusal names its key path, most name the key mutated (so the fuzzing
/// reaches the value checks rather than stopping at the parser), and none
/// panics.
#[test]
fn mutated_scenario_files_are_refused_at_their_key() {
    let files = ["scenario2.toml", "scenario1-pbp.toml", "vo-benchmark.toml"];
    let (refused, at_key) = mutants_refused("config/scenarios", &files, 7, |text, _| {
        parse_scenario(text, Path::new("fuzz.toml")).map(|_| ())
    });
    assert!(refused > 0);
    assert!(
        at_key * 10 >= refused * 8,
        "{at_key} of {refused} refusals name the mutated key"
    );
}

/// The same for the bundled network files.
#[test]
fn mutated_network_files_are_refused_at_their_key() {
    let files = [
        "scenario2.toml",
        "scenario2-chain.toml",
        "scenario2-hosts.toml",
        "scenario2-service.toml",
    ];
    let (refused, at_key) = mutants_refused("config/networks", &files, 8, |text, path| {
        Network::from_toml(text, path).map(|_| ())
    });
    assert!(refused > 0);
    assert!(
        at_key * 10 >= refused * 8,
        "{at_key} of {refused} refusals name the mutated key"
    );
}
