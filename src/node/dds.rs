//! The node's DDS side, over `rustdds` (pure Rust, no ROS installation): the participant in the
//! domain and discovery range that ROS 2's environment variables name, readers and writers of
//! ROS 2 topics (`rt/...`, type names `pkg::msg::dds_::Type_`) and QoS profiles as ROS 2 uses
//! them.
//!
//! Messages travel as raw CDR: the readers hand over the serialised bytes and the writers send
//! bytes, so the node decodes and encodes with the same codec as bags
//! (`depthfuse_core::robot::ros`), and there is one decoder to trust, not two.

use crate::error::{Error, Result};
use depthfuse_core::robot::ros::MsgType;
use rustdds::no_key::{
    DataReader, DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use std::net::{IpAddr, Ipv4Addr};

/// A serialised message with its 4-byte CDR encapsulation header, as bags store them.
#[derive(Clone, Debug)]
pub struct Cdr(pub Vec<u8>);

/// The encapsulation header of little-endian plain CDR (XCDR1), what ROS 2 sends.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// The raw-bytes adapter for readers and writers of [`Cdr`].
pub struct RawCdr;

/// Its decoder: puts the encapsulation header back in front of the payload.
#[derive(Clone, Copy)]
pub struct RawDecoder;

impl DeserializerAdapter<Cdr> for RawCdr {
    type Error = std::convert::Infallible;
    type Decoded = Cdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }

    fn transform_decoded(decoded: Cdr) -> Cdr {
        decoded
    }
}

impl DefaultDecoder<Cdr> for RawCdr {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, Cdr> for RawDecoder {
    type Error = std::convert::Infallible;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> std::result::Result<Cdr, Self::Error> {
        // A big-endian payload keeps its header, so the codec refuses it by name.
        let header = if encoding == RepresentationIdentifier::CDR_BE {
            CDR_BE_HEADER
        } else {
            CDR_LE_HEADER
        };
        let mut bytes = Vec::with_capacity(input_bytes.len() + 4);
        bytes.extend_from_slice(&header);
        bytes.extend_from_slice(input_bytes);
        Ok(Cdr(bytes))
    }
}

impl SerializerAdapter<Cdr> for RawCdr {
    type Error = std::convert::Infallible;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &Cdr) -> std::result::Result<rustdds::bytes::Bytes, Self::Error> {
        // The codec's output starts with the header, which DDS carries separately.
        Ok(rustdds::bytes::Bytes::copy_from_slice(
            value.0.get(4..).unwrap_or_default(),
        ))
    }
}

/// A reader of raw messages.
pub type Reader = DataReader<Cdr, RawCdr>;
/// A writer of raw messages.
pub type Writer = DataWriter<Cdr, RawCdr>;

/// How far discovery reaches, from `ROS_AUTOMATIC_DISCOVERY_RANGE` (ROS 2 Iron and later) or
/// the older `ROS_LOCALHOST_ONLY`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Every host on the network (ROS 2's default, `SUBNET`).
    Subnet,
    /// This host only: discovery and traffic on the loopback interface.
    Localhost,
}

/// The domain and discovery range that ROS 2's environment asks for.
///
/// # Errors
/// A `ROS_DOMAIN_ID` that is not a number in 0-232, or a discovery range depthfuse does not
/// support (`OFF`: no discovery at all).
pub fn ros_environment(get: impl Fn(&str) -> Option<String>) -> Result<(u16, DiscoveryRange)> {
    let domain = match get("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
        None => 0,
        Some(v) => match v.trim().parse::<u16>() {
            Ok(d) if d <= 232 => d,
            _ => {
                return Err(Error::Invalid(format!(
                    "ROS_DOMAIN_ID={v}: must be a number from 0 to 232"
                )));
            }
        },
    };
    let range = match get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .map(|v| v.trim().to_ascii_uppercase())
        .filter(|v| !v.is_empty())
        .as_deref()
    {
        Some("LOCALHOST") => DiscoveryRange::Localhost,
        Some("SUBNET" | "SYSTEM_DEFAULT") => DiscoveryRange::Subnet,
        Some("OFF") => {
            return Err(Error::Invalid(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: the node would find no one; use LOCALHOST to stay on this host".into(),
            ));
        }
        Some(other) => {
            return Err(Error::Invalid(format!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE={other}: expected SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT"
            )));
        }
        // Before Iron: ROS_LOCALHOST_ONLY=1.
        None if get("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1") => {
            DiscoveryRange::Localhost
        }
        None => DiscoveryRange::Subnet,
    };
    Ok((domain, range))
}

/// Joins `domain`; with [`DiscoveryRange::Localhost`], only over the loopback interface.
///
/// # Errors
/// DDS could not open its sockets.
pub fn participant(domain: u16, range: DiscoveryRange) -> Result<DomainParticipant> {
    let mut builder = DomainParticipantBuilder::new(domain);
    if range == DiscoveryRange::Localhost {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    builder
        .build()
        .map_err(|e| Error::Invalid(format!("DDS domain {domain}: cannot join: {e}")))
}

/// A QoS profile: reliable (blocking a write at most `reliable_ms`) or best effort, keep the
/// last `depth`, volatile or transient local.
fn qos(reliable_ms: Option<u64>, depth: i32, transient_local: bool) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(match reliable_ms {
            Some(ms) => Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(ms as i64),
            },
            None => Reliability::BestEffort,
        })
        .history(History::KeepLast { depth })
        .durability(if transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        })
        .build()
}

