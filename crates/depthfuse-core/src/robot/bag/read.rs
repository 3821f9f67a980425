//! Reading a bag: its channels from the summary, the topics chosen for each role, and its
//! messages one by one, with the record size capped and the reader's panics caught.

use crate::error::{Error, Result};
use crate::robot::ros::{MsgType, RawMessage};
use std::io::{BufReader, Read, Seek};
use std::path::Path;

/// The largest record read (a chunk, or one message: an 8K rgb8 image is 100 MB): a corrupt
/// length beyond it is an error, not an allocation of that size (found by the fuzzer).
pub const RECORD_LIMIT: usize = 256 << 20;

/// A channel of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (`sensor_msgs/msg/Image`), empty without one.
    pub schema: String,
    /// The type, when depthfuse knows it and the encoding is CDR.
    pub kind: Option<MsgType>,
    /// Messages on it, from the summary's statistics.
    pub messages: Option<u64>,
}

/// The channels listed in a bag's summary section, or None when it has none (a bag cut short
/// while recording, or written without one).
///
/// # Errors
/// An unreadable file.
pub fn channels(path: &Path) -> Result<Option<Vec<ChannelInfo>>> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(read_summary(&mut file).map(|s| channel_infos(&s)))
}

/// The channels of a summary, sorted by topic.
pub(super) fn channel_infos(summary: &mcap::Summary) -> Vec<ChannelInfo> {
    let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
    let mut out: Vec<ChannelInfo> = summary
        .channels
        .values()
        .map(|c| ChannelInfo {
            topic: c.topic.clone(),
            schema: c.schema.as_ref().map_or(String::new(), |s| s.name.clone()),
            kind: kind_of(c),
            messages: counts.map(|n| n.get(&c.id).copied().unwrap_or(0)),
        })
        .collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic));
    out
}

/// The summary, or None for a bag without one or whose end is damaged (the file is left
/// anywhere: rewind it after).
pub(super) fn read_summary<R: Read + Seek>(file: &mut R) -> Option<mcap::Summary> {
    use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    let size = file.seek(std::io::SeekFrom::End(0)).ok()?;
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).ok()?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).ok()?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish()
}

/// A streaming reader of a bag's messages, its records capped at [`RECORD_LIMIT`].
pub(super) fn message_reader(
    file: std::fs::File,
) -> mcap::io::MessageReader<BufReader<std::fs::File>> {
    mcap::io::MessageReader::new_with_options(
        BufReader::with_capacity(1 << 20, file),
        mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(RECORD_LIMIT),
    )
}

pub(super) fn kind_of(c: &mcap::Channel) -> Option<MsgType> {
    if c.message_encoding != "cdr" {
        return None;
    }
    c.schema.as_ref().and_then(|s| MsgType::from_name(&s.name))
}

/// Topics asked for by name (None: found from the schemas).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TopicRequest {
    /// The camera (`sensor_msgs/msg/Image` or `CompressedImage`).
    pub image: Option<String>,
    /// The laser (`sensor_msgs/msg/LaserScan`).
    pub scan: Option<String>,
    /// The camera's calibration (`sensor_msgs/msg/CameraInfo`).
    pub camera_info: Option<String>,
}

/// The topics a bag is read from.
#[derive(Clone, Debug, PartialEq)]
pub struct Topics {
    /// The camera.
    pub image: String,
    /// The laser.
    pub scan: String,
    /// The camera's calibration.
    pub camera_info: String,
}

