//! Publish-to-payload-in-hand latency (p50 / p99, µs) of a posterior, from
//! the moment the sender starts writing it to the moment the receiver holds
//! it checked, for five sizes and these paths:
//!
//! - **iceoryx2, records**: today's path. The sender writes the records into
//!   the loaned sample and checks them there; the receiver wakes on the
//!   WaitSet and checks them in place (`wire::view`): typed slices in hand,
//!   nothing copied.
//! - **iceoryx2, records, sender not checking**: the same without the
//!   sender's check of its own message (nodes always check; this row times
//!   the check apart).
//! - **iceoryx2, records, spinning receiver**: the same with a receiver that
//!   polls instead of blocking, to show what the wake-up itself costs.
//! - **iceoryx2, bincode (format 3)**: the codec this crate used before, kept
//!   here as the baseline: encode, send, decode, validate into owned values.
//!   The encoding goes into a reused buffer and is copied into the sample
//!   (format 3 encoded into the sample directly; the copy adds about 50 µs
//!   per MB to these rows).
//! - **Unix socket, bincode** and **Unix socket, records** (read into an
//!   aligned buffer, then checked in place).
//!
//! One message in flight at a time, then a millisecond's pause, so the
//! figures are latency, not throughput; the paths take turns in five
//! rounds, so that the machine's load falls on all of them alike. Then the
//! cost of the parts: writing, checking, CRC-32 and the keyed BLAKE3 MAC,
//! per message.
//!
//! Run with `cargo bench --bench ipc`; `-- --quick` runs fewer messages,
//! `-- --parts` only the costs of the parts.
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::io::{Read, Write};
use std::mem::MaybeUninit;
use std::os::unix::net::UnixStream;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use labelfuse::types::Track;
use labelfuse_daemon::transport::{self as ipc, Inlet, Outlet, unix_ns};
use labelfuse_daemon::wire::{self, AlignedBytes, FORMAT_VERSION, Header, Posterior, SenderKind};

use labelfuse_testkit::posteriors::{scenario2_posterior, synthetic};

/// Wire format 3: a bincode-2 payload of owned values, validated after
/// decoding (as `labelfuse_daemon::wire` did before format 4).
mod format3 {
    use labelfuse::types::Track;
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize)]
    pub struct Component {
        weight: f64,
        mean: [f64; 4],
        cov: [f64; 16],
    }

    #[derive(Serialize, Deserialize)]
    pub struct WireTrack {
        label: [u32; 2],
        existence: f64,
        components: Vec<Component>,
        sources: Vec<(u32, u32, [u32; 2])>,
    }

    #[derive(Serialize, Deserialize)]
    pub struct Payload {
        tracks: Vec<WireTrack>,
        contributors: Vec<String>,
    }

    fn config() -> impl bincode::config::Config {
        bincode::config::standard()
            .with_little_endian()
            .with_fixed_int_encoding()
    }

    pub fn from_tracks(tracks: &[Track]) -> Payload {
        Payload {
            tracks: tracks
                .iter()
                .map(|t| WireTrack {
                    label: [t.label.birth_scan, t.label.index],
                    existence: t.existence,
                    components: t
                        .density
                        .components
                        .iter()
                        .map(|c| Component {
                            weight: c.weight,
                            mean: [c.mean[0], c.mean[1], c.mean[2], c.mean[3]],
                            cov: std::array::from_fn(|k| c.cov[(k / 4, k % 4)]),
                        })
                        .collect(),
                    sources: Vec::new(),
                })
                .collect(),
            contributors: Vec::new(),
        }
    }

    /// Encodes into `buf` (resized to fit); returns the CRC-32.
    pub fn encode(tracks: &[Track], buf: &mut Vec<u8>) -> u32 {
        let payload = from_tracks(tracks);
        let mut size = bincode::enc::write::SizeWriter::default();
        bincode::serde::encode_into_writer(&payload, &mut size, config()).unwrap();
        buf.resize(size.bytes_written, 0);
        bincode::serde::encode_into_slice(&payload, buf, config()).unwrap();
        crc32fast::hash(buf)
    }

    /// Checks the CRC, decodes and validates as format 3 did.
    pub fn decode(bytes: &[u8], crc: u32) -> Payload {
        assert_eq!(crc32fast::hash(bytes), crc);
        let (p, used): (Payload, usize) = bincode::serde::decode_from_slice(bytes, config()).unwrap();
        assert_eq!(used, bytes.len());
        let mut labels: Vec<[u32; 2]> = p.tracks.iter().map(|t| t.label).collect();
        labels.sort_unstable();
        assert!(labels.windows(2).all(|w| w[0] != w[1]));
        for t in &p.tracks {
            assert!((0.0..=1.0).contains(&t.existence) && !t.components.is_empty());
            for c in &t.components {
                assert!(c.weight.is_finite() && c.weight > 0.0);
                assert!(c.mean.iter().chain(&c.cov).all(|v| v.is_finite()));
                let cov = nalgebra::Matrix4::from_row_slice(&c.cov);
                assert!((cov - cov.transpose()).abs().max() <= 1e-9 * cov.abs().max());
                assert!(nalgebra::Cholesky::new(cov).is_some());
            }
        }
        p
    }
}

