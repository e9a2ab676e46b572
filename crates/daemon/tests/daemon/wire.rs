//! The wire codec: round trip, and every rejection is a typed error.

use std::mem::MaybeUninit;

use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{FusedTrack, Source};
use labelfuse::types::{Label, Track};
use labelfuse_daemon::wire::{self, AlignedBytes, DecodeError, FORMAT_VERSION, Header, Payload, SenderKind};
use nalgebra::{Matrix4, Vector4};

fn tracks() -> Vec<Track> {
    (0..5)
        .map(|i| Track {
            label: Label::new(i, 2 * i),
            existence: 0.1 + 0.15 * i as f64,
            density: Mixture::new(vec![
                Component::new(0.25, Vector4::new(i as f64, -1.5, 3.0, 0.1), Matrix4::identity() * 2.0),
                Component::new(
                    0.75,
                    Vector4::new(1e3, 1e-3, -7.0, 1.0 / 3.0),
                    Matrix4::identity() * 0.5,
                ),
            ]),
        })
        .collect()
}

fn header(bytes: &[u8], crc: u32) -> Header {
    Header {
        version: FORMAT_VERSION,
        network: "n".into(),
        kind: Some(SenderKind::Fusion),
        sender: "center".into(),
        scan: 7,
        scan_time: 7.0,
        payload_len: bytes.len() as u64,
        checksum: crc,
        sent_ns: 0,
        nonce: 0,
        sequence: 0,
        mac: [0; 32],
    }
}

#[test]
fn round_trip_is_bit_exact_through_uninitialised_memory() {
    let fused: Vec<FusedTrack> = tracks()
        .into_iter()
        .map(|t| FusedTrack {
            sources: vec![(Source::Sensor(1), t.label), (Source::Fusion(3), Label::new(9, 9))],
            track: t,
        })
        .collect();
    let payload = Payload::from_fused(&fused, vec!["sensor/1".into(), "sensor/3".into()]);
    let len = wire::encoded_len(&payload);
    let mut buf = vec![MaybeUninit::<u8>::uninit(); len];
    let crc = wire::encode_into(&payload, &mut buf).unwrap();
    let bytes: Vec<u8> = buf.iter().map(|b| unsafe { b.assume_init() }).collect();
    assert_eq!((bytes.clone(), crc), wire::encode_to_vec(&payload));
    let back = wire::decode(&header(&bytes, crc), &bytes, 1 << 20).unwrap();
    assert_eq!(back, payload);
    let round: Vec<FusedTrack> = back.tracks.iter().map(|t| t.to_fused()).collect();
    assert_eq!(round, fused);
    // A buffer of the wrong size is refused, not overrun.
    let mut short = vec![MaybeUninit::<u8>::uninit(); len - 1];
    assert!(wire::encode_into(&payload, &mut short).is_err());
}

#[test]
fn every_bad_header_or_frame_is_a_typed_error() {
    let good = Payload::from_tracks(&tracks());
    let (bytes, crc) = wire::encode_to_vec(&good);
    let h = header(&bytes, crc);
    let check = |h: &Header, b: &[u8], max: u64| wire::decode(h, b, max);
    assert!(matches!(
        check(
            &Header {
                version: FORMAT_VERSION + 1,
                ..h.clone()
            },
            &bytes,
            1 << 20
        ),
        Err(DecodeError::Version { found }) if found == FORMAT_VERSION + 1
    ));
    assert!(matches!(
        check(
            &Header {
                kind: None,
                ..h.clone()
            },
            &bytes,
            1 << 20
        ),
        Err(DecodeError::SenderKind)
    ));
    assert!(matches!(check(&h, &bytes, 16), Err(DecodeError::TooLong { .. })));
    assert!(matches!(
        check(&h, &bytes[1..], 1 << 20),
        Err(DecodeError::LengthMismatch { .. })
    ));
    assert!(matches!(
        check(
            &Header {
                checksum: crc ^ 1,
                ..h.clone()
            },
            &bytes,
            1 << 20
        ),
        Err(DecodeError::Checksum)
    ));
    assert!(matches!(
        check(
            &Header {
                scan_time: f64::NAN,
                ..h.clone()
            },
            &bytes,
            1 << 20
        ),
        Err(DecodeError::BadScanTime(_))
    ));
    let garbage = vec![0xffu8; 40];
    let gh = header(&garbage, crc32fast::hash(&garbage));
    assert!(matches!(check(&gh, &garbage, 1 << 20), Err(DecodeError::Malformed(_))));
    let mut trailing = bytes.clone();
    trailing.push(0);
    let th = header(&trailing, crc32fast::hash(&trailing));
    assert!(matches!(check(&th, &trailing, 1 << 20), Err(DecodeError::Trailing(1))));
}

