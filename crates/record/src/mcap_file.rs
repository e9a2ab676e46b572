//! The recording as a file: MCAP, chunked and zstd-compressed, with one
//! channel per topic (`/` + the iceoryx2 service name, or a fusion node's
//! `…/scene`), each with its JSON Schema, and the network file attached.
//!
//! The `mcap` crate rather than the `foxglove` SDK: a recorder needs only
//! to write a file with our own channels and schemas, and read it back;
//! the SDK would bring its own logging context, its WebSocket server and
//! a tokio runtime into every command that touches a recording.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The profile in the file's header.
pub const PROFILE: &str = "labelfuse";
/// Chunks of about this many uncompressed bytes.
const CHUNK_BYTES: u64 = 4 << 20;
/// The attachment that holds the network file's text.
pub const NETWORK_ATTACHMENT: &str = "network.toml";

/// A failure reading or writing a recording, with its file.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{}: {cause}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error("{}: {cause}", file.display())]
    Mcap {
        file: PathBuf,
        #[source]
        cause: mcap::McapError,
    },
    #[error("{}: message {index} on {topic}: {cause}", file.display())]
    Message {
        file: PathBuf,
        index: usize,
        topic: String,
        #[source]
        cause: crate::message::ParseError,
    },
}

/// Writes a recording.
pub struct RecordingWriter {
    file: PathBuf,
    out: mcap::Writer<BufWriter<File>>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

impl RecordingWriter {
    /// Creates `file`, with `metadata` (network, domain, …) in a metadata
    /// record named `labelfuse` and `network_toml` attached.
    pub fn create(
        file: &Path,
        metadata: BTreeMap<String, String>,
        network_toml: &[u8],
    ) -> Result<Self, RecordingError> {
        let io = |cause| RecordingError::Io {
            file: file.to_path_buf(),
            cause,
        };
        let out = BufWriter::new(File::create(file).map_err(io)?);
        let mut out = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("labelfuse ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .create(out)
            .map_err(|cause| RecordingError::Mcap {
                file: file.to_path_buf(),
                cause,
            })?;
        let w = |r: mcap::McapResult<()>| {
            r.map_err(|cause| RecordingError::Mcap {
                file: file.to_path_buf(),
                cause,
            })
        };
        w(out.write_metadata(&mcap::records::Metadata {
            name: PROFILE.into(),
            metadata,
        }))?;
        w(out.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: NETWORK_ATTACHMENT.into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(network_toml),
        }))?;
        Ok(Self {
            file: file.to_path_buf(),
            out,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    fn mcap_err(&self, cause: mcap::McapError) -> RecordingError {
        RecordingError::Mcap {
            file: self.file.clone(),
            cause,
        }
    }

    /// The channel of `topic` with the JSON schema `(name, text)`, added
    /// the first time.
    pub fn channel(&mut self, topic: &str, schema: (&'static str, &'static str)) -> Result<u16, RecordingError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = match self.schemas.get(schema.0) {
            Some(&id) => id,
            None => {
                let id = self
                    .out
                    .add_schema(schema.0, "jsonschema", schema.1.as_bytes())
                    .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(schema.0, id);
                id
            }
        };
        let id = self
            .out
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| self.mcap_err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes one message: `log_time` when it was read, `publish_time`
    /// when it was sent (ns since the Unix epoch).
    pub fn write(&mut self, channel: u16, log_time: u64, publish_time: u64, data: &[u8]) -> Result<(), RecordingError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.out
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.out.finish().map_err(|e| self.mcap_err(e))?;
        Ok(())
    }
}

/// A message of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedMessage {
    pub topic: String,
    /// Its channel's schema name (`labelfuse.Tracks`, `foxglove.SceneUpdate`, …).
    pub schema: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// A recording read back: its metadata, the network file it was made
/// with, and its messages in the order they were written.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    pub metadata: BTreeMap<String, String>,
    pub network_toml: Option<String>,
    pub messages: Vec<RecordedMessage>,
}

/// Reads a whole recording.
pub fn read(file: &Path) -> Result<Recording, RecordingError> {
    let bytes = std::fs::read(file).map_err(|cause| RecordingError::Io {
        file: file.to_path_buf(),
        cause,
    })?;
    let mcap_err = |cause| RecordingError::Mcap {
        file: file.to_path_buf(),
        cause,
    };
    let mut rec = Recording::default();
    for m in mcap::MessageStream::new(&bytes).map_err(mcap_err)? {
        let m = m.map_err(mcap_err)?;
        rec.messages.push(RecordedMessage {
            topic: m.channel.topic.clone(),
            schema: m.channel.schema.as_ref().map_or_else(String::new, |s| s.name.clone()),
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        });
    }
    if let Some(summary) = mcap::Summary::read(&bytes).map_err(mcap_err)? {
        for index in summary.metadata_indexes.iter().filter(|i| i.name == PROFILE) {
            let meta = mcap::read::metadata(&bytes, index).map_err(mcap_err)?;
            rec.metadata.extend(meta.metadata);
        }
        for index in summary
            .attachment_indexes
            .iter()
            .filter(|i| i.name == NETWORK_ATTACHMENT)
        {
            let a = mcap::read::attachment(&bytes, index).map_err(mcap_err)?;
            rec.network_toml = Some(String::from_utf8_lossy(&a.data).into_owned());
        }
    }
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_reads_back_with_its_channels_schemas_metadata_and_attachment() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.mcap");
        let meta = BTreeMap::from([("network".to_string(), "n".to_string())]);
        let mut w = RecordingWriter::create(&file, meta.clone(), b"name = \"n\"\n").unwrap();
        let a = w.channel("/a", ("labelfuse.Tracks", "{}")).unwrap();
        let b = w.channel("/b", ("labelfuse.NodeStats", "{}")).unwrap();
        assert_eq!(w.channel("/a", ("labelfuse.Tracks", "{}")).unwrap(), a);
        // More than a chunk, so that several compressed chunks are read.
        let big = vec![b'x'; 3 << 20];
        w.write(a, 10, 5, b"{\"first\":1}").unwrap();
        w.write(b, 11, 6, &big).unwrap();
        w.write(a, 12, 7, b"{}").unwrap();
        w.finish().unwrap();
        let rec = read(&file).unwrap();
        assert_eq!(rec.metadata, meta);
        assert_eq!(rec.network_toml.as_deref(), Some("name = \"n\"\n"));
        let got: Vec<(&str, &str, u64, u64, usize)> = rec
            .messages
            .iter()
            .map(|m| {
                (
                    m.topic.as_str(),
                    m.schema.as_str(),
                    m.log_time,
                    m.publish_time,
                    m.data.len(),
                )
            })
            .collect();
        assert_eq!(
            got,
            vec![
                ("/a", "labelfuse.Tracks", 10, 5, 11),
                ("/b", "labelfuse.NodeStats", 11, 6, big.len()),
                ("/a", "labelfuse.Tracks", 12, 7, 2),
            ]
        );
        assert!(std::fs::metadata(&file).unwrap().len() < 1 << 20, "compressed");
    }

    #[test]
    fn a_file_that_is_not_mcap_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("bad.mcap");
        std::fs::write(&file, b"not an mcap file at all").unwrap();
        let e = read(&file).unwrap_err().to_string();
        assert!(e.contains("bad.mcap"), "{e}");
        let e = read(&dir.path().join("missing.mcap")).unwrap_err().to_string();
        assert!(e.contains("missing.mcap"), "{e}");
    }
}
