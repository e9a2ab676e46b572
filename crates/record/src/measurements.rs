//! The measurements a recording holds, as a measurement recording
//! (docs/formats.md, the CSV `export` writes and `track` reads): what
//! `track --mcap` runs the methods on. Only fed sensors' measurements
//! cross the network (`source = "service"`); a sensor that simulates or
//! reads its own has none in a recording. No I/O here.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use labelfuse::models::MeasurementKind;
use labelfuse_daemon::wire;

use crate::mcap_file::Recording;
use crate::message::{self, Kind};

/// What was taken from a recording's measurement channels.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Taken {
    /// Sensors with a measurement channel, in id order.
    pub sensors: Vec<u32>,
    /// Scans taken, over every sensor.
    pub scans: u64,
    /// Messages a receiver would refuse (left out, as a sensor node does).
    pub refused: u64,
    /// A sensor's scan a second time (a repeated or duplicated producer):
    /// the first is kept, as a sensor node keeps it.
    pub repeated: u64,
}

/// Why a recording has no measurements to track.
#[derive(Debug, thiserror::Error)]
pub enum MeasurementsError {
    #[error(
        "holds no measurements: only sensors fed over their measurement service (source = \"service\") \
         send them over the network; a sensor that simulates or reads its own file keeps them to itself \
         (its posteriors are in the recording: view --replay draws them, replay --mcap sends them)"
    )]
    None,
    #[error("message {index} on {topic}: {cause}")]
    Message {
        index: usize,
        topic: String,
        #[source]
        cause: message::ParseError,
    },
}

#[derive(serde::Deserialize)]
struct Verdict {
    refused: Option<String>,
}

/// The sensor a measurement topic is for (`/labelfuse/<net>/sensor/<id>/measurements`).
fn sensor_of(topic: &str) -> Option<u32> {
    let rest = topic.strip_suffix("/measurements")?;
    let (before, id) = rest.rsplit_once('/')?;
    before.ends_with("/sensor").then(|| id.parse().ok())?
}