#[test]
fn every_bad_payload_value_is_a_typed_error() {
    let good = Payload::from_tracks(&tracks());
    let reencode = |p: &Payload| {
        let (b, c) = wire::encode_to_vec(p);
        wire::decode(&header(&b, c), &b, 1 << 20)
    };
    let mut p = good.clone();
    p.tracks[1].components[0].cov[5] = f64::NAN;
    assert!(matches!(reencode(&p), Err(DecodeError::BadTrack { .. })));
    let mut p = good.clone();
    p.tracks[1].components[0].cov[0] = -1.0;
    assert!(
        matches!(reencode(&p), Err(DecodeError::BadTrack { .. })),
        "not positive definite"
    );
    let mut p = good.clone();
    p.tracks[1].components[0].cov[1] = 0.3;
    assert!(matches!(reencode(&p), Err(DecodeError::BadTrack { .. })), "asymmetric");
    let mut p = good.clone();
    p.tracks[2].existence = 1.5;
    assert!(matches!(reencode(&p), Err(DecodeError::BadTrack { .. })));
    let mut p = good.clone();
    p.tracks[2].components[1].weight = 0.0;
    assert!(matches!(reencode(&p), Err(DecodeError::BadTrack { .. })));
    let mut p = good.clone();
    p.tracks[3].label = p.tracks[0].label;
    assert!(matches!(reencode(&p), Err(DecodeError::DuplicateLabel(_))));
    assert!(reencode(&good).is_ok());
}

/// On an authenticated network a message verifies only under its key and
/// only as sent: any changed header field or payload byte is a forgery.
#[test]
fn the_mac_binds_header_and_payload_to_the_key() {
    let payload = Payload::from_tracks(&tracks());
    let (bytes, crc) = wire::encode_to_vec(&payload);
    let key = [7u8; 32];
    let mut h = header(&bytes, crc);
    h.nonce = 0x1234;
    h.sequence = 9;
    h.mac = wire::mac(&key, &h, &bytes);
    let check = |h: &Header, b: &[u8], k: &[u8; 32]| wire::decode_authenticated(h, b, 1 << 20, Some(k));
    assert_eq!(check(&h, &bytes, &key).unwrap(), payload);
    assert!(
        matches!(check(&h, &bytes, &[8u8; 32]), Err(DecodeError::Forged)),
        "another key"
    );
    for changed in [
        Header { scan: 8, ..h.clone() },
        Header {
            sender: "3".into(),
            ..h.clone()
        },
        Header {
            sequence: 10,
            ..h.clone()
        },
        Header {
            nonce: 0x1235,
            ..h.clone()
        },
        Header {
            scan_time: 7.5,
            ..h.clone()
        },
    ] {
        assert!(
            matches!(check(&changed, &bytes, &key), Err(DecodeError::Forged)),
            "{changed:?}"
        );
    }
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 1;
    let fh = Header {
        checksum: crc32fast::hash(&flipped),
        ..h.clone()
    };
    assert!(matches!(check(&fh, &flipped, &key), Err(DecodeError::Forged)));
    // A payload over the bound is refused before it is hashed.
    assert!(matches!(
        wire::decode_authenticated(&h, &bytes, 64, Some(&[8u8; 32])),
        Err(DecodeError::TooLong { .. })
    ));
    // Without a key the MAC is not looked at.
    assert!(wire::decode_authenticated(&Header { mac: [0; 32], ..h }, &bytes, 1 << 20, None).is_ok());
}

/// A message of format 3 (bincode, before the records) is refused by its
/// header's version, with both versions named.
#[test]
fn a_format_3_message_is_refused_by_name() {
    let (bytes, crc) = wire::encode_to_vec(&Payload::from_tracks(&tracks()));
    let h = Header {
        version: 3,
        ..header(&bytes, crc)
    };
    let e = wire::decode(&h, &bytes, 1 << 20).unwrap_err();
    assert!(matches!(e, DecodeError::Version { found: 3 }));
    assert_eq!(e.to_string(), format!("format version 3, expected {FORMAT_VERSION}"));
    assert_eq!(FORMAT_VERSION, 5);
}

