//! The wire format of posteriors and consensus tracks: a fixed header (see
//! [`Header`]) and a payload of fixed-size `#[repr(C)]` records that a
//! receiver reads where they lie, in the sender's shared memory.
//!
//! A payload is six sections, each a whole number of 8-byte words, so that
//! every record is aligned when the payload is:
//!
//! | section | record | bytes |
//! |---|---|---|
//! | head | [`PayloadHead`]: the four counts below | 16 |
//! | tracks | [`TrackRecord`] × t | 32 t |
//! | label order | `u32` × t, then a zero `u32` if t is odd | 4 t, rounded up to 8 |
//! | components | [`WireComponent`] × c | 168 c |
//! | sources | [`SourceRecord`] × s | 16 s |
//! | contributors | [`Name`] × n | 32 n |
//!
//! Track i owns the components and sources that follow those of track i − 1
//! (the record says where they start, so a receiver indexes them in O(1)).
//! The label order lists the tracks by increasing label; a receiver checks
//! that the labels strictly increase along it, which proves in one pass and
//! without allocating that the labels are distinct (strictly increasing
//! labels cannot repeat an index, so the order is a permutation, and every
//! label appears in it once).
//!
//! Encoding writes every record once, straight into a caller-provided
//! (possibly uninitialised) buffer; [`view`] checks a payload in place and
//! returns typed slices over it ([`PayloadView`]), or a typed error, never
//! a panic. Values are native-endian: the format is for one host's shared
//! memory, and the crate refuses to build it for a big-endian target.
//!
//! The module's parts: [`records`] (the layout and its writer), `check`
//! (the receiver's checks, in place), and [`measurements`] (the message a
//! driver sends a sensor node: one scan's reports).

mod check;
pub mod measurements;
pub mod records;
mod stats;

use std::mem::MaybeUninit;

pub use check::{Bounds, check_payload, is_spd};
pub use measurements::{
    MeasurementHead, MeasurementRecord, check_measurements, encode_measurements, measurements_len, view_measurements,
};
pub use records::{
    Consensus, Counts, Encode, EncodeError, Payload, PayloadHead, PayloadView, Posterior, RecordWriter, SourceRecord,
    TrackRecord, WireComponent, WireTrack, encode_into, encode_to_vec, encoded_len,
};
pub use stats::NodeStats;

#[cfg(target_endian = "big")]
compile_error!("the labelfuse wire format is little-endian");

/// Version of the header and payload layout; bumped on any change
/// (2: sources name sensors and fusion nodes apart; 3: nonce, sequence and
/// MAC in the header; 4: the payload is `#[repr(C)]` records read in place,
/// not bincode; 5: the statistics record has the inputs' ages).
pub const FORMAT_VERSION: u32 = 5;

/// The 32-byte key of an authenticated network.
pub type AuthKey = [u8; 32];

/// Who sent a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum SenderKind {
    Sensor = 1,
    Fusion = 2,
    /// A measurement producer: a driver, or `labelfuse replay`.
    Producer = 3,
}

impl SenderKind {
    /// The kind a header's number stands for; None for any other number
    /// (the message is then rejected, never taken for a sensor's).
    pub fn from_wire(kind: u32) -> Option<Self> {
        match kind {
            1 => Some(SenderKind::Sensor),
            2 => Some(SenderKind::Fusion),
            3 => Some(SenderKind::Producer),
            _ => None,
        }
    }
}

/// The fields every message carries besides its payload.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub version: u32,
    /// Network name (at most [`NAME_LEN`] bytes).
    pub network: Name,
    /// None when the header names no known kind (rejected by [`view`]).
    pub kind: Option<SenderKind>,
    /// Sender id: a sensor's number or a fusion node's name.
    pub sender: Name,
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

