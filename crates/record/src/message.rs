//! One network message as a recording holds it: a JSON object any MCAP
//! reader can decode with the channel's JSON Schema (`schemas/*.json`),
//! which carries both what the message says (its header, its tracks,
//! reports or statistics, decoded) and the message itself, byte for byte,
//! for replay (`wire`: the 152-byte little-endian header followed by the
//! payload, in base64). No I/O here.

use base64::Engine as _;
use serde::{Deserialize, Serialize};

use labelfuse::types::Source;
use labelfuse_daemon::transport::MessageHeader;
use labelfuse_daemon::wire::{self, AlignedBytes, AuthKey, DecodeError, Header, NodeStats, Payload};

/// What a service carries, from the service it was read on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// A sensor's posterior, or a fusion node's consensus (live or lagged).
    Tracks,
    /// A producer's reports of one scan, for a fed sensor.
    Measurements,
    /// A node's statistics record.
    Stats,
}

impl Kind {
    /// The channel's schema: its name and its JSON Schema.
    pub fn schema(self) -> (&'static str, &'static str) {
        match self {
            Kind::Tracks => ("labelfuse.Tracks", include_str!("../schemas/tracks.json")),
            Kind::Measurements => ("labelfuse.Measurements", include_str!("../schemas/measurements.json")),
            Kind::Stats => ("labelfuse.NodeStats", include_str!("../schemas/node_stats.json")),
        }
    }

    /// The kind a schema name stands for.
    pub fn of_schema(name: &str) -> Option<Self> {
        [Kind::Tracks, Kind::Measurements, Kind::Stats]
            .into_iter()
            .find(|k| k.schema().0 == name)
    }
}

/// The header's fields, as JSON shows them.
#[derive(Serialize)]
struct HeaderJson<'a> {
    version: u32,
    /// 1 sensor, 2 fusion node, 3 producer.
    kind: u32,
    network: &'a str,
    sender: &'a str,
    scan: u32,
    scan_time: f64,
    payload_len: u64,
    checksum: u32,
    sent_ns: u64,
    nonce: u64,
    sequence: u64,
    /// Hex; all zeros on a network without a key.
    mac: String,
}

#[derive(Serialize)]
struct ComponentJson<'a> {
    weight: f64,
    mean: &'a [f64; 4],
    /// Row-major 4 × 4.
    cov: &'a [f64; 16],
}

#[derive(Serialize)]
struct SourceJson {
    /// `sensor` or `fusion`.
    kind: &'static str,
    id: u32,
    label: [u32; 2],
}

#[derive(Serialize)]
struct TrackJson<'a> {
    label: [u32; 2],
    existence: f64,
    components: Vec<ComponentJson<'a>>,
    sources: Vec<SourceJson>,
}