/// The view hands out the sender's values where they lie: typed slices in
/// the documented layout, each track's own components, lookup by label.
#[test]
fn the_view_reads_the_records_in_place() {
    let sent = tracks();
    let (bytes, crc) = wire::encode_to_vec(&wire::Posterior(&sent));
    assert_eq!(
        (bytes.clone(), crc),
        wire::encode_to_vec(&Payload::from_tracks(&sent)),
        "a posterior encodes as its owned payload does"
    );
    let aligned = AlignedBytes::copy_from(&bytes);
    let v = wire::view(&header(&bytes, crc), &aligned, 1 << 20).unwrap();
    let components: usize = sent.iter().map(|t| t.density.components.len()).sum();
    assert_eq!(
        bytes.len(),
        16 + 32 * sent.len() + 4 * (sent.len() + sent.len() % 2) + 168 * components
    );
    assert_eq!(v.tracks.as_ptr().cast::<u8>(), aligned[16..].as_ptr(), "no copy");
    assert_eq!(v.to_tracks(), sent);
    for t in &sent {
        let r = v
            .find([t.label.birth_scan, t.label.index])
            .expect("every label is found");
        assert_eq!(r.existence, t.existence);
        let first = v.components_of(r)[0];
        let c = &t.density.components[0];
        assert_eq!(first.weight, c.weight);
        assert_eq!(first.cov[1], c.cov[(0, 1)], "row-major");
    }
    assert!(v.find([99, 99]).is_none());
    // At an odd address the view refuses rather than reading misaligned.
    let mut shifted = AlignedBytes::zeroed(bytes.len() + 1);
    shifted.as_mut_slice()[1..].copy_from_slice(&bytes);
    assert!(matches!(
        wire::check_payload(&shifted[1..]),
        Err(DecodeError::Misaligned)
    ));
    // ... and the owned decoder copies it into place.
    assert_eq!(
        wire::decode(&header(&bytes, crc), &shifted[1..], 1 << 20).unwrap(),
        Payload::from_tracks(&sent)
    );
}

/// A message whose counts and records disagree is an encoding error, not
/// a panic or an overrun.
#[test]
fn a_message_that_miscounts_is_refused_by_the_writer() {
    struct Liar(Vec<Track>, usize);
    impl wire::Encode for Liar {
        fn counts(&self) -> wire::Counts {
            let mut c = wire::Posterior(&self.0).counts();
            c.components += self.1;
            c.components -= 1;
            c
        }
        fn write(&self, w: &mut wire::RecordWriter<'_>) {
            wire::Posterior(&self.0).write(w)
        }
    }
    for extra in [0, 2] {
        let liar = Liar(tracks(), extra);
        let mut buf = vec![MaybeUninit::<u8>::uninit(); wire::encoded_len(&liar)];
        assert!(matches!(
            wire::encode_into(&liar, &mut buf),
            Err(wire::EncodeError::Counts { .. })
        ));
    }
}

/// The positive-definiteness test against nalgebra's Cholesky, on the
/// edges: singular, barely definite, indefinite, asymmetric.
#[test]
fn positive_definiteness_matches_a_cholesky_factorisation() {
    let b = Matrix4::new(
        1.0, 2.0, 0.0, 1.0, 0.0, 1.0, 3.0, 0.0, 2.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
    );
    let spd = b * b.transpose();
    let singular = {
        let mut r = b;
        r.set_row(3, &(b.row(0) + b.row(1)));
        r * r.transpose()
    };
    let to_array = |m: Matrix4<f64>| -> [f64; 16] { std::array::from_fn(|k| m[(k / 4, k % 4)]) };
    for (m, name) in [
        (spd, "definite"),
        (spd + Matrix4::identity() * 1e-9, "definite, shifted"),
        (singular - Matrix4::identity() * 1e-6, "indefinite"),
        (spd - Matrix4::identity() * 50.0, "indefinite, shifted"),
        (Matrix4::identity() * 1e-300, "tiny"),
        (Matrix4::identity() * 1e300, "huge"),
    ] {
        let expect = nalgebra::Cholesky::new(m).is_some();
        assert_eq!(wire::is_spd(&to_array(m)), expect, "{name}");
    }
    let mut asym = to_array(spd);
    asym[1] += 1e-6 * asym[0];
    assert!(!wire::is_spd(&asym), "asymmetric beyond 1e-9 of the largest entry");
    asym[1] = asym[4] + 1e-12;
    assert!(wire::is_spd(&asym), "asymmetric within rounding");
}