/// ROS 2's sensor-data profile: best effort, keep the last 5, volatile.
pub fn sensor_qos() -> QosPolicies {
    qos(None, 5, false)
}

/// `/tf_static`: reliable and transient local, so a late joiner gets the transforms sent
/// before it started.
pub fn tf_static_qos() -> QosPolicies {
    qos(Some(100), 100, true)
}

/// The node's outputs: reliable (so RViz's and Foxglove's default reliable subscribers match,
/// as do best-effort ones), keep the last 2, volatile.
pub fn output_qos() -> QosPolicies {
    qos(Some(20), 2, false)
}

/// The DDS type name of a ROS 2 message (`sensor_msgs::msg::dds_::Image_`).
pub fn dds_type_name(kind: MsgType) -> String {
    let name = kind.name(); // sensor_msgs/msg/Image
    let mut parts = name.split('/');
    let (pkg, _, ty) = (
        parts.next().unwrap_or(""),
        parts.next(),
        parts.next().unwrap_or(""),
    );
    format!("{pkg}::msg::dds_::{ty}_")
}

/// The DDS topic of a ROS 2 topic: `rt` before the absolute name (`/scan` is `rt/scan`).
///
/// # Errors
/// A name that is not an absolute ROS topic name.
pub fn dds_topic_name(ros_topic: &str) -> Result<String> {
    let ok = ros_topic.starts_with('/')
        && ros_topic.len() > 1
        && !ros_topic.ends_with('/')
        && !ros_topic.contains("//")
        && ros_topic
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
    if !ok {
        return Err(Error::Invalid(format!(
            "topic `{ros_topic}`: a ROS topic name is absolute (/camera/image_raw) and made of letters, digits, _ and /"
        )));
    }
    Ok(format!("rt{ros_topic}"))
}

/// ROS 2's graph topic: each participant says which nodes it holds and their readers and
/// writers, so that `ros2 node list` and `ros2 node info` see them.
const DISCOVERY_TOPIC: &str = "ros_discovery_info";
const DISCOVERY_TYPE: &str = "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_";

/// `rmw_dds_common/msg/ParticipantEntitiesInfo` (ROS 2 Iron and later: 16-byte GIDs) for one
/// node of the participant `participant`, CDR with its encapsulation header.
pub fn participant_entities_info(
    participant: rustdds::GUID,
    namespace: &str,
    name: &str,
    readers: &[rustdds::GUID],
    writers: &[rustdds::GUID],
) -> Vec<u8> {
    let mut w = depthfuse_core::robot::ros::CdrWriter::new();
    // A Gid is `uint8[16] data`: the GUID's bytes.
    let gid = |w: &mut depthfuse_core::robot::ros::CdrWriter, g: rustdds::GUID| {
        g.to_bytes().iter().for_each(|b| w.u8(*b));
    };
    gid(&mut w, participant);
    w.u32(1);
    w.string(namespace);
    w.string(name);
    for entities in [readers, writers] {
        w.u32(entities.len() as u32);
        entities.iter().for_each(|g| gid(&mut w, *g));
    }
    w.finish()
}

/// Announces the node `namespace/name` with its readers and writers on `ros_discovery_info`
/// (reliable, transient local: a tool started later still hears it). Keep the writer while the
/// node runs.
///
/// # Errors
/// DDS refused the writer or the message.
pub fn announce(
    dp: &DomainParticipant,
    namespace: &str,
    name: &str,
    readers: &[rustdds::GUID],
    writers: &[rustdds::GUID],
) -> Result<Writer> {
    // As ROS 2 publishes it: reliable, transient local, the last one kept.
    let qos = qos(Some(100), 1, true);
    let bad = |e: String| Error::Invalid(format!("{DISCOVERY_TOPIC}: {e}"));
    let topic = dp
        .create_topic(
            DISCOVERY_TOPIC.into(),
            DISCOVERY_TYPE.into(),
            &qos,
            TopicKind::NoKey,
        )
        .map_err(|e| bad(e.to_string()))?;
    let writer = dp
        .create_publisher(&qos)
        .and_then(|p| p.create_datawriter_no_key::<Cdr, RawCdr>(&topic, Some(qos.clone())))
        .map_err(|e| bad(e.to_string()))?;
    let info = participant_entities_info(
        rustdds::RTPSEntity::guid(dp),
        namespace,
        name,
        readers,
        writers,
    );
    writer
        .write(Cdr(info), None)
        .map_err(|e| bad(e.to_string()))?;
    Ok(writer)
}

