//! The wire format of posteriors and consensus tracks: a fixed header (see
//! [`Header`]) and a bincode-2 payload. This module owns the codec: encoding
//! writes straight into a caller-provided (possibly uninitialised) buffer,
//! decoding validates everything and returns a typed error, never panics.

use std::mem::MaybeUninit;

use serde::{Deserialize, Serialize};

use crate::numerics::gaussian::{Component, Mixture};
use crate::types::{FusedTrack, Label, Source, State, StateCov, Track};

/// Version of the header and payload layout; bumped on any change
/// (2: sources name sensors and fusion nodes apart; 3: nonce, sequence and
/// MAC in the header).
pub const FORMAT_VERSION: u32 = 3;

/// The 32-byte key of an authenticated network.
pub type AuthKey = [u8; 32];

/// Who sent a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum SenderKind {
    Sensor = 1,
    Fusion = 2,
}

impl SenderKind {
    /// The kind a header's number stands for; None for any other number
    /// (the message is then rejected, never taken for a sensor's).
    pub fn from_wire(kind: u32) -> Option<Self> {
        match kind {
            1 => Some(SenderKind::Sensor),
            2 => Some(SenderKind::Fusion),
            _ => None,
        }
    }
}

/// The fields every message carries besides its payload.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub version: u32,
    /// Network name (at most [`NAME_LEN`] bytes).
    pub network: String,
    /// None when the header names no known kind (rejected by [`decode`]).
    pub kind: Option<SenderKind>,
    /// Sender id: a sensor's number or a fusion node's name.
    pub sender: String,
    pub scan: u32,
    /// Scan time (s since the start of the scenario).
    pub scan_time: f64,
    pub payload_len: u64,
    /// CRC-32 of the payload bytes.
    pub checksum: u32,
    /// Wall-clock send time (ns since the Unix epoch), for latency figures.
    pub sent_ns: u64,
    /// The sender's incarnation, drawn at random when its publisher starts.
    pub nonce: u64,
    /// Counts the sender's messages within its incarnation, from 1.
    pub sequence: u64,
    /// Keyed BLAKE3 of every other field and the payload; zero on a network
    /// without a key.
    pub mac: [u8; 32],
}

impl Header {
    /// Whether the header says a fusion node sent it.
    pub fn sender_is_fusion(&self) -> bool {
        self.kind == Some(SenderKind::Fusion)
    }
}

/// Longest network or sender name on the wire.
pub const NAME_LEN: usize = 32;

/// A track as sent: label, existence, mixture, and (for consensus tracks) the
/// local tracks it was fused from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WireTrack {
    pub label: [u32; 2],
    pub existence: f64,
    pub components: Vec<WireComponent>,
    /// `(source, [birth scan, index])` of contributing tracks.
    pub sources: Vec<(Source, [u32; 2])>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WireComponent {
    pub weight: f64,
    pub mean: [f64; 4],
    /// Row-major 4 × 4 covariance.
    pub cov: [f64; 16],
}

/// The payload: the tracks and, for consensus messages, which sources
/// contributed to this scan.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    pub tracks: Vec<WireTrack>,
    pub contributors: Vec<String>,
}

impl WireTrack {
    pub fn from_track(t: &Track, sources: &[(Source, Label)]) -> Self {
        Self {
            label: [t.label.birth_scan, t.label.index],
            existence: t.existence,
            components: t
                .density
                .components
                .iter()
                .map(|c| WireComponent {
                    weight: c.weight,
                    mean: [c.mean[0], c.mean[1], c.mean[2], c.mean[3]],
                    cov: std::array::from_fn(|k| c.cov[(k / 4, k % 4)]),
                })
                .collect(),
            sources: sources.iter().map(|(s, l)| (*s, [l.birth_scan, l.index])).collect(),
        }
    }

    pub fn to_track(&self) -> Track {
        Track {
            label: Label::new(self.label[0], self.label[1]),
            existence: self.existence,
            density: Mixture::new(
                self.components
                    .iter()
                    .map(|c| {
                        Component::new(
                            c.weight,
                            State::from_column_slice(&c.mean),
                            StateCov::from_row_slice(&c.cov),
                        )
                    })
                    .collect(),
            ),
        }
    }

