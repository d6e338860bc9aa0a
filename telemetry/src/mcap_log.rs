//! The run's MCAP file, written as the run goes: chunks of [`CHUNK_BYTES`] (lz4), so a run
//! that is killed leaves a file a reader opens up to its last complete chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Uncompressed size of a chunk, bytes: a killed run loses at most this much of its log.
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// Why the MCAP log failed.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct McapError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub reason: String,
}

/// A schema: name, encoding (`jsonschema`, `protobuf`) and its bytes.
#[derive(Debug, Clone)]
pub struct SchemaDef {
    /// Schema name.
    pub name: String,
    /// Schema encoding.
    pub encoding: String,
    /// Schema data.
    pub data: Vec<u8>,
}

/// An MCAP file being written.
pub struct McapLog {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    sequence: BTreeMap<u16, u32>,
}

impl McapLog {
    /// Create (or replace) `path`.
    pub fn create(path: &Path) -> Result<McapLog, McapError> {
        let err = |reason: String| McapError {
            path: path.to_path_buf(),
            reason,
        };
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(format!("teleop {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        Ok(McapLog {
            path: path.to_path_buf(),
            writer,
            sequence: BTreeMap::new(),
        })
    }

    fn err(&self, e: mcap::McapError) -> McapError {
        McapError {
            path: self.path.clone(),
            reason: e.to_string(),
        }
    }

    /// Add a channel on `topic`; returns its id.
    pub fn channel(
        &mut self,
        topic: &str,
        schema: &SchemaDef,
        message_encoding: &str,
    ) -> Result<u16, McapError> {
        let schema_id = self
            .writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(|e| self.err(e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| self.err(e))?;
        Ok(id)
    }

    /// Write one message.
    pub fn write(
        &mut self,
        channel: u16,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), McapError> {
        let seq = self.sequence.entry(channel).or_insert(0);
        *seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.err(e))
    }

    /// A metadata record.
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), McapError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.into(),
                metadata: entries,
            })
            .map_err(|e| self.err(e))
    }

    /// An attachment.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), McapError> {
        self.writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.into(),
                media_type: media_type.into(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(|e| self.err(e))
    }

    /// Write the summary and the footer, and close the file.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        Ok(())
    }
}