/// Header names are inline, cut on a character boundary, and shown up to
/// the first byte that is not UTF-8.
#[test]
fn header_names_are_inline_and_cut_cleanly() {
    let long = "é".repeat(20);
    let n = wire::Name::from(long.as_str());
    assert_eq!(n.as_str(), "é".repeat(16));
    let mut raw = [0u8; wire::NAME_LEN];
    raw[..4].copy_from_slice(b"ab\xffc");
    let n = wire::Name::from_bytes(raw);
    assert_eq!(n.as_str(), "ab");
    assert_eq!(n.as_bytes(), b"ab\xffc");
    let network = String::from("center");
    assert!(
        wire::Name::from("center") == network,
        "compares with the config's String"
    );
}

/// Through real shared memory: a message that fails the receivers' checks
/// is refused by the publisher and never sent (nor given a sequence
/// number); a valid one arrives whole, read in place, with its header.
#[test]
fn the_publisher_sends_only_what_receivers_accept() {
    use labelfuse_daemon::transport::{self as ipc, Inlet, Outlet, PublishError};
    let domain = format!("lfwire{}_", std::process::id());
    {
        let node = ipc::create_node(&domain, "wire-test").unwrap();
        let service = ipc::sensor_service("n", 1);
        let inlet = Inlet::new(&node, &service).unwrap();
        let outlet = Outlet::new(&node, &service, "n", SenderKind::Sensor, "1", 4096, None).unwrap();
        let mut bad = Payload::from_tracks(&tracks());
        bad.tracks[2].components[0].cov[5] = f64::NAN;
        assert!(matches!(
            outlet.publish(3, 3.0, &bad, 1 << 20),
            Err(PublishError::Refused(DecodeError::BadTrack { .. }))
        ));
        assert!(matches!(
            outlet.publish(3, 3.0, &wire::Posterior(&tracks()), 64),
            Err(PublishError::Refused(DecodeError::TooLong { .. }))
        ));
        outlet.publish(4, 4.0, &wire::Posterior(&tracks()), 1 << 20).unwrap();
        let mut got = Vec::new();
        inlet
            .receive(1 << 20, None, |h, checked| {
                got.push((h.scan, h.sequence, h.sender.to_string(), checked.map(|v| v.to_tracks())))
            })
            .unwrap();
        assert_eq!(got.len(), 1, "only the valid message was sent");
        let (scan, sequence, sender, received) = got.pop().unwrap();
        assert_eq!((scan, sequence, sender.as_str()), (4, 1, "1"));
        assert_eq!(received.unwrap(), tracks());
    }
    ipc::remove_domain_leftovers(&domain);
}

/// A measurement payload written the documented way, by hand: the count,
/// a zero word, then x, y per report.
fn measurement_bytes(count: u64, reserved: u64, reports: &[[f64; 2]]) -> AlignedBytes {
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&count.to_ne_bytes());
    bytes.extend_from_slice(&reserved.to_ne_bytes());
    for r in reports {
        bytes.extend_from_slice(&r[0].to_ne_bytes());
        bytes.extend_from_slice(&r[1].to_ne_bytes());
    }
    AlignedBytes::copy_from(&bytes)
}

fn producer_header(bytes: &[u8]) -> Header {
    Header {
        kind: Some(SenderKind::Producer),
        ..header(bytes, crc32fast::hash(bytes))
    }
}

#[test]
fn a_measurement_message_is_written_in_the_documented_layout_and_read_in_place() {
    let reports = [[1.5, -2.0], [1e6, 3.25], [0.0, -0.0]];
    let len = wire::measurements_len(reports.len());
    assert_eq!(len, 16 + 16 * 3);
    let mut buf = AlignedBytes::zeroed(len);
    // The encoder writes through MaybeUninit; zeroed bytes are valid input.
    let uninit: &mut [MaybeUninit<u8>] =
        unsafe { std::slice::from_raw_parts_mut(buf.as_mut_slice().as_mut_ptr().cast(), len) };
    let crc = wire::encode_measurements(&reports, uninit).unwrap();
    let expected = measurement_bytes(3, 0, &reports);
    assert_eq!(buf.as_slice(), expected.as_slice());
    assert_eq!(crc, crc32fast::hash(expected.as_slice()));
    let read = wire::view_measurements(&producer_header(&buf), &buf, 1 << 20, None).unwrap();
    assert_eq!(read.iter().map(|r| [r.x, r.y]).collect::<Vec<_>>(), reports);
    assert_eq!(
        read.as_ptr().cast::<u8>(),
        buf.as_slice()[16..].as_ptr(),
        "not read in place"
    );
    let mut small = vec![MaybeUninit::<u8>::uninit(); len - 1];
    assert!(wire::encode_measurements(&reports, &mut small).is_err());
}

