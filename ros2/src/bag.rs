//! Robot bags: rosbag2 MCAP files (ROS 2 since Iron records in MCAP) of tracker messages, read
//! as frames (for `tpose-train --format rosbag2` and the offline bridge), and a predictions bag:
//! the input topic's messages copied, and beside them the bridge's three outputs for each, at
//! the input's log time, so that a recorded run replays in RViz or Foxglove with predictions.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::answer::Outputs;
use crate::msg::input::{People, TrackedPersons};
use crate::msg::output::{MarkerArray, PointCloud2, PredictedObjects, PredictedPoses};
use crate::msg::{RosType, definition};
use crate::session::InputFrame;
use crate::{Error, Result};

/// One tracker message of a bag.
#[derive(Debug, Clone)]
pub struct BagFrame {
    pub log_time: u64,
    pub frame: InputFrame,
    /// The message as recorded (CDR with its encapsulation header), and its type's name.
    pub data: Vec<u8>,
    pub type_name: String,
}

/// A CDR payload: a 4-byte encapsulation header (0x0001 little-endian, 0x0000 big-endian),
/// then the message.
pub fn decode<M: DeserializeOwned>(data: &[u8]) -> Result<M> {
    let (head, body) = data
        .split_at_checked(4)
        .ok_or_else(|| Error::Bag("a message shorter than its CDR header".into()))?;
    let r = match head[1] {
        0x01 => cdr_encoding::from_bytes::<M, LittleEndian>(body),
        0x00 => cdr_encoding::from_bytes::<M, BigEndian>(body),
        other => {
            return Err(Error::Bag(format!(
                "CDR representation {other} is not plain CDR"
            )));
        }
    };
    r.map(|(m, _)| m)
        .map_err(|e| Error::Bag(format!("CDR: {e}")))
}

/// `m` as CDR, little-endian, with its header.
pub fn encode<M: Serialize>(m: &M) -> Result<Vec<u8>> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    out.extend(
        cdr_encoding::to_vec::<M, LittleEndian>(m).map_err(|e| Error::Bag(format!("CDR: {e}")))?,
    );
    Ok(out)
}

/// Every message on `topic` of the bag at `path`, in log-time order: TrackedPersons or People,
/// told apart by the channel's schema. Messages of other types on the topic are an error.
pub fn read_frames(path: &Path, topic: &str, skip_occluded: bool) -> Result<Vec<BagFrame>> {
    let bytes = std::fs::read(path).map_err(|e| Error::Bag(format!("{}: {e}", path.display())))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| Error::Bag(format!("{}: {e}", path.display())))?;
    let mut out = Vec::new();
    let mut topics: BTreeMap<String, String> = BTreeMap::new();
    for m in stream {
        let m = m.map_err(|e| Error::Bag(format!("{}: {e}", path.display())))?;
        let type_name = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        topics.insert(m.channel.topic.clone(), type_name.to_string());
        if m.channel.topic != topic {
            continue;
        }
        let at = |e: Error| Error::Bag(format!("{} message {}: {e}", path.display(), m.sequence));
        let frame = if type_name == TrackedPersons::ros_name() {
            InputFrame::from_tracked_persons(
                &decode::<TrackedPersons>(&m.data).map_err(at)?,
                skip_occluded,
            )
        } else if type_name == People::ros_name() {
            InputFrame::from_people(&decode::<People>(&m.data).map_err(at)?)
        } else {
            return Err(Error::Bag(format!(
                "{}: topic {topic} carries {type_name}, not {} or {}",
                path.display(),
                TrackedPersons::ros_name(),
                People::ros_name()
            )));
        };
        out.push(BagFrame {
            log_time: m.log_time,
            frame,
            data: m.data.into_owned(),
            type_name: type_name.to_string(),
        });
    }
    if out.is_empty() && !topics.contains_key(topic) {
        let list: Vec<String> = topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect();
        return Err(Error::Bag(format!(
            "{}: no topic {topic}; it has {}",
            path.display(),
            if list.is_empty() {
                "none".into()
            } else {
                list.join(", ")
            }
        )));
    }
    out.sort_by_key(|f| f.log_time);
    Ok(out)
}

