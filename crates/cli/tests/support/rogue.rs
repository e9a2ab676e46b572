//! A rogue publisher for the process tests: a process (the test itself)
//! that opens a sensor's service of a running network and says what the
//! real sensor would not. Every fault of the hardening tests is one method.

use std::time::{Duration, Instant};

use labelfuse_daemon::transport::{self as ipc, IpcNode, MessageHeader, Outlet};
use labelfuse_daemon::wire::{self, AuthKey, Payload, SenderKind, WireComponent, WireTrack};

pub struct Rogue {
    // Declared first, dropped first: the ports before their node.
    outlets: Vec<Outlet>,
    _node: IpcNode,
}

impl Rogue {
    /// `publishers` publishers on sensor `sensor`'s service of network
    /// `network` in `domain`, all calling themselves that sensor, signing
    /// with `key` if given (a wrong one, or none, to forge). The node is
    /// named `name`.
    pub fn on_sensor(
        domain: &str,
        name: &str,
        network: &str,
        sensor: u32,
        publishers: usize,
        key: Option<AuthKey>,
    ) -> Self {
        let node = ipc::create_node(domain, name).unwrap();
        let service = ipc::sensor_service(network, sensor);
        let outlets = (0..publishers)
            .map(|_| {
                Outlet::new(
                    &node,
                    &service,
                    network,
                    SenderKind::Sensor,
                    &sensor.to_string(),
                    4096,
                    key,
                )
                .unwrap()
            })
            .collect();
        Self { outlets, _node: node }
    }

    fn outlet(&self) -> &Outlet {
        &self.outlets[0]
    }

    /// Waits until `n` subscribers (fusion nodes) listen.
    pub fn wait_for_listeners(&self, n: usize) {
        let t0 = Instant::now();
        while self.outlet().subscribers() < n {
            assert!(t0.elapsed() < Duration::from_secs(10), "no fusion node subscribed");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// A well-formed message for `scan`.
    pub fn send(&self, scan: u32, payload: &Payload) {
        self.outlet().publish(scan, scan as f64, payload, u64::MAX).unwrap();
    }

    /// Raw bytes under a header made from the template by `edit`.
    pub fn send_raw(&self, bytes: &[u8], edit: impl FnOnce(&mut MessageHeader)) {
        let mut h = self.outlet().header_template();
        h.payload_len = bytes.len() as u64;
        h.checksum = crc32fast::hash(bytes);
        edit(&mut h);
        self.outlet().publish_raw(h, bytes).unwrap();
    }

    /// Garbage with a matching length and checksum.
    pub fn garbage(&self) {
        self.send_raw(&[0xff; 64], |_| {});
    }

    /// A valid payload under a wrong format version.
    pub fn wrong_version(&self) {
        let (bytes, _) = wire::encode_to_vec(&Payload::from_tracks(&[]));
        self.send_raw(&bytes, |h| h.version = 99);
    }

    /// A header claiming a payload over any network's maximum.
    pub fn over_long(&self) {
        let (bytes, _) = wire::encode_to_vec(&Payload::from_tracks(&[]));
        self.send_raw(&bytes, |h| h.payload_len = 10 << 20);
    }

    /// A track whose covariance holds a NaN.
    pub fn nan_covariance(&self) {
        let cov = std::array::from_fn(|k| {
            if k == 5 {
                f64::NAN
            } else if k % 5 == 0 {
                1.0
            } else {
                0.0
            }
        });
        let (bytes, _) = wire::encode_to_vec(&one_track([0.0; 4], cov, 0.9));
        self.send_raw(&bytes, |_| {});
    }

    /// A well-formed track 10³⁰ m away (past the region's bounds).
    pub fn far_away(&self) {
        let cov = std::array::from_fn(|k| if k % 5 == 0 { 1.0 } else { 0.0 });
        let (bytes, _) = wire::encode_to_vec(&one_track([1e30, 0.0, 0.0, 0.0], cov, 0.9));
        self.send_raw(&bytes, |_| {});
    }

    /// A track at the origin whose (positive definite) covariance is 10³⁰⁰ I.
    pub fn huge_covariance(&self) {
        let cov = std::array::from_fn(|k| if k % 5 == 0 { 1e300 } else { 0.0 });
        let (bytes, _) = wire::encode_to_vec(&one_track([0.0; 4], cov, 0.9));
        self.send_raw(&bytes, |_| {});
    }

    /// A confident phantom target at (500, 500), for `scan`.
    pub fn phantom(&self, scan: u32) {
        let cov = std::array::from_fn(|k| if k % 5 == 0 { 4.0 } else { 0.0 });
        self.send(scan, &one_track([500.0, 500.0, 0.0, 0.0], cov, 0.99));
    }

    /// The phantom of [`Rogue::phantom`] as an earlier run sent it: sent
    /// `ago` before now and signed with `key` (the network's, as a recording
    /// of that run would be), published again unchanged.
    pub fn phantom_of_an_earlier_run(&self, scan: u32, ago: Duration, key: &AuthKey) {
        let cov = std::array::from_fn(|k| if k % 5 == 0 { 4.0 } else { 0.0 });
        let (bytes, _) = wire::encode_to_vec(&one_track([500.0, 500.0, 0.0, 0.0], cov, 0.99));
        let mut h = self.outlet().header_template();
        h.scan = scan;
        h.scan_time = f64::from(scan);
        h.payload_len = bytes.len() as u64;
        h.checksum = crc32fast::hash(&bytes);
        h.sent_ns = ipc::unix_ns() - ago.as_nanos() as u64;
        h.sequence = u64::from(scan) + 1;
        h.mac = wire::mac(key, &h.to_header(), &bytes);
        self.outlet().publish_raw(h, &bytes).unwrap();
    }

    /// `n` empty but valid messages for scans spread over `0..range`.
    pub fn flood(&self, n: u32, range: u32) {
        let empty = Payload::from_tracks(&[]);
        for i in 0..n {
            self.send(i.wrapping_mul(2_654_435_761) % range, &empty);
        }
    }
}

fn one_track(mean: [f64; 4], cov: [f64; 16], existence: f64) -> Payload {
    Payload {
        tracks: vec![WireTrack {
            label: [0, 0],
            existence,
            components: vec![WireComponent { weight: 1.0, mean, cov }],
            sources: vec![],
        }],
        contributors: vec![],
    }
}