/// Every measurement of `rec` as a recording's CSV rows: a row per report,
/// with its scan, its sensor, the scan time the producer gave and the
/// report in the columns of its sensor's kind (`kind_of`). Rows are in the
/// order they were recorded, which is each sensor's scan order.
pub fn measurements_csv(
    rec: &Recording,
    kind_of: &dyn Fn(u32) -> MeasurementKind,
) -> Result<(String, Taken), MeasurementsError> {
    let schema = Kind::Measurements.schema().0;
    let mut taken = Taken::default();
    let mut seen: BTreeMap<u32, std::collections::BTreeSet<u32>> = BTreeMap::new();
    let mut rows = String::new();
    for (index, m) in rec.messages.iter().enumerate() {
        let Some(sensor) = (m.schema == schema).then(|| sensor_of(&m.topic)).flatten() else {
            continue;
        };
        let bad = |cause| MeasurementsError::Message {
            index,
            topic: m.topic.clone(),
            cause,
        };
        let parsed = message::parse(&m.data).map_err(bad)?;
        let header = parsed.codec_header();
        let scans = seen.entry(sensor).or_default();
        // The recorder made a receiver's checks (the MAC among them) and
        // says so in `refused`.
        let verdict: Verdict = serde_json::from_slice(&m.data).map_err(|e| bad(e.into()))?;
        let aligned = wire::AlignedBytes::copy_from(&parsed.payload);
        let (None, Ok(reports)) = (verdict.refused, wire::check_measurements(&aligned)) else {
            taken.refused += 1;
            continue;
        };
        if !scans.insert(header.scan) {
            taken.repeated += 1;
            continue;
        }
        taken.scans += 1;
        let range_bearing = kind_of(sensor) == MeasurementKind::RangeBearing;
        for r in reports {
            let (scan, t) = (header.scan, header.scan_time);
            // `{}` prints the shortest text that reads back as the same f64.
            let _ = if range_bearing {
                writeln!(rows, "{scan},{sensor},measurement,,,,{t},{},{}", r.x, r.y)
            } else {
                writeln!(rows, "{scan},{sensor},measurement,,{},{},{t},,", r.x, r.y)
            };
        }
    }
    if seen.is_empty() {
        return Err(MeasurementsError::None);
    }
    taken.sensors = seen.into_keys().collect();
    Ok((format!("scan,sensor,kind,id,x,y,time,range,bearing\n{rows}"), taken))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap_file::RecordedMessage;
    use crate::message::to_json;
    use labelfuse_daemon::transport::MessageHeader;
    use labelfuse_daemon::wire::{Name, SenderKind, encode_measurements, measurements_len};
    use std::mem::MaybeUninit;

    /// `max_len` below the payload's length: a message the recorder refused.
    fn recorded_with(sensor: u32, scan: u32, reports: &[[f64; 2]], max_len: u64) -> RecordedMessage {
        let mut buf = vec![MaybeUninit::uninit(); measurements_len(reports.len())];
        let checksum = encode_measurements(reports, &mut buf).unwrap();
        let payload: Vec<u8> = buf.into_iter().map(|b| unsafe { b.assume_init() }).collect();
        let header = MessageHeader {
            version: wire::FORMAT_VERSION,
            kind: SenderKind::Producer as u32,
            network: Name::from("n").to_bytes(),
            sender: Name::from("p").to_bytes(),
            scan,
            checksum,
            scan_time: 0.5 + f64::from(scan),
            payload_len: payload.len() as u64,
            sent_ns: 1,
            nonce: 1,
            sequence: u64::from(scan),
            mac: [0; 32],
        };
        let service = format!("labelfuse/n/sensor/{sensor}/measurements");
        RecordedMessage {
            topic: format!("/{service}"),
            schema: Kind::Measurements.schema().0.to_string(),
            log_time: 0,
            publish_time: 0,
            data: to_json(Kind::Measurements, &service, &header, &payload, max_len, None).json,
        }
    }

    fn recorded(sensor: u32, scan: u32, reports: &[[f64; 2]]) -> RecordedMessage {
        recorded_with(sensor, scan, reports, 1 << 20)
    }

    #[test]
    fn every_report_becomes_a_row_in_its_sensors_columns_and_a_repeat_is_left_out() {
        let third = 0.1 + 0.2; // not a short decimal: must read back exactly
        let rec = Recording {
            messages: vec![
                recorded(1, 0, &[[1.0, -2.5], [third, 4.0]]),
                recorded(2, 0, &[[250.0, 0.75]]),
                recorded(1, 1, &[]),
                recorded(1, 0, &[[9.0, 9.0]]),
                recorded_with(2, 1, &[[9.0, 9.0]], 8),
            ],
            ..Recording::default()
        };
        let kind = |id| {
            if id == 2 {
                MeasurementKind::RangeBearing
            } else {
                MeasurementKind::Position
            }
        };
        let (csv, taken) = measurements_csv(&rec, &kind).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines,
            [
                "scan,sensor,kind,id,x,y,time,range,bearing",
                "0,1,measurement,,1,-2.5,0.5,,",
                &format!("0,1,measurement,,{third},4,0.5,,"),
                "0,2,measurement,,,,0.5,250,0.75",
            ]
        );
        assert_eq!(lines[2].split(',').nth(4).unwrap().parse::<f64>().unwrap(), third);
        assert_eq!(
            taken,
            Taken {
                sensors: vec![1, 2],
                scans: 3,
                refused: 1,
                repeated: 1
            }
        );
    }

    #[test]
    fn a_recording_without_fed_sensors_says_why_it_has_nothing_to_track() {
        let err = measurements_csv(&Recording::default(), &|_| MeasurementKind::Position).unwrap_err();
        assert!(err.to_string().contains("source = \"service\""), "{err}");
        assert_eq!(sensor_of("/labelfuse/n/sensor/12/measurements"), Some(12));
        assert_eq!(sensor_of("/labelfuse/n/sensor/12/posterior"), None);
        assert_eq!(sensor_of("/labelfuse/n/fusion/12/measurements"), None);
    }
}