    pub fn to_fused(&self) -> FusedTrack {
        FusedTrack {
            track: self.to_track(),
            sources: self.sources.iter().map(|(s, l)| (*s, Label::new(l[0], l[1]))).collect(),
        }
    }
}

impl Payload {
    /// A sensor's posterior.
    pub fn from_tracks(tracks: &[Track]) -> Self {
        Self {
            tracks: tracks.iter().map(|t| WireTrack::from_track(t, &[])).collect(),
            contributors: Vec::new(),
        }
    }

    /// A fusion node's consensus.
    pub fn from_fused(tracks: &[FusedTrack], contributors: Vec<String>) -> Self {
        Self {
            tracks: tracks
                .iter()
                .map(|f| WireTrack::from_track(&f.track, &f.sources))
                .collect(),
            contributors,
        }
    }
}

/// Why a payload could not be encoded into its buffer.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("encoding")]
    Bincode(#[from] bincode::error::EncodeError),
    #[error("wrote {wrote} of {len} bytes")]
    Short { wrote: usize, len: usize },
}

/// Why a message was rejected.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("format version {found}, expected {FORMAT_VERSION}")]
    Version { found: u32 },
    #[error("payload of {len} bytes exceeds the maximum of {max}")]
    TooLong { len: u64, max: u64 },
    #[error("header says {header} payload bytes, message has {actual}")]
    LengthMismatch { header: u64, actual: u64 },
    #[error("checksum mismatch")]
    Checksum,
    #[error("payload does not decode")]
    Malformed(#[source] bincode::error::DecodeError),
    #[error("{0} trailing bytes after the payload")]
    Trailing(usize),
    #[error("track {label:?}: {what}")]
    BadTrack { label: [u32; 2], what: String },
    #[error("label {0:?} appears twice")]
    DuplicateLabel([u32; 2]),
    #[error("the sender kind is neither a sensor (1) nor a fusion node (2)")]
    SenderKind,
    #[error("the message authentication code does not match (wrong key, or forged)")]
    Forged,
    #[error("scan time {0} is not finite")]
    BadScanTime(f64),
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
}

/// Encoded length of a payload (the size pass before loaning a buffer).
pub fn encoded_len(payload: &Payload) -> usize {
    let mut size = bincode::enc::write::SizeWriter::default();
    bincode::serde::encode_into_writer(payload, &mut size, config()).expect("sizing never fails");
    size.bytes_written
}

/// Writes into uninitialised memory without ever forming `&mut [u8]` over it.
struct UninitWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    pos: usize,
}

impl bincode::enc::write::Writer for UninitWriter<'_> {
    fn write(&mut self, bytes: &[u8]) -> Result<(), bincode::error::EncodeError> {
        let end = self.pos + bytes.len();
        if end > self.buf.len() {
            return Err(bincode::error::EncodeError::UnexpectedEnd);
        }
        self.buf[self.pos..end].write_copy_of_slice(bytes);
        self.pos = end;
        Ok(())
    }
}

/// Encodes `payload` into `buf` (exactly [`encoded_len`] bytes) and returns
/// the CRC-32 of what was written. Every byte of `buf` is initialised on
/// success.
pub fn encode_into(payload: &Payload, buf: &mut [MaybeUninit<u8>]) -> Result<u32, EncodeError> {
    let mut w = UninitWriter { buf, pos: 0 };
    bincode::serde::encode_into_writer(payload, &mut w, config())?;
    if w.pos != w.buf.len() {
        return Err(EncodeError::Short {
            wrote: w.pos,
            len: w.buf.len(),
        });
    }
    // SAFETY: the writer initialised every byte up to `pos`, which is the
    // whole buffer; MaybeUninit<u8> has the layout of u8.
    let bytes = unsafe { std::slice::from_raw_parts(w.buf.as_ptr().cast::<u8>(), w.buf.len()) };
    Ok(crc32fast::hash(bytes))
}

/// Encodes into a fresh vector (tests, benchmarks and non-IPC transports).
pub fn encode_to_vec(payload: &Payload) -> (Vec<u8>, u32) {
    let bytes = bincode::serde::encode_to_vec(payload, config()).expect("encoding to a Vec never fails");
    let crc = crc32fast::hash(&bytes);
    (bytes, crc)
}

