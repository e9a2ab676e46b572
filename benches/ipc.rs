//! Publish-to-receive latency over iceoryx2 against a Unix domain socket, for
//! a scenario-2 posterior and a 1 MB posterior (p50 / p99, µs). Each message
//! is sent, received and decoded (validated) by the codec of `labelfuse::wire`;
//! the "raw" rows send the same bytes without the codec, to isolate the
//! transport. One message per millisecond, so latency, not throughput.
//!
//! Run with `cargo bench --bench ipc`.

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

use labelfuse::daemon::transport::{self as ipc, Inlet, Outlet, unix_ns};
use labelfuse::daemon::wire::{self, FORMAT_VERSION, Header, Payload, SenderKind};
use labelfuse::eval::simulate_run;
use labelfuse::filter::Filter;
use labelfuse::io::config::load_scenario;
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{Label, Track};
use nalgebra::{Matrix4, Vector4};

fn scenario2_posterior() -> Payload {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let s = load_scenario(&root.join("config/scenarios/scenario2.toml")).unwrap();
    let data = simulate_run(&s, 0);
    let mut f = s.lmb_filter(s.sensors[0].id).expect("a sensor of the scenario");
    for (k, scan) in data.sensors[0].1.iter().enumerate().take(46) {
        f.step(k as u32, &scan.measurements).unwrap();
    }
    Payload::from_tracks(f.posterior())
}

fn big_posterior() -> Payload {
    let tracks: Vec<Track> = (0..624)
        .map(|i| Track {
            label: Label::new(i, 0),
            existence: 0.5,
            density: Mixture::new(
                (0..10)
                    .map(|c| Component::new(0.1, Vector4::new(i as f64, c as f64, 0.0, 0.0), Matrix4::identity()))
                    .collect(),
            ),
        })
        .collect();
    Payload::from_tracks(&tracks)
}

fn percentiles(mut v: Vec<u64>) -> (f64, f64) {
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    (at(0.5), at(0.99))
}

const MAX: u64 = 8 << 20;

/// One-way latency over iceoryx2; `codec` decides whether the payload is
/// encoded into the sample and decoded from it, or copied as raw bytes.
fn iceoryx(payload: &Payload, n: usize, codec: bool, key: Option<wire::AuthKey>) -> (f64, f64) {
    let domain = format!("lfbench{}", std::process::id());
    let service = "labelfuse/bench/latency";
    let (bytes, crc) = wire::encode_to_vec(payload);
    let len = bytes.len();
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
            waiter.wait(Duration::from_secs(5)).unwrap();
            inlet
                .drain_with(|h, bytes| {
                    if codec {
                        wire::decode_authenticated(&h, bytes, MAX, key.as_ref()).expect("valid");
                    } else {
                        assert_eq!(bytes.len() as u64, h.payload_len);
                    }
                    lat.push(unix_ns() - h.scan_time as u64);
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
    let outlet = Outlet::new(&node, service, "bench", SenderKind::Sensor, "1", len, key).unwrap();
    while outlet.subscribers() < 1 {
        std::thread::sleep(Duration::from_millis(1));
    }
    for _ in 0..n {
        let t0 = unix_ns();
        if codec {
            outlet.publish(0, t0 as f64, payload).unwrap();
        } else {
            let mut h = outlet.header_template();
            h.scan_time = t0 as f64;
            h.payload_len = len as u64;
            h.checksum = crc;
            outlet.publish_raw(h, &bytes).unwrap();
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
    percentiles(lat)
}

/// The same over a Unix domain socket: encode to a buffer, write, read,
/// decode (or the raw bytes only).
fn uds(payload: &Payload, n: usize, codec: bool) -> (f64, f64) {
    let (mut tx, mut rx) = UnixStream::pair().unwrap();
    let (raw, raw_crc) = wire::encode_to_vec(payload);
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let receiver = std::thread::spawn(move || {
        let mut lat = Vec::with_capacity(n);
        let mut head = [0u8; 20];
        let mut buf = Vec::new();
        for _ in 0..n {
            rx.read_exact(&mut head).unwrap();
            let t0 = u64::from_le_bytes(head[0..8].try_into().unwrap());
            let len = u64::from_le_bytes(head[8..16].try_into().unwrap()) as usize;
            let crc = u32::from_le_bytes(head[16..20].try_into().unwrap());
            buf.resize(len, 0);
            rx.read_exact(&mut buf).unwrap();
            if codec {
                let h = Header {
                    version: FORMAT_VERSION,
                    network: "bench".into(),
                    kind: Some(SenderKind::Sensor),
                    sender: "1".into(),
                    scan: 0,
                    scan_time: 0.0,
                    payload_len: len as u64,
                    checksum: crc,
                    sent_ns: t0,
                    nonce: 0,
                    sequence: 0,
                    mac: [0; 32],
                };
                wire::decode(&h, &buf, MAX).expect("valid");
            }
            lat.push(unix_ns() - t0);
            done_tx.send(()).unwrap();
        }
        lat
    });
    for _ in 0..n {
        let t0 = unix_ns();
        let (bytes, crc) = if codec {
            wire::encode_to_vec(payload)
        } else {
            (raw.clone(), raw_crc)
        };
        let mut head = [0u8; 20];
        head[0..8].copy_from_slice(&t0.to_le_bytes());
        head[8..16].copy_from_slice(&(bytes.len() as u64).to_le_bytes());
        head[16..20].copy_from_slice(&crc.to_le_bytes());
        tx.write_all(&head).unwrap();
        tx.write_all(&bytes).unwrap();
        done_rx.recv().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    percentiles(receiver.join().unwrap())
}

fn main() {
    // `cargo bench` passes `--bench`; a test run (`cargo test --benches`) passes nothing useful.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    for (name, payload, n) in [
        ("scenario-2 posterior", scenario2_posterior(), 2000),
        ("1 MB posterior", big_posterior(), 300),
    ] {
        let bytes = wire::encoded_len(&payload);
        println!("{name}: {} tracks, {bytes} bytes", payload.tracks.len());
        for codec in [true, false] {
            let (ip50, ip99) = iceoryx(&payload, n, codec, None);
            let (up50, up99) = uds(&payload, n, codec);
            let what = if codec { "with codec" } else { "raw bytes " };
            println!(
                "  {what}  iceoryx2 p50 {ip50:8.1} us  p99 {ip99:8.1} us | unix socket p50 {up50:8.1} us  p99 {up99:8.1} us | ratio p50 {:.2}",
                up50 / ip50
            );
        }
        let (a50, a99) = iceoryx(&payload, n, true, Some([7; 32]));
        println!("  with codec and MAC (auth_key_file)  iceoryx2 p50 {a50:8.1} us  p99 {a99:8.1} us");
    }
}