impl Topics {
    /// Chooses the topics among `channels` (a bag's, from [`channels`]).
    ///
    /// # Errors
    /// A named topic missing or of the wrong type, or no (or several) candidates for one role,
    /// each naming the bag, the topics and their types.
    pub fn choose(path: &Path, channels: &[ChannelInfo], request: &TopicRequest) -> Result<Topics> {
        let listing = || {
            channels
                .iter()
                .map(|c| format!("{} ({})", c.topic, c.schema))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let pick = |role: &str, asked: &Option<String>, kinds: &[MsgType], prefer: Option<&str>| {
            if let Some(topic) = asked {
                let Some(c) = channels.iter().find(|c| &c.topic == topic) else {
                    return Err(Error::format(
                        path,
                        format!("no topic {topic} (the bag has: {})", listing()),
                    ));
                };
                return match c.kind {
                    Some(k) if kinds.contains(&k) => Ok(c.topic.clone()),
                    _ => Err(Error::format(
                        path,
                        format!(
                            "topic {topic} carries {}, not {role} ({})",
                            if c.schema.is_empty() {
                                "no schema"
                            } else {
                                &c.schema
                            },
                            kinds
                                .iter()
                                .map(|k| k.name())
                                .collect::<Vec<_>>()
                                .join(" or ")
                        ),
                    )),
                };
            }
            for kind in kinds {
                let mut found: Vec<&ChannelInfo> =
                    channels.iter().filter(|c| c.kind == Some(*kind)).collect();
                // Beside a camera, a bag often holds depth images (an RGB-D camera's, or
                // depthfuse's own output): one colour topic among them is the camera.
                let colour: Vec<&ChannelInfo> = found
                    .iter()
                    .copied()
                    .filter(|c| !c.topic.contains("depth"))
                    .collect();
                if *kind == MsgType::Image && found.len() > 1 && colour.len() == 1 {
                    found = colour;
                }
                if let Some(p) = prefer
                    && let Some(c) = found.iter().find(|c| c.topic == p)
                {
                    return Ok(c.topic.clone());
                }
                match found[..] {
                    [] => continue,
                    [one] => return Ok(one.topic.clone()),
                    _ => {
                        return Err(Error::format(
                            path,
                            format!(
                                "several {} topics ({}): choose one with --{}-topic",
                                kind.name(),
                                found
                                    .iter()
                                    .map(|c| c.topic.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", "),
                                role.replace(' ', "-")
                            ),
                        ));
                    }
                }
            }
            Err(Error::format(
                path,
                format!(
                    "no {role} topic ({}) in the bag (it has: {})",
                    kinds
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(" or "),
                    listing()
                ),
            ))
        };
        let image = pick(
            "image",
            &request.image,
            &[MsgType::Image, MsgType::CompressedImage],
            None,
        )?;
        let scan = pick("scan", &request.scan, &[MsgType::LaserScan], None)?;
        let beside = camera_info_beside(&image);
        let camera_info = pick(
            "camera info",
            &request.camera_info,
            &[MsgType::CameraInfo],
            Some(&beside),
        )?;
        Ok(Topics {
            image,
            scan,
            camera_info,
        })
    }
}

/// `/ns/camera_info` for `/ns/image_raw` or `/ns/image_raw/compressed` (image_transport's
/// convention).
pub fn camera_info_beside(image: &str) -> String {
    let base = image.strip_suffix("/compressed").unwrap_or(image);
    match base.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    }
}

/// The next message of a bag, or why there is none. mcap 0.26 can panic on some corrupt
/// chunks (an integer underflow on a record longer than its uncompressed chunk, found by the
/// fuzzer): that is caught and reported as damage, never a crash.
pub(super) fn next_message<R: Read>(
    reader: &mut mcap::io::MessageReader<R>,
) -> Option<std::result::Result<mcap::Message<'static>, String>> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.next())) {
        Ok(m) => m.map(|r| r.map_err(|e| e.to_string())),
        Err(_) => Some(Err("the MCAP reader failed on a malformed record".into())),
    }
}

/// Every message on `topic` of a bag (of a type depthfuse knows), in file order: for checks
/// and pictures of a bag `complete --bag` wrote.
///
/// # Errors
/// An unreadable or damaged bag, or a topic of a type depthfuse does not know.
pub fn read_topic(path: &Path, topic: &str) -> Result<Vec<RawMessage>> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = message_reader(file);
    let mut out = Vec::new();
    while let Some(m) = next_message(&mut reader) {
        let m = m.map_err(|e| Error::format(path, e))?;
        if m.channel.topic != topic {
            continue;
        }
        let kind = kind_of(&m.channel).ok_or_else(|| {
            Error::format(
                path,
                format!("topic {topic}: a message type depthfuse does not read"),
            )
        })?;
        out.push(RawMessage {
            topic: topic.to_string(),
            kind,
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_camera_info_beside_an_image_topic() {
        assert_eq!(camera_info_beside("/cam/image_raw"), "/cam/camera_info");
        assert_eq!(
            camera_info_beside("/cam/image_raw/compressed"),
            "/cam/camera_info"
        );
        assert_eq!(camera_info_beside("image"), "camera_info");
    }
}