/// The DDS topic of `ros_topic` carrying `kind`.
fn topic(
    dp: &DomainParticipant,
    ros_topic: &str,
    kind: MsgType,
    qos: &QosPolicies,
) -> Result<rustdds::Topic> {
    dp.create_topic(
        dds_topic_name(ros_topic)?,
        dds_type_name(kind),
        qos,
        TopicKind::NoKey,
    )
    .map_err(|e| Error::Invalid(format!("topic {ros_topic}: {e}")))
}

/// A reader of `ros_topic`.
///
/// # Errors
/// A bad topic name, or DDS refused the reader.
pub fn reader(
    dp: &DomainParticipant,
    ros_topic: &str,
    kind: MsgType,
    qos: &QosPolicies,
) -> Result<Reader> {
    let topic = topic(dp, ros_topic, kind, qos)?;
    dp.create_subscriber(qos)
        .and_then(|s| s.create_datareader_no_key::<Cdr, RawCdr>(&topic, Some(qos.clone())))
        .map_err(|e| Error::Invalid(format!("reader of {ros_topic}: {e}")))
}

/// A writer of `ros_topic`.
///
/// # Errors
/// A bad topic name, or DDS refused the writer.
pub fn writer(
    dp: &DomainParticipant,
    ros_topic: &str,
    kind: MsgType,
    qos: &QosPolicies,
) -> Result<Writer> {
    let topic = topic(dp, ros_topic, kind, qos)?;
    dp.create_publisher(qos)
        .and_then(|p| p.create_datawriter_no_key::<Cdr, RawCdr>(&topic, Some(qos.clone())))
        .map_err(|e| Error::Invalid(format!("writer of {ros_topic}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| map.get(k).cloned()
    }

    #[test]
    fn the_ros_environment_picks_domain_and_range() {
        assert_eq!(
            ros_environment(env(&[])).unwrap(),
            (0, DiscoveryRange::Subnet)
        );
        assert_eq!(
            ros_environment(env(&[("ROS_DOMAIN_ID", "42")])).unwrap(),
            (42, DiscoveryRange::Subnet)
        );
        assert_eq!(
            ros_environment(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]))
                .unwrap()
                .1,
            DiscoveryRange::Localhost
        );
        assert_eq!(
            ros_environment(env(&[("ROS_LOCALHOST_ONLY", "1")]))
                .unwrap()
                .1,
            DiscoveryRange::Localhost
        );
        // The newer variable wins over the older one.
        assert_eq!(
            ros_environment(env(&[
                ("ROS_LOCALHOST_ONLY", "1"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
            ]))
            .unwrap()
            .1,
            DiscoveryRange::Subnet
        );
        for bad in [
            ("ROS_DOMAIN_ID", "233"),
            ("ROS_DOMAIN_ID", "x"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
        ] {
            let e = ros_environment(env(&[bad])).unwrap_err().to_string();
            assert!(e.contains(bad.0), "{e}");
        }
    }

    #[test]
    fn ros_names_map_to_dds_names() {
        assert_eq!(
            dds_type_name(MsgType::Image),
            "sensor_msgs::msg::dds_::Image_"
        );
        assert_eq!(
            dds_type_name(MsgType::TfMessage),
            "tf2_msgs::msg::dds_::TFMessage_"
        );
        assert_eq!(
            dds_topic_name("/camera/image_raw").unwrap(),
            "rt/camera/image_raw"
        );
        for bad in ["scan", "/", "/a//b", "/a b", "/depth/"] {
            assert!(dds_topic_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_node_announcement_is_rmw_dds_commons_layout() {
        let g = |n: u8| rustdds::GUID::from_bytes([n; 16]);
        let info = participant_entities_info(g(1), "/", "depthfuse", &[g(2)], &[g(3), g(4)]);
        let mut want = vec![0u8, 1, 0, 0];
        want.extend([1u8; 16]); // the participant's gid
        want.extend(1u32.to_le_bytes()); // one node
        want.extend(2u32.to_le_bytes()); // "/" with its NUL
        want.extend(b"/\0\0\0"); // padded to 4
        want.extend(10u32.to_le_bytes());
        want.extend(b"depthfuse\0\0\0"); // padded to 4
        want.extend(1u32.to_le_bytes());
        want.extend([2u8; 16]);
        want.extend(2u32.to_le_bytes());
        want.extend([3u8; 16]);
        want.extend([4u8; 16]);
        assert_eq!(info, want);
    }

    #[test]
    fn the_raw_adapter_keeps_the_bytes_and_their_header() {
        let payload = [1u8, 2, 3, 4, 5];
        let Ok(Cdr(le)) = RawDecoder.decode_bytes(&payload, RepresentationIdentifier::CDR_LE);
        assert_eq!(le, [0, 1, 0, 0, 1, 2, 3, 4, 5]);
        let Ok(Cdr(be)) = RawDecoder.decode_bytes(&payload, RepresentationIdentifier::CDR_BE);
        assert_eq!(&be[..4], &[0, 0, 0, 0]);
        let Ok(out) = <RawCdr as SerializerAdapter<Cdr>>::to_bytes(&Cdr(le));
        assert_eq!(&out[..], &payload);
    }
}
