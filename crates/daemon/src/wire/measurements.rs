//! The measurement message: one sensor's reports of one scan, as a driver
//! (or `labelfuse replay`) publishes them on the sensor's measurement
//! service for a sensor node with `source = "service"`.
//!
//! The header is the common one ([`Header`]), with sender kind
//! [`SenderKind::Producer`], the scan number and the scan time. The payload
//! is whole 8-byte words, read in place like the track payloads:
//!
//! | section | record | bytes |
//! |---|---|---|
//! | head | [`MeasurementHead`]: the count n and a zero word | 16 |
//! | reports | [`MeasurementRecord`] × n: x, y (m) | 16 n |
//!
//! A receiver refuses a message whose length is not exactly that of its
//! count, whose reserved word is not zero, or that holds a value that is not
//! finite, with a typed error, never a panic.

use std::mem::MaybeUninit;

use super::{AuthKey, DecodeError, EncodeError, Header, SenderKind, authenticate, check_header};

/// The head of a measurement payload.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct MeasurementHead {
    /// Reports that follow.
    pub count: u64,
    /// Zero; room for a later field without a new format version.
    pub reserved: u64,
}

/// One report of unknown origin: a position (m).
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct MeasurementRecord {
    pub x: f64,
    pub y: f64,
}

const HEAD: usize = std::mem::size_of::<MeasurementHead>();
const RECORD: usize = std::mem::size_of::<MeasurementRecord>();

/// Payload bytes of `n` reports (`usize::MAX` past any size bound).
pub fn measurements_len(n: usize) -> usize {
    n.checked_mul(RECORD)
        .and_then(|b| b.checked_add(HEAD))
        .unwrap_or(usize::MAX)
}

/// Writes the payload of `reports` into `buf` (exactly
/// [`measurements_len`] bytes) and returns its CRC-32.
pub fn encode_measurements(reports: &[[f64; 2]], buf: &mut [MaybeUninit<u8>]) -> Result<u32, EncodeError> {
    if buf.len() != measurements_len(reports.len()) {
        return Err(EncodeError::Size {
            len: buf.len(),
            needed: measurements_len(reports.len()),
        });
    }
    let head = MeasurementHead {
        count: reports.len() as u64,
        reserved: 0,
    };
    let mut at = 0;
    let mut put = |bytes: &[u8]| {
        for (dst, &b) in buf[at..at + bytes.len()].iter_mut().zip(bytes) {
            dst.write(b);
        }
        at += bytes.len();
    };
    put(bytemuck::bytes_of(&head));
    for &[x, y] in reports {
        put(bytemuck::bytes_of(&MeasurementRecord { x, y }));
    }
    // SAFETY: every byte of `buf` was written above (its length is checked).
    let bytes = unsafe { std::slice::from_raw_parts(buf.as_ptr().cast::<u8>(), buf.len()) };
    Ok(crc32fast::hash(bytes))
}

/// Checks a measurement payload in place and returns its reports.
pub fn check_measurements(bytes: &[u8]) -> Result<&[MeasurementRecord], DecodeError> {
    if !(bytes.as_ptr() as usize).is_multiple_of(8) {
        return Err(DecodeError::Misaligned);
    }
    let Some(head_bytes) = bytes.get(..HEAD) else {
        return Err(DecodeError::Malformed(format!(
            "{} bytes, less than the {HEAD}-byte head",
            bytes.len()
        )));
    };
    let head: MeasurementHead = bytemuck::pod_read_unaligned(head_bytes);
    if head.reserved != 0 {
        return Err(DecodeError::Malformed("the reserved word is not zero".into()));
    }
    let expected = usize::try_from(head.count).map_or(usize::MAX, measurements_len);
    if expected != bytes.len() {
        return Err(DecodeError::Malformed(format!(
            "{} reports need {expected} bytes, the payload has {}",
            head.count,
            bytes.len()
        )));
    }
    let reports: &[MeasurementRecord] = bytemuck::cast_slice(&bytes[HEAD..]);
    if let Some(i) = reports.iter().position(|r| !(r.x.is_finite() && r.y.is_finite())) {
        return Err(DecodeError::BadMeasurement {
            index: i,
            x: reports[i].x,
            y: reports[i].y,
        });
    }
    Ok(reports)
}

/// Checks a measurement message: a producer's header (version, kind, length
/// bound, length, scan time, checksum), its MAC when a key is given (after
/// the length bound, before anything is parsed), then the payload.
pub fn view_measurements<'a>(
    header: &Header,
    bytes: &'a [u8],
    max_len: u64,
    key: Option<&AuthKey>,
) -> Result<&'a [MeasurementRecord], DecodeError> {
    authenticate(header, bytes, max_len, key)?;
    check_header(header, bytes, max_len, &[SenderKind::Producer])?;
    check_measurements(bytes)
}