fn percentiles(mut v: Vec<u64>) -> (f64, f64) {
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    (at(0.5), at(0.99))
}

/// p50 and p99 from the start of writing, and p50 from the send (the
/// header's `sent_ns`: the moment the written, checked message leaves the
/// sender), µs.
struct Figures {
    written: (f64, f64),
    sent_p50: f64,
}

impl Figures {
    fn of(lat: Vec<(u64, u64)>) -> Self {
        let (written, sent): (Vec<u64>, Vec<u64>) = lat.into_iter().unzip();
        Self {
            written: percentiles(written),
            sent_p50: percentiles(sent).0,
        }
    }
}

const MAX: u64 = 16 << 20;

/// Rounds each path's messages are split into.
const ROUNDS: usize = 5;

/// The bench's clock: ns since its start, exact in an f64 header field.
fn now_ns() -> u64 {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

#[derive(Clone, Copy, PartialEq)]
enum Path3 {
    Records,
    /// Records, sent without the sender's own check.
    Unchecked,
    Spinning,
    Bincode,
}

/// One-way latency over iceoryx2 along `path`, with a MAC under `key`.
fn iceoryx(tracks: &[Track], n: usize, path: Path3, key: Option<wire::AuthKey>) -> Vec<(u64, u64)> {
    let domain = format!("lfbench{}", std::process::id());
    let service = "labelfuse/bench/latency";
    let len = wire::encoded_len(&Posterior(tracks)).max(format3_len(tracks));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let d2 = domain.clone();
    let receiver = std::thread::spawn(move || {
        let node = ipc::create_node(&d2, "bench-rx").unwrap();
        let inlet = Inlet::new(&node, service).unwrap();
        let waiter = ipc::Waiter::new().unwrap();
        let _guard = waiter.attach(&[&inlet]).unwrap();
        ready_tx.send(()).unwrap();
        let mut lat = Vec::with_capacity(n);
        while lat.len() < n {
            if path != Path3::Spinning {
                waiter.wait(Duration::from_secs(5)).unwrap();
            }
            let handle = |h: wire::Header, bytes: &[u8]| {
                if path == Path3::Bincode {
                    std::hint::black_box(format3::decode(bytes, h.checksum));
                } else {
                    let v = wire::view_authenticated(&h, bytes, MAX, key.as_ref()).expect("valid");
                    std::hint::black_box(v.tracks.len());
                }
                let t = now_ns();
                (t - h.scan_time as u64, unix_ns().saturating_sub(h.sent_ns))
            };
            inlet
                .drain_with(|h, bytes| {
                    lat.push(handle(h, bytes));
                    // Hand-shake: the next message goes out only after this
                    // one was handled, so no queueing enters the figures.
                    ready_tx.send(()).unwrap();
                })
                .unwrap();
        }
        lat
    });
    ready_rx.recv().unwrap();
    let node = ipc::create_node(&domain, "bench-tx").unwrap();
    let mut outlet = Outlet::new(&node, service, "bench", SenderKind::Sensor, "1", len, key).unwrap();
    if path == Path3::Unchecked {
        outlet = outlet.without_checks();
    }
    while outlet.subscribers() < 1 {
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut buf = Vec::new();
    for _ in 0..n {
        let t0 = now_ns();
        if path == Path3::Bincode {
            let crc = format3::encode(tracks, &mut buf);
            let mut h = outlet.header_template();
            h.scan_time = t0 as f64;
            h.payload_len = buf.len() as u64;
            h.checksum = crc;
            h.sent_ns = unix_ns();
            outlet.publish_raw(h, &buf).unwrap();
        } else {
            outlet.publish(0, t0 as f64, &Posterior(tracks), MAX).unwrap();
        }
        ready_rx.recv().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let lat = receiver.join().unwrap();
    drop(outlet);
    drop(node);
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with(&domain) {
            let _ = std::fs::remove_file(e.path());
        }
    }
    lat
}

fn format3_len(tracks: &[Track]) -> usize {
    let mut buf = Vec::new();
    format3::encode(tracks, &mut buf);
    buf.len()
}

/// The same over a Unix domain socket: encode into a buffer, write, read
/// into a buffer, decode (bincode) or check in place (records).
fn uds(tracks: &[Track], n: usize, records: bool) -> Vec<(u64, u64)> {
    let (mut tx, mut rx) = UnixStream::pair().unwrap();
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let receiver = std::thread::spawn(move || {
        let mut lat = Vec::with_capacity(n);
        let mut head = [0u8; 28];
        let mut buf = AlignedBytes::zeroed(0);
        for _ in 0..n {
            rx.read_exact(&mut head).unwrap();
            let t0 = u64::from_le_bytes(head[0..8].try_into().unwrap());
            let len = u64::from_le_bytes(head[8..16].try_into().unwrap()) as usize;
            let crc = u32::from_le_bytes(head[16..20].try_into().unwrap());
            let sent = u64::from_le_bytes(head[20..28].try_into().unwrap());
            if buf.len() != len {
                buf = AlignedBytes::zeroed(len);
            }
            rx.read_exact(buf.as_mut_slice()).unwrap();
            if records {
                let h = bench_header(len, crc);
                std::hint::black_box(wire::view(&h, &buf, MAX).expect("valid").tracks.len());
            } else {
                std::hint::black_box(format3::decode(&buf, crc));
            }
            let t = now_ns();
            lat.push((t - t0, t - sent));
            done_tx.send(()).unwrap();
        }
        lat
    });
    let mut buf = AlignedBytes::zeroed(0);
    let mut vec = Vec::new();
    for _ in 0..n {
        let t0 = now_ns();
        let crc = if records {
            let len = wire::encoded_len(&Posterior(tracks));
            if buf.len() != len {
                buf = AlignedBytes::zeroed(len);
            }
            let crc = write_records(tracks, buf.as_mut_slice());
            wire::check_payload(&buf).expect("valid");
            crc
        } else {
            format3::encode(tracks, &mut vec)
        };
        let bytes: &[u8] = if records { &buf } else { &vec };
        let mut head = [0u8; 28];
        head[0..8].copy_from_slice(&t0.to_le_bytes());
        head[8..16].copy_from_slice(&(bytes.len() as u64).to_le_bytes());
        head[16..20].copy_from_slice(&crc.to_le_bytes());
        head[20..28].copy_from_slice(&now_ns().to_le_bytes());
        tx.write_all(&head).unwrap();
        tx.write_all(bytes).unwrap();
        done_rx.recv().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    receiver.join().unwrap()
}

/// The header of a bench message of `len` bytes with checksum `crc`.
fn bench_header(len: usize, crc: u32) -> Header {
    Header {
        version: FORMAT_VERSION,
        network: "bench".into(),
        kind: Some(SenderKind::Sensor),
        sender: "1".into(),
        scan: 0,
        scan_time: 0.0,
        payload_len: len as u64,
        checksum: crc,
        sent_ns: 0,
        nonce: 0,
        sequence: 0,
        mac: [0; 32],
    }
}

/// Writes the records of `tracks` into initialised memory.
fn write_records(tracks: &[Track], out: &mut [u8]) -> u32 {
    // SAFETY: initialised bytes are valid MaybeUninit<u8>, and encoding
    // writes only initialised bytes.
    let uninit = unsafe { std::slice::from_raw_parts_mut(out.as_mut_ptr().cast::<MaybeUninit<u8>>(), out.len()) };
    wire::encode_into(&Posterior(tracks), uninit).unwrap()
}

/// Median time of `f` over `n` calls, µs.
fn median_us(n: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<u64> = (0..n)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_nanos() as u64
        })
        .collect();
    t.sort_unstable();
    t[n / 2] as f64 / 1e3
}

/// What each part of a message costs: writing, checking, the checksum and
/// the MAC, and format 3's encode and decode.
fn parts(tracks: &[Track], n: usize) {
    let len = wire::encoded_len(&Posterior(tracks));
    let mut buf = AlignedBytes::zeroed(len);
    let crc = write_records(tracks, buf.as_mut_slice());
    let h = bench_header(len, crc);
    let write = median_us(n, || {
        write_records(tracks, buf.as_mut_slice());
    });
    let check = median_us(n, || {
        std::hint::black_box(wire::check_payload(&buf).unwrap());
    });
    let copy_out = median_us(n, || {
        std::hint::black_box(wire::check_payload(&buf).unwrap().to_tracks());
    });
    let crc_t = median_us(n, || {
        std::hint::black_box(crc32fast::hash(&buf));
    });
    let mac = median_us(n, || {
        std::hint::black_box(wire::mac(&[7; 32], &h, &buf));
    });
    let mut v3 = Vec::new();
    let v3_crc = format3::encode(tracks, &mut v3);
    let enc3 = median_us(n, || {
        std::hint::black_box(format3::encode(tracks, &mut v3));
    });
    let dec3 = median_us(n, || {
        std::hint::black_box(format3::decode(&v3, v3_crc));
    });
    println!(
        "    parts (median µs): write {write:.1}, check in place {check:.1} (to owned tracks {copy_out:.1}), \
         CRC-32 {crc_t:.1}, MAC {mac:.1} | format 3: encode {enc3:.1}, decode+validate {dec3:.1}"
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a test run (`cargo test --benches`) passes nothing useful.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let parts_only = std::env::args().any(|a| a == "--parts");
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let cases = [
        ("1 KB", synthetic(5, 1), 2000),
        ("scenario-2 posterior", scenario2_posterior(), 2000),
        ("40 KB", synthetic(46, 5), 1000),
        ("1 MB", synthetic(624, 10), 300),
        ("8 MB", synthetic(4800, 10), 40),
    ];
    println!("µs from the start of writing to the checked payload in hand (p50, p99, p50 as a multiple of the");
    println!(
        "Unix socket with bincode), and from the send (after writing and checking) to in hand; one message in flight"
    );
    for (name, tracks, n) in cases {
        let n = if quick { (n / 10).max(10) } else { n };
        let bytes = wire::encoded_len(&Posterior(&tracks));
        let components: usize = tracks.iter().map(|t| t.density.components.len()).sum();
        println!(
            "{name}: {} tracks, {components} components, {bytes} bytes (format 3: {} bytes)",
            tracks.len(),
            format3_len(&tracks)
        );
        let row = |what: &str, f: Figures, socket: f64| {
            let (p50, p99) = f.written;
            println!(
                "  {what:<40} p50 {p50:8.1}  p99 {p99:8.1}  {:5.2}× | from send p50 {:8.1}",
                p50 / socket,
                f.sent_p50
            );
        };
        if parts_only {
            parts(&tracks, n.min(200));
            continue;
        }
        // The paths take turns, a round of each at a time, so that the
        // machine's load falls on all of them alike.
        type Path<'a> = (&'static str, Box<dyn Fn(usize) -> Vec<(u64, u64)> + 'a>);
        let t = &tracks;
        let paths: Vec<Path> = vec![
            ("iceoryx2, records", Box::new(|n| iceoryx(t, n, Path3::Records, None))),
            (
                "iceoryx2, records, sender not checking",
                Box::new(|n| iceoryx(t, n, Path3::Unchecked, None)),
            ),
            (
                "iceoryx2, records, MAC",
                Box::new(|n| iceoryx(t, n, Path3::Records, Some([7; 32]))),
            ),
            (
                "iceoryx2, records, spinning receiver",
                Box::new(|n| iceoryx(t, n, Path3::Spinning, None)),
            ),
            (
                "iceoryx2, bincode (format 3)",
                Box::new(|n| iceoryx(t, n, Path3::Bincode, None)),
            ),
            ("Unix socket, records", Box::new(|n| uds(t, n, true))),
            ("Unix socket, bincode (format 3)", Box::new(|n| uds(t, n, false))),
        ];
        let mut lat: Vec<Vec<(u64, u64)>> = vec![Vec::new(); paths.len()];
        for _ in 0..ROUNDS {
            for (l, (_, run)) in lat.iter_mut().zip(&paths) {
                l.extend(run((n / ROUNDS).max(1)));
            }
        }
        let figures: Vec<Figures> = lat.into_iter().map(Figures::of).collect();
        let base = figures.last().expect("the socket with bincode").written.0;
        for ((what, _), f) in paths.iter().zip(figures) {
            row(what, f, base);
        }
        parts(&tracks, n.min(200));
    }
}