/// A network, sender or contributor name as the wire carries it: up to
/// [`NAME_LEN`] bytes, zero-padded, held inline (reading a header
/// allocates nothing). It is also the payload's contributor record.
#[derive(Clone, Copy, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(transparent)]
pub struct Name {
    bytes: [u8; NAME_LEN],
}

impl Name {
    /// The header's bytes as they are.
    pub fn from_bytes(bytes: [u8; NAME_LEN]) -> Self {
        Self { bytes }
    }

    /// The zero-padded bytes, for the header.
    pub fn to_bytes(self) -> [u8; NAME_LEN] {
        self.bytes
    }

    /// The bytes before the first zero.
    pub fn as_bytes(&self) -> &[u8] {
        let end = self.bytes.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
        &self.bytes[..end]
    }

    /// The name, up to its first byte that is not UTF-8 (a sender that
    /// writes such bytes is named by what can be shown).
    pub fn as_str(&self) -> &str {
        let bytes = self.as_bytes();
        match std::str::from_utf8(bytes) {
            Ok(s) => s,
            Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }
}

impl From<&str> for Name {
    /// Cut at [`NAME_LEN`] bytes, on a character boundary.
    fn from(name: &str) -> Self {
        let mut end = name.len().min(NAME_LEN);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; NAME_LEN];
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        Self { bytes }
    }
}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_bytes() == other.as_bytes()
    }
}

impl PartialEq<String> for Name {
    fn eq(&self, other: &String) -> bool {
        self == other.as_str()
    }
}

impl std::fmt::Display for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::fmt::Debug for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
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
    #[error("payload does not decode: {0}")]
    Malformed(String),
    #[error("{0} trailing bytes after the payload")]
    Trailing(usize),
    #[error("payload at an address that is not 8-byte aligned")]
    Misaligned,
    #[error("track {label:?}: {what}")]
    BadTrack { label: [u32; 2], what: String },
    #[error("label {0:?} appears twice")]
    DuplicateLabel([u32; 2]),
    #[error(
        "the sender kind is none this service takes (posteriors and consensus: a sensor (1) or a fusion node (2); measurements: a producer (3))"
    )]
    SenderKind,
    #[error("the message authentication code does not match (wrong key, or forged)")]
    Forged,
    #[error("sent {age_s:.1} s before this reader subscribed: a replayed message (of an earlier run?)")]
    Stale { age_s: f64 },
    #[error("scan time {0} is not finite")]
    BadScanTime(f64),
    #[error("report {index} is not finite: ({x}, {y})")]
    BadMeasurement { index: usize, x: f64, y: f64 },
}

/// Bytes at an 8-byte aligned address, for viewing a payload that did not
/// come from shared memory (a socket, a file, a test).
#[derive(Clone, Debug)]
pub struct AlignedBytes {
    words: Vec<u64>,
    len: usize,
}

impl AlignedBytes {
    /// `len` zero bytes.
    pub fn zeroed(len: usize) -> Self {
        Self {
            words: vec![0; len.div_ceil(8)],
            len,
        }
    }

    /// A copy of `bytes`.
    pub fn copy_from(bytes: &[u8]) -> Self {
        let mut out = Self::zeroed(bytes.len());
        out.as_mut_slice().copy_from_slice(bytes);
        out
    }

    pub fn as_slice(&self) -> &[u8] {
        &bytemuck::cast_slice(&self.words)[..self.len]
    }

    pub fn as_mut_slice(&mut self) -> &mut [u8] {
        &mut bytemuck::cast_slice_mut(&mut self.words)[..self.len]
    }

    fn as_uninit_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        let bytes = self.as_mut_slice();
        // SAFETY: initialised bytes are valid MaybeUninit<u8>, and the
        // writer only ever writes initialised bytes through it.
        unsafe { std::slice::from_raw_parts_mut(bytes.as_mut_ptr().cast(), bytes.len()) }
    }

    pub fn to_vec(&self) -> Vec<u8> {
        self.as_slice().to_vec()
    }
}

impl std::ops::Deref for AlignedBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.as_slice()
    }
}

