//! Writing a bag: ROS 2 messages in CDR with their schemas, renamed into place when finished.

use crate::error::{Error, Result};
use crate::robot::ros::MsgType;
use crate::robot::ros::RawMessage;
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Writes a bag: ROS 2 messages in CDR with their `ros2msg` schemas, into a temporary file
/// renamed into place by [`BagWriter::finish`] (an interrupted run leaves no half bag).
pub struct BagWriter {
    path: PathBuf,
    tmp: PathBuf,
    /// Some until [`BagWriter::finish`].
    writer: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
    finished: bool,
}

impl BagWriter {
    /// Starts a bag at `path` (zstd-compressed chunks, the `ros2` profile).
    ///
    /// # Errors
    /// A file that cannot be created.
    pub fn create(path: &Path) -> Result<BagWriter> {
        BagWriter::with_compression(path, true)
    }

    /// [`BagWriter::create`], with zstd chunks or uncompressed ones.
    ///
    /// # Errors
    /// A file that cannot be created.
    pub fn with_compression(path: &Path, zstd: bool) -> Result<BagWriter> {
        let tmp = crate::image::temp_sibling(path)?;
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let writer = mcap::WriteOptions::new()
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("depthfuse ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| Error::format(path, e.to_string()))?;
        Ok(BagWriter {
            path: path.to_path_buf(),
            tmp,
            writer: Some(writer),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            finished: false,
        })
    }

    /// Writes one message on `topic` (its channel created at first use).
    ///
    /// # Errors
    /// A failed write.
    pub fn write(&mut self, topic: &str, kind: MsgType, log_time: u64, data: &[u8]) -> Result<()> {
        let writer = self.writer.as_mut().expect("open until finished");
        let channel = match self.channels.get(topic) {
            Some(c) => *c,
            None => {
                let schema = match self.schemas.get(kind.name()) {
                    Some(s) => *s,
                    None => {
                        let s = writer
                            .add_schema(kind.name(), "ros2msg", kind.definition().as_bytes())
                            .map_err(|e| Error::format(&self.path, e.to_string()))?;
                        self.schemas.insert(kind.name(), s);
                        s
                    }
                };
                let c = writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(|e| Error::format(&self.path, e.to_string()))?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: 0,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|e| Error::format(&self.path, e.to_string()))
    }

    /// A message copied from another bag.
    ///
    /// # Errors
    /// A failed write.
    pub fn copy(&mut self, m: &RawMessage) -> Result<()> {
        self.write(&m.topic, m.kind, m.log_time, &m.data)
    }

    /// Ends the bag (summary and footer) and moves it into place.
    ///
    /// # Errors
    /// A failed write or rename.
    pub fn finish(mut self) -> Result<()> {
        let mut writer = self.writer.take().expect("open until finished");
        writer
            .finish()
            .map_err(|e| Error::format(&self.path, e.to_string()))?;
        writer
            .into_inner()
            .into_inner()
            .map_err(|e| Error::format(&self.path, e.to_string()))?
            .sync_all()
            .map_err(|e| Error::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        self.finished = true;
        Ok(())
    }
}

impl Drop for BagWriter {
    /// A bag never finished (an error, or nothing to write) leaves no temporary file behind.
    fn drop(&mut self) {
        if !self.finished {
            drop(self.writer.take());
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