#[derive(Serialize)]
struct RecordedJson<'a> {
    service: &'a str,
    header: HeaderJson<'a>,
    /// Why the message fails the checks a receiver makes (null: it passes);
    /// a refused message is recorded all the same, without its body.
    refused: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tracks: Option<Vec<TrackJson<'a>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    contributors: Option<&'a [String]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reports: Option<Vec<[f64; 2]>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    stats: Option<NodeStats>,
    wire: String,
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    bytes.iter().fold(String::with_capacity(2 * bytes.len()), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

fn source_json(s: Source, label: [u32; 2]) -> SourceJson {
    let (kind, id) = match s {
        Source::Sensor(id) => ("sensor", id),
        Source::Fusion(id) => ("fusion", id),
    };
    SourceJson { kind, id, label }
}

/// The bytes that go on the wire for a message: its header as
/// [`MessageHeader::to_le_bytes`], then the payload.
pub fn wire_bytes(header: &MessageHeader, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MessageHeader::WIRE_LEN + payload.len());
    out.extend_from_slice(&header.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// A message as a recording holds it, and what its checks found.
pub struct Encoded {
    /// The JSON object.
    pub json: Vec<u8>,
    /// Whether it failed a receiver's checks.
    pub refused: bool,
    /// The tracks, when it carries tracks and passed.
    pub payload: Option<Payload>,
}

/// The JSON of one message read on `service`: the header's fields, the
/// body decoded (after the checks a receiver makes, the MAC under `key`
/// included), and the message's bytes.
pub fn to_json(
    kind: Kind,
    service: &str,
    header: &MessageHeader,
    payload: &[u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Encoded {
    let h = header.to_header();
    let aligned = AlignedBytes::copy_from(payload);
    let mut out = RecordedJson {
        service,
        header: HeaderJson {
            version: h.version,
            kind: header.kind,
            network: h.network.as_str(),
            sender: h.sender.as_str(),
            scan: h.scan,
            scan_time: h.scan_time,
            payload_len: h.payload_len,
            checksum: h.checksum,
            sent_ns: h.sent_ns,
            nonce: h.nonce,
            sequence: h.sequence,
            mac: hex(&h.mac),
        },
        refused: None,
        tracks: None,
        contributors: None,
        reports: None,
        stats: None,
        wire: base64::engine::general_purpose::STANDARD.encode(wire_bytes(header, payload)),
    };
    // The decoded payload must outlive `out`, which borrows from it.
    let mut decoded: Result<Payload, DecodeError> = Err(DecodeError::SenderKind);
    match kind {
        Kind::Tracks => {
            decoded = wire::view_authenticated(&h, &aligned, max_len, key).map(|v| v.to_payload());
            match &decoded {
                Ok(p) => {
                    out.tracks = Some(tracks_json(p));
                    out.contributors = Some(&p.contributors);
                }
                Err(e) => out.refused = Some(e.to_string()),
            }
        }
        Kind::Measurements => match wire::view_measurements(&h, &aligned, max_len, key) {
            Ok(reports) => out.reports = Some(reports.iter().map(|r| [r.x, r.y]).collect()),
            Err(e) => out.refused = Some(e.to_string()),
        },
        Kind::Stats => match wire::view_stats(&h, &aligned, NodeStats::LEN, key) {
            Ok(s) => out.stats = Some(s),
            Err(e) => out.refused = Some(e.to_string()),
        },
    }
    let json = serde_json::to_vec(&out).expect("a recorded message serialises");
    let refused = out.refused.is_some();
    drop(out);
    Encoded {
        json,
        refused,
        payload: decoded.ok(),
    }
}

fn tracks_json(p: &Payload) -> Vec<TrackJson<'_>> {
    p.tracks
        .iter()
        .map(|t| TrackJson {
            label: t.label,
            existence: t.existence,
            components: t
                .components
                .iter()
                .map(|c| ComponentJson {
                    weight: c.weight,
                    mean: &c.mean,
                    cov: &c.cov,
                })
                .collect(),
            sources: t.sources.iter().map(|&(s, l)| source_json(s, l)).collect(),
        })
        .collect()
}

/// A message read back from a recording: the header and payload as they
/// crossed the network.
#[derive(Clone, Debug)]
pub struct WireMessage {
    pub header: MessageHeader,
    pub payload: Vec<u8>,
}

impl WireMessage {
    /// The header as the codec sees it.
    pub fn codec_header(&self) -> Header {
        self.header.to_header()
    }
}

/// Why a recorded message cannot be read back.
#[derive(Debug, thiserror::Error)]
pub enum ParseError {
    #[error("not a recorded message: {0}")]
    Json(#[from] serde_json::Error),
    #[error("its `wire` field is not base64: {0}")]
    Base64(#[from] base64::DecodeError),
    #[error("its `wire` field has {0} bytes, fewer than a header's 152")]
    Short(usize),
    #[error("its `wire` field holds a payload of {actual} bytes where the header says {header}")]
    Length { header: u64, actual: usize },
}

#[derive(Deserialize)]
struct WireOnly {
    wire: String,
}

/// The message a recorded JSON object holds (its `wire` field), checked
/// for a whole header and a payload of the header's length.
pub fn parse(json: &[u8]) -> Result<WireMessage, ParseError> {
    let only: WireOnly = serde_json::from_slice(json)?;
    let bytes = base64::engine::general_purpose::STANDARD.decode(only.wire)?;
    let header = MessageHeader::from_le_bytes(&bytes).ok_or(ParseError::Short(bytes.len()))?;
    let payload = bytes[MessageHeader::WIRE_LEN..].to_vec();
    if header.payload_len != payload.len() as u64 {
        return Err(ParseError::Length {
            header: header.payload_len,
            actual: payload.len(),
        });
    }
    Ok(WireMessage { header, payload })
}

#[cfg(test)]
mod tests {
    use super::*;
    use labelfuse_daemon::wire::{SenderKind, WireComponent, WireTrack, encode_to_vec};

    fn header(kind: SenderKind, payload: &[u8], key: Option<&AuthKey>) -> MessageHeader {
        let mut h = MessageHeader {
            version: wire::FORMAT_VERSION,
            kind: kind as u32,
            network: wire::Name::from("net").to_bytes(),
            sender: wire::Name::from("2").to_bytes(),
            scan: 7,
            checksum: crc32fast::hash(payload),
            scan_time: 7.0,
            payload_len: payload.len() as u64,
            sent_ns: 1_700_000_000_123_456_789,
            nonce: 42,
            sequence: 9,
            mac: [0; 32],
        };
        if let Some(k) = key {
            h.mac = wire::mac(k, &h.to_header(), payload);
        }
        h
    }

    fn posterior() -> Vec<u8> {
        let mut cov = [0.0; 16];
        for i in 0..4 {
            cov[5 * i] = 1.0 + i as f64;
        }
        let p = Payload {
            tracks: vec![WireTrack {
                label: [3, 1],
                existence: 0.875,
                components: vec![WireComponent {
                    weight: 1.0,
                    mean: [1.5, -2.25, 0.1, 1e-300],
                    cov,
                }],
                sources: vec![(Source::Sensor(2), [3, 0])],
            }],
            contributors: vec![],
        };
        encode_to_vec(&p).0
    }

    /// The required keys and the properties of a JSON Schema object.
    fn keys(schema: &serde_json::Value) -> (Vec<String>, Vec<String>) {
        let names = |v: &serde_json::Value| -> Vec<String> {
            v.as_array()
                .map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
                .unwrap_or_default()
        };
        let props = schema["properties"]
            .as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default();
        (names(&schema["required"]), props)
    }

    #[test]
    fn a_message_round_trips_through_its_json_byte_for_byte() {
        let key = [7u8; 32];
        let payload = posterior();
        let h = header(SenderKind::Sensor, &payload, Some(&key));
        let encoded = to_json(Kind::Tracks, "svc", &h, &payload, 1 << 20, Some(&key));
        assert!(!encoded.refused);
        let back = parse(&encoded.json).unwrap();
        assert_eq!(back.payload, payload);
        assert_eq!(back.header.to_le_bytes(), h.to_le_bytes());
        // The decoded body says the same as the bytes: shortest round-trip
        // floats, 1e-300 included.
        let v: serde_json::Value = serde_json::from_slice(&encoded.json).unwrap();
        assert_eq!(v["tracks"][0]["components"][0]["mean"][3].as_f64(), Some(1e-300));
        assert_eq!(
            v["tracks"][0]["sources"][0],
            serde_json::json!({"kind": "sensor", "id": 2, "label": [3, 0]})
        );
        assert_eq!(v["header"]["mac"].as_str().unwrap(), hex(&h.mac));
    }

    #[test]
    fn every_kind_fills_what_its_schema_requires_and_nothing_it_does_not_name() {
        let stats = NodeStats {
            pid: 1,
            published: 3,
            ..NodeStats::default()
        };
        let cases: [(Kind, SenderKind, Vec<u8>); 3] = [
            (Kind::Tracks, SenderKind::Fusion, posterior()),
            (Kind::Stats, SenderKind::Sensor, stats.as_bytes().to_vec()),
            (Kind::Measurements, SenderKind::Producer, {
                let mut b = Vec::new();
                for w in [1u64, 0] {
                    b.extend_from_slice(&w.to_ne_bytes());
                }
                for x in [3.0f64, 4.0] {
                    b.extend_from_slice(&x.to_ne_bytes());
                }
                b
            }),
        ];
        for (kind, sender, payload) in cases {
            let h = header(sender, &payload, None);
            let encoded = to_json(kind, "svc", &h, &payload, 1 << 20, None);
            assert!(!encoded.refused, "{kind:?}: {}", String::from_utf8_lossy(&encoded.json));
            let v: serde_json::Value = serde_json::from_slice(&encoded.json).unwrap();
            let schema: serde_json::Value = serde_json::from_str(kind.schema().1).unwrap();
            assert_eq!(schema["title"], kind.schema().0);
            let (required, props) = keys(&schema);
            for r in &required {
                assert!(v.get(r).is_some(), "{kind:?}: no `{r}`");
            }
            for k in v.as_object().unwrap().keys() {
                assert!(props.contains(k), "{kind:?}: `{k}` is not in the schema");
            }
            let (header_required, _) = keys(&schema["$defs"]["header"]);
            for r in &header_required {
                assert!(v["header"].get(r).is_some(), "{kind:?}: no header `{r}`");
            }
            let body = match kind {
                Kind::Tracks => "tracks",
                Kind::Stats => "stats",
                Kind::Measurements => "reports",
            };
            assert!(v.get(body).is_some(), "{kind:?}");
        }
    }

    #[test]
    fn a_refused_message_is_recorded_with_the_reason_and_its_bytes() {
        let payload = posterior();
        let mut h = header(SenderKind::Sensor, &payload, None);
        h.checksum ^= 1;
        let encoded = to_json(Kind::Tracks, "svc", &h, &payload, 1 << 20, None);
        assert!(encoded.refused && encoded.payload.is_none());
        let v: serde_json::Value = serde_json::from_slice(&encoded.json).unwrap();
        assert!(v["refused"].as_str().unwrap().contains("checksum"), "{v}");
        assert!(v.get("tracks").is_none());
        assert_eq!(parse(&encoded.json).unwrap().payload, payload);
        // Forged under the network's key.
        let key = [1u8; 32];
        let h = header(SenderKind::Sensor, &payload, Some(&[2u8; 32]));
        assert!(to_json(Kind::Tracks, "svc", &h, &payload, 1 << 20, Some(&key)).refused);
    }

    #[test]
    fn a_wire_field_of_the_wrong_length_is_refused_on_reading() {
        let payload = posterior();
        let h = header(SenderKind::Sensor, &payload, None);
        let mut bytes = wire_bytes(&h, &payload);
        bytes.pop();
        let json = serde_json::json!({ "wire": base64::engine::general_purpose::STANDARD.encode(&bytes) });
        let e = parse(json.to_string().as_bytes()).unwrap_err();
        assert!(matches!(e, ParseError::Length { .. }), "{e}");
        let short = serde_json::json!({ "wire": "AAAA" });
        assert!(matches!(parse(short.to_string().as_bytes()), Err(ParseError::Short(3))));
    }
}
