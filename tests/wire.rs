//! The wire codec: round trip, and every rejection is a typed error.

use std::mem::MaybeUninit;

use labelfuse::daemon::wire::{self, DecodeError, FORMAT_VERSION, Header, Payload, SenderKind};
use labelfuse::numerics::gaussian::{Component, Mixture};
use labelfuse::types::{FusedTrack, Source};
use labelfuse::types::{Label, Track};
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
    // Without a key the MAC is not looked at.
    assert!(wire::decode_authenticated(&Header { mac: [0; 32], ..h }, &bytes, 1 << 20, None).is_ok());
}