#[test]
fn every_bad_measurement_message_is_a_typed_error() {
    let good = measurement_bytes(2, 0, &[[1.0, 2.0], [3.0, 4.0]]);
    type Expect = fn(&DecodeError) -> bool;
    type Edit = fn(Header) -> Header;
    let same = |h: Header| h;
    let malformed: Expect = |e| matches!(e, DecodeError::Malformed(_));
    // (what, payload, what is done to its valid header, the error expected)
    let cases: [(&str, AlignedBytes, Edit, Expect); 9] = [
        ("not finite", measurement_bytes(1, 0, &[[f64::NAN, 0.0]]), same, |e| {
            matches!(e, DecodeError::BadMeasurement { index: 0, .. })
        }),
        (
            "infinite second",
            measurement_bytes(2, 0, &[[0.0, 0.0], [0.0, f64::INFINITY]]),
            same,
            |e| matches!(e, DecodeError::BadMeasurement { index: 1, .. }),
        ),
        (
            "count too high",
            measurement_bytes(3, 0, &[[0.0, 0.0]]),
            same,
            malformed,
        ),
        ("count overflows", measurement_bytes(u64::MAX, 0, &[]), same, malformed),
        ("reserved word", measurement_bytes(0, 1, &[]), same, malformed),
        ("short", AlignedBytes::copy_from(&good[..8]), same, malformed),
        (
            "a sensor's header",
            good.clone(),
            |h| Header {
                kind: Some(SenderKind::Sensor),
                ..h
            },
            |e| matches!(e, DecodeError::SenderKind),
        ),
        (
            "checksum",
            good.clone(),
            |h| Header { checksum: 1, ..h },
            |e| matches!(e, DecodeError::Checksum),
        ),
        (
            "scan time",
            good.clone(),
            |h| Header {
                scan_time: f64::NAN,
                ..h
            },
            |e| matches!(e, DecodeError::BadScanTime(_)),
        ),
    ];
    for (what, bytes, edit, expected) in cases {
        match wire::view_measurements(&edit(producer_header(&bytes)), &bytes, 1 << 20, None) {
            Err(e) => assert!(expected(&e), "{what}: {e}"),
            Ok(r) => panic!("{what}: accepted {r:?}"),
        }
    }
    assert!(matches!(
        wire::view_measurements(&producer_header(&good), &good, 16, None),
        Err(DecodeError::TooLong { .. })
    ));
    // A producer cannot pass for a sensor on a posterior service.
    let (bytes, crc) = wire::encode_to_vec(&Payload::from_tracks(&tracks()));
    let as_producer = Header {
        kind: Some(SenderKind::Producer),
        ..header(&bytes, crc)
    };
    assert!(matches!(
        wire::decode(&as_producer, &bytes, 1 << 20),
        Err(DecodeError::SenderKind)
    ));
}

#[test]
fn a_statistics_record_round_trips_and_is_checked() {
    use labelfuse_daemon::wire::NodeStats;
    let s = NodeStats {
        pid: 42,
        published: 7,
        scan_rate_hz: 9.5,
        latency_p50_ns: 1.5e5,
        latency_p99_ns: 6.0e5,
        oldest_input_s: 0.85,
        too_old: 3,
        last: 1,
        ..NodeStats::default()
    };
    let bytes = s.as_bytes().to_vec();
    assert_eq!(NodeStats::from_bytes(&bytes).unwrap(), s);
    assert!(matches!(
        NodeStats::from_bytes(&bytes[1..]),
        Err(DecodeError::Malformed(_))
    ));
    for bad in [
        NodeStats {
            scan_rate_hz: f64::NAN,
            ..s
        },
        NodeStats {
            latency_p99_ns: -1.0,
            ..s
        },
        NodeStats { last: 2, ..s },
        NodeStats {
            oldest_input_s: f64::INFINITY,
            ..s
        },
    ] {
        assert!(NodeStats::from_bytes(bad.as_bytes()).is_err(), "{bad:?}");
    }
    // Through the message checks: a producer's header is refused.
    let h = Header {
        kind: Some(SenderKind::Sensor),
        ..header(&bytes, crc32fast::hash(&bytes))
    };
    assert_eq!(wire::view_stats(&h, &bytes, bytes.len() as u64, None).unwrap(), s);
    let p = Header {
        kind: Some(SenderKind::Producer),
        ..h.clone()
    };
    assert!(matches!(
        wire::view_stats(&p, &bytes, bytes.len() as u64, None),
        Err(DecodeError::SenderKind)
    ));
}