/// A predictions bag being written.
pub struct PredictionsBag<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl<W: Write + Seek> std::fmt::Debug for PredictionsBag<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PredictionsBag")
            .field("channels", &self.channels)
            .finish()
    }
}

/// Topic names of the outputs in a predictions bag.
#[derive(Debug, Clone)]
pub struct OutputTopics {
    pub objects: String,
    pub poses: String,
    pub markers: String,
    /// Where the cloud goes, when the outputs have one.
    pub cloud: String,
}

impl PredictionsBag<BufWriter<std::fs::File>> {
    pub fn create(path: &Path) -> Result<Self> {
        let f = std::fs::File::create(path)
            .map_err(|e| Error::Bag(format!("{}: {e}", path.display())))?;
        PredictionsBag::new(BufWriter::new(f))
    }
}

impl<W: Write + Seek> PredictionsBag<W> {
    pub fn new(w: W) -> Result<Self> {
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .create(w)
            .map_err(|e| Error::Bag(e.to_string()))?;
        Ok(PredictionsBag {
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
        })
    }

    fn channel(&mut self, topic: &str, type_name: &str) -> Result<u16> {
        if let Some(&c) = self.channels.get(topic) {
            return Ok(c);
        }
        let text = definition::schema(type_name)
            .ok_or_else(|| Error::Bag(format!("no definition of {type_name}")))?;
        let schema = self
            .writer
            .add_schema(type_name, "ros2msg", text.as_bytes())
            .map_err(|e| Error::Bag(e.to_string()))?;
        let c = self
            .writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .map_err(|e| Error::Bag(e.to_string()))?;
        self.channels.insert(topic.to_string(), c);
        Ok(c)
    }

    /// Writes one message (CDR with header) on `topic`.
    pub fn write_raw(
        &mut self,
        topic: &str,
        type_name: &str,
        log_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let channel_id = self.channel(topic, type_name)?;
        self.write_on(channel_id, log_time, data)
    }

    /// One message on a channel already added, the next in sequence.
    fn write_on(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Result<()> {
        self.sequence += 1;
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|e| Error::Bag(e.to_string()))
    }

    fn write<M: RosType + Serialize>(&mut self, topic: &str, log_time: u64, m: &M) -> Result<()> {
        self.write_raw(topic, &M::ros_name(), log_time, &encode(m)?)
    }

    /// The outputs of one input message, at its log time.
    pub fn write_outputs(&mut self, t: &OutputTopics, log_time: u64, o: &Outputs) -> Result<()> {
        self.write::<PredictedObjects>(&t.objects, log_time, &o.objects)?;
        for p in &o.poses {
            self.write::<PredictedPoses>(&t.poses, log_time, p)?;
        }
        self.write::<MarkerArray>(&t.markers, log_time, &o.markers)?;
        if let Some(s) = &o.scene {
            self.write_protobuf(crate::scene::SCENE_TOPIC, log_time, s)?;
        }
        match &o.cloud {
            Some(c) => self.write::<PointCloud2>(&t.cloud, log_time, c),
            None => Ok(()),
        }
    }

    /// Writes one message of a Foxglove SDK schema (protobuf) on `topic`, its schema the SDK's.
    pub fn write_protobuf<M: foxglove::Encode>(
        &mut self,
        topic: &str,
        log_time: u64,
        m: &M,
    ) -> Result<()> {
        let channel_id = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let s = M::get_schema()
                    .ok_or_else(|| Error::Bag(format!("{topic}: a message without a schema")))?;
                let schema = self
                    .writer
                    .add_schema(&s.name, &s.encoding, &s.data)
                    .map_err(|e| Error::Bag(e.to_string()))?;
                let c = self
                    .writer
                    .add_channel(schema, topic, &M::get_message_encoding(), &BTreeMap::new())
                    .map_err(|e| Error::Bag(e.to_string()))?;
                self.channels.insert(topic.to_string(), c);
                c
            }
        };
        let mut data = Vec::new();
        m.encode(&mut data)
            .map_err(|e| Error::Bag(format!("{topic}: {e}")))?;
        self.write_on(channel_id, log_time, &data)
    }

    pub fn finish(mut self) -> Result<()> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| Error::Bag(e.to_string()))
    }
}