/// The keyed BLAKE3 of a header (every field but the MAC itself, in a fixed
/// little-endian layout) and its payload.
pub fn mac(key: &AuthKey, h: &Header, payload: &[u8]) -> [u8; 32] {
    let mut hasher = blake3::Hasher::new_keyed(key);
    hasher.update(&h.version.to_le_bytes());
    hasher.update(&h.kind.map_or(0, |k| k as u32).to_le_bytes());
    for name in [&h.network, &h.sender] {
        hasher.update(&(name.as_bytes().len() as u64).to_le_bytes());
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

/// Checks the header against the received bytes: version, sender kind
/// (one of `kinds`), length bound, length, scan time, checksum.
fn check_header(header: &Header, bytes: &[u8], max_len: u64, kinds: &[SenderKind]) -> Result<(), DecodeError> {
    if header.version != FORMAT_VERSION {
        return Err(DecodeError::Version { found: header.version });
    }
    if !header.kind.is_some_and(|k| kinds.contains(&k)) {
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
    Ok(())
}

/// Checks a message and returns its payload in place: the header
/// (version, sender kind, length bound, length, scan time, checksum), then
/// the payload ([`check_payload`]). `bytes` must be 8-byte aligned, as
/// iceoryx2 samples of this crate's services are; use [`AlignedBytes`] for
/// others, or [`decode`], which copies if it must.
pub fn view<'a>(header: &Header, bytes: &'a [u8], max_len: u64) -> Result<PayloadView<'a>, DecodeError> {
    check_header(header, bytes, max_len, &[SenderKind::Sensor, SenderKind::Fusion])?;
    check_payload(bytes)
}

/// The length bound, then the MAC under `key` (compared in constant time),
/// so that a forged message costs at most one hash of a bounded payload.
fn authenticate(header: &Header, bytes: &[u8], max_len: u64, key: Option<&AuthKey>) -> Result<(), DecodeError> {
    let len = header.payload_len.max(bytes.len() as u64);
    if len > max_len {
        return Err(DecodeError::TooLong { len, max: max_len });
    }
    if let Some(key) = key
        && blake3::Hash::from_bytes(mac(key, header, bytes)) != blake3::Hash::from_bytes(header.mac)
    {
        return Err(DecodeError::Forged);
    }
    Ok(())
}

/// [`view`] on an authenticated network: the length bound first, then the
/// MAC (compared in constant time), so a forged message costs at most one
/// hash of a bounded payload, and no parsing.
pub fn view_authenticated<'a>(
    header: &Header,
    bytes: &'a [u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Result<PayloadView<'a>, DecodeError> {
    authenticate(header, bytes, max_len, key)?;
    view(header, bytes, max_len)
}

/// Checks a statistics message (a sensor's or fusion node's header, its MAC
/// when a key is given) and returns its record.
pub fn view_stats(
    header: &Header,
    bytes: &[u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Result<NodeStats, DecodeError> {
    authenticate(header, bytes, max_len, key)?;
    check_header(header, bytes, max_len, &[SenderKind::Sensor, SenderKind::Fusion])?;
    NodeStats::from_bytes(bytes)
}

/// [`view`] into an owned [`Payload`], from bytes at any address.
pub fn decode(header: &Header, bytes: &[u8], max_len: u64) -> Result<Payload, DecodeError> {
    decode_authenticated(header, bytes, max_len, None)
}

/// [`view_authenticated`] into an owned [`Payload`], from bytes at any
/// address.
pub fn decode_authenticated(
    header: &Header,
    bytes: &[u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Result<Payload, DecodeError> {
    if (bytes.as_ptr() as usize).is_multiple_of(8) {
        return view_authenticated(header, bytes, max_len, key).map(|v| v.to_payload());
    }
    let aligned = AlignedBytes::copy_from(bytes);
    view_authenticated(header, &aligned, max_len, key).map(|v| v.to_payload())
}