/// The keyed BLAKE3 of a header (every field but the MAC itself, in a fixed
/// little-endian layout) and its payload.
pub fn mac(key: &AuthKey, h: &Header, payload: &[u8]) -> [u8; 32] {
    let mut hasher = blake3::Hasher::new_keyed(key);
    hasher.update(&h.version.to_le_bytes());
    hasher.update(&h.kind.map_or(0, |k| k as u32).to_le_bytes());
    for name in [&h.network, &h.sender] {
        hasher.update(&(name.len() as u64).to_le_bytes());
        hasher.update(name.as_bytes());
    }
    hasher.update(&h.scan.to_le_bytes());
    hasher.update(&h.scan_time.to_bits().to_le_bytes());
    hasher.update(&h.payload_len.to_le_bytes());
    hasher.update(&h.checksum.to_le_bytes());
    hasher.update(&h.sent_ns.to_le_bytes());
    hasher.update(&h.nonce.to_le_bytes());
    hasher.update(&h.sequence.to_le_bytes());
    hasher.update(payload);
    *hasher.finalize().as_bytes()
}

/// [`decode`] on an authenticated network: the MAC is checked first (in
/// constant time), so a forged message costs one hash and no parsing.
pub fn decode_authenticated(
    header: &Header,
    bytes: &[u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Result<Payload, DecodeError> {
    if let Some(key) = key
        && blake3::Hash::from_bytes(mac(key, header, bytes)) != blake3::Hash::from_bytes(header.mac)
    {
        return Err(DecodeError::Forged);
    }
    decode(header, bytes, max_len)
}

/// Checks the header against the received bytes, decodes and validates the
/// payload: finite values, existence in [0, 1], positive weights, symmetric
/// positive definite covariances, distinct labels.
pub fn decode(header: &Header, bytes: &[u8], max_len: u64) -> Result<Payload, DecodeError> {
    if header.version != FORMAT_VERSION {
        return Err(DecodeError::Version { found: header.version });
    }
    if header.kind.is_none() {
        return Err(DecodeError::SenderKind);
    }
    if header.payload_len > max_len {
        return Err(DecodeError::TooLong {
            len: header.payload_len,
            max: max_len,
        });
    }
    if header.payload_len != bytes.len() as u64 {
        return Err(DecodeError::LengthMismatch {
            header: header.payload_len,
            actual: bytes.len() as u64,
        });
    }
    if !header.scan_time.is_finite() {
        return Err(DecodeError::BadScanTime(header.scan_time));
    }
    if crc32fast::hash(bytes) != header.checksum {
        return Err(DecodeError::Checksum);
    }
    let limit = bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<{ 64 << 20 }>();
    let (payload, used): (Payload, usize) =
        bincode::serde::decode_from_slice(bytes, limit).map_err(DecodeError::Malformed)?;
    if used != bytes.len() {
        return Err(DecodeError::Trailing(bytes.len() - used));
    }
    validate(&payload)?;
    Ok(payload)
}

/// The payload checks of [`decode`], also run by senders so that no invalid
/// value is ever published.
pub fn validate(p: &Payload) -> Result<(), DecodeError> {
    let mut labels: Vec<[u32; 2]> = p.tracks.iter().map(|t| t.label).collect();
    labels.sort_unstable();
    if let Some(w) = labels.windows(2).find(|w| w[0] == w[1]) {
        return Err(DecodeError::DuplicateLabel(w[0]));
    }
    for t in &p.tracks {
        let bad = |what: String| DecodeError::BadTrack { label: t.label, what };
        if !(0.0..=1.0).contains(&t.existence) {
            return Err(bad(format!("existence {} outside [0, 1]", t.existence)));
        }
        if t.components.is_empty() {
            return Err(bad("no components".into()));
        }
        for (k, c) in t.components.iter().enumerate() {
            if !(c.weight.is_finite() && c.weight > 0.0) {
                return Err(bad(format!("component {k}: weight {}", c.weight)));
            }
            if c.mean.iter().chain(&c.cov).any(|v| !v.is_finite()) {
                return Err(bad(format!("component {k}: value not finite")));
            }
            let cov = StateCov::from_row_slice(&c.cov);
            let asym = (cov - cov.transpose()).abs().max();
            if asym > 1e-9 * cov.abs().max() || nalgebra::Cholesky::new(cov).is_none() {
                return Err(bad(format!(
                    "component {k}: covariance not symmetric positive definite"
                )));
            }
        }
    }
    Ok(())
}