/// The header crosses hosts as little-endian fields in declaration order:
/// on a little-endian machine that is exactly its `#[repr(C)]` memory (it
/// has no padding), and it comes back field for field; a short buffer is
/// refused.
#[test]
fn a_header_crosses_hosts_unchanged() {
    use labelfuse_daemon::transport::MessageHeader;
    assert_eq!(std::mem::size_of::<MessageHeader>(), MessageHeader::WIRE_LEN);
    use rand::RngExt as _;
    let mut rng = rand::rng();
    for _ in 0..100 {
        let mut h = MessageHeader {
            version: rng.random(),
            kind: rng.random(),
            scan: rng.random(),
            checksum: rng.random(),
            scan_time: rng.random::<f64>() * 1e6,
            payload_len: rng.random(),
            sent_ns: rng.random(),
            nonce: rng.random(),
            sequence: rng.random(),
            ..MessageHeader::default()
        };
        rng.fill(&mut h.network[..]);
        rng.fill(&mut h.sender[..]);
        rng.fill(&mut h.mac[..]);
        let bytes = h.to_le_bytes();
        if cfg!(target_endian = "little") {
            // SAFETY: a plain-old-data repr(C) struct read as its bytes.
            let memory = unsafe {
                std::slice::from_raw_parts((&h as *const MessageHeader).cast::<u8>(), MessageHeader::WIRE_LEN)
            };
            assert_eq!(&bytes[..], memory);
        }
        let back = MessageHeader::from_le_bytes(&bytes).unwrap();
        assert_eq!(back.to_le_bytes(), bytes);
        assert_eq!(back.to_header(), h.to_header());
        assert!(MessageHeader::from_le_bytes(&bytes[..MessageHeader::WIRE_LEN - 1]).is_none());
    }
}

/// The bounds of a track for a fusion node: positions up to ten of the
/// region's larger side outside it, variances up to that reach squared;
/// just inside passes, just outside (or NaN) fails, whichever component.
#[test]
fn tracks_past_the_regions_bounds_are_refused() {
    use labelfuse::models::Region;
    let region = Region {
        x: [0.0, 2000.0],
        y: [-500.0, 500.0],
    };
    let bounds = wire::Bounds::around(&region);
    // Larger side 2000 m: reach 20 000 m, variance ceiling 4e8.
    let (reach, ceiling) = (10.0 * 2000.0, (10.0f64 * 2000.0).powi(2));
    let check = |edit: &dyn Fn(&mut Payload)| {
        let mut p = Payload::from_tracks(&tracks());
        edit(&mut p);
        let (b, c) = wire::encode_to_vec(&p);
        let aligned = AlignedBytes::copy_from(&b);
        wire::view(&header(&b, c), &aligned, 1 << 20).and_then(|v| bounds.check(&v))
    };
    assert!(check(&|_| {}).is_ok());
    let edges: [(usize, f64); 4] = [
        (0, -reach),
        (0, 2000.0 + reach),
        (1, -500.0 - reach),
        (1, 500.0 + reach),
    ];
    for (axis, edge) in edges {
        let outward = edge.signum() * (1.0 + 1e-12 * edge.abs());
        assert!(
            check(&|p| p.tracks[2].components[1].mean[axis] = edge).is_ok(),
            "{axis} at {edge}"
        );
        assert!(
            matches!(
                check(&|p| p.tracks[2].components[1].mean[axis] = edge + outward),
                Err(DecodeError::BadTrack { label: [2, 4], .. })
            ),
            "{axis} past {edge}"
        );
    }
    for d in [0, 5, 10, 15] {
        assert!(
            check(&|p| p.tracks[4].components[0].cov[d] = ceiling).is_ok(),
            "entry {d} at the ceiling"
        );
        for v in [ceiling * (1.0 + 1e-12), 1e300, f64::NAN] {
            assert!(
                check(&|p| p.tracks[4].components[0].cov[d] = v).is_err(),
                "entry {d} = {v}"
            );
        }
    }
    // Velocities are not bounded by position: a fast track far inside passes.
    assert!(check(&|p| p.tracks[0].components[0].mean[2] = 1e6).is_ok());
}
