//! ROS recordings: ROS 1 bags (v2.0), MCAP (ROS 2's default store) and rosbag2 SQLite (`.db3`, or a
//! rosbag2 folder with `metadata.yaml`), read as one event stream from one topic.
//!
//! Files, by role:
//! - [`bag`]: the ROS 1 bag container (records, chunks uncompressed, bz2 or lz4, the index);
//! - [`mcap`]: the MCAP container (records, chunks uncompressed, zstd or lz4, the summary);
//! - [`sqlite`]: a read-only SQLite table reader for rosbag2's `.db3`;
//! - [`sink`]: what the two writers share: the message window ([`sink::MessageSplit`],
//!   `--message-window`) and the sink skeleton that drives them;
//! - [`msgs`]: the event messages in ROS 1 and CDR serialisation, and `EventPacket`'s payload
//!   encodings;
//! - [`image`]: `sensor_msgs/Image` as APS frames (its encodings, and how colour and Bayer images map
//!   onto a frame's raw mosaic);
//! - this file: [`RosSource`], which turns one topic's messages into [`EventBatch`]es, the topic choice,
//!   and our own metadata.
//!
//! A container hands out the messages of the chosen topic one at a time, in file order, holding one chunk
//! (ROS 1 bag, MCAP) or one message (SQLite) in memory; every size read from the file is checked against
//! the bytes left and reserved from [`crate::limits::Limits`] before a buffer grows to it. A message is
//! decoded a piece at a time (at most [`PIECE_EVENTS`] events), so memory stays bounded by the largest
//! chunk or message whatever the packet sizes.
//!
//! Topic: `--topic` ([`SourceOptions::topic`]) names it; without it, the one topic whose type is an event
//! message (see [`msgs`]) is read, and a file with none or several is an error listing every topic with its
//! type. [`EventSource::topics`] lists every topic with its type and message count (`info`).
//!
//! Frames: the images of one `sensor_msgs/Image` topic become APS frames ([`EventSource::take_frames`],
//! see [`image`]), read in file order between the events, so `reconstruct --init aps` anchors on them
//! as on an AEDAT 4 file's frames. `--frames-topic` ([`SourceOptions::frames_topic`]) names the topic
//! (`none`: no frames); without it the one image topic is read, and a file with several is an error
//! listing them. Images in encodings [`image`] does not read are counted as skipped.
//!
//! Side streams: the one `sensor_msgs/Imu` topic gives IMU samples ([`msgs::imu_sample`]; with several,
//! none is read and their messages count as skipped), and `EventPacket`s in the `trigger` encoding give
//! triggers; both are counted in [`Extras`] and, with [`SourceOptions::side_streams`] (`convert`),
//! handed out ([`EventSource::take_imu`], [`EventSource::take_triggers`]). Triggers inside `evt3`
//! payloads are counted only, as the `.raw` reader does.
//!
//! Sensor: the size is the first message's `width` × `height` (`--sensor-size` overrides it, and is needed
//! when a driver leaves them 0). Bags record no CFA or thresholds: `--sensor` gives them, except in files
//! chromadvs wrote, which carry [`StreamInfo`]'s fields as `chromadvs_*` connection header fields (ROS 1)
//! or a `chromadvs` metadata record (MCAP), read back here ([`META_PREFIX`]).

pub mod bag;
pub mod image;
pub mod mcap;
pub mod msgs;
pub mod sink;
pub mod sqlite;

use super::{
    apply_overrides, check_side_of, off_sensor, EventSource, Extras, Format, ImuSample, Input, SourceOptions,
    StreamInfo, Trigger,
};
use crate::error::{Error, Result};
use crate::event::{ApsFrame, EventBatch};
use crate::limits::Limits;
use crate::sensor::Cfa;
use msgs::{ArrayHead, CmpState, Encoding, EventLayout, MsgKind, PacketHead, Ser};
use std::path::{Path, PathBuf};

/// Most events one refill decodes from a message.
pub const PIECE_EVENTS: usize = 1 << 16;

/// Prefix of our metadata keys (ROS 1 connection header fields, MCAP metadata entries).
pub const META_PREFIX: &str = "chromadvs_";

/// One topic of a container.
#[derive(Clone, Debug)]
pub struct Topic {
    /// Topic name.
    pub name: String,
    /// Message type, as the file spells it.
    pub msg_type: String,
    /// Serialisation.
    pub ser: Ser,
    /// Message definition text, when the file has one.
    pub definition: String,
    /// Messages on the topic: from the file's index, or counted as far as read.
    pub count: u64,
    /// Our metadata (`chromadvs_*` keys without the prefix), when chromadvs wrote the file.
    pub meta: Vec<(String, String)>,
}

/// A topic as listed by [`EventSource::topics`].
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TopicSummary {
    /// Topic name.
    pub name: String,
    /// Message type.
    pub msg_type: String,
    /// Messages (from the file's index, or counted as far as the file has been read).
    pub messages: u64,
}

/// A container of messages.
pub trait Container: Send {
    /// Every topic.
    fn topics(&self) -> &[Topic];
    /// Moves to the next message of the topics `want` (indices into [`Container::topics`]); returns its
    /// topic and log time, ns, or None at the end.
    fn next(&mut self, want: &[usize]) -> Result<Option<(usize, i64)>>;
    /// The bytes of the current message.
    fn message(&self) -> &[u8];
    /// Where the current message is, for messages (e.g. `chunk at byte 4109, message at byte 812`).
    fn place(&self) -> String;
}

/// Memory held for one buffer, reserved from the run's budget as it grows and given back on drop.
#[derive(Debug)]
pub struct Held {
    limits: Limits,
    bytes: u64,
}

impl Held {
    /// Nothing held yet.
    pub fn new(limits: &Limits) -> Held {
        Held {
            limits: limits.clone(),
            bytes: 0,
        }
    }

    /// Makes sure `to` bytes are reserved, reserving the difference (`what` names the file and size).
    pub fn grow(&mut self, to: u64, what: impl FnOnce() -> String) -> Result<()> {
        if to > self.bytes {
            self.limits.reserve(to - self.bytes, what())?;
            self.bytes = to;
        }
        Ok(())
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        self.limits.free(self.bytes);
    }
}

/// A rosbag2 folder's storage files: the `relative_file_paths` entries of its `metadata.yaml`, in the
/// order listed (rosbag2 splits a recording into `name_0.db3`, `name_1.db3`, … in time order).
pub fn bag_folder_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let meta = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&meta).map_err(|e| Error::io(&meta, e))?;
    let mut files = Vec::new();
    let mut in_list = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("relative_file_paths:") {
            in_list = true;
            continue;
        }
        if in_list {
            match t.strip_prefix("- ") {
                Some(f) => files.push(f.trim().trim_matches('"').trim_matches('\'').to_string()),
                None => in_list = false,
            }
        }
    }
    if files.is_empty() {
        return Err(Error::format(&meta, "relative_file_paths", "lists no storage file"));
    }
    if let Some(bad) = files.iter().find(|f| f.contains('/') || f.contains("..")) {
        return Err(Error::format(
            &meta,
            "relative_file_paths",
            format!("'{bad}' is not a file name in the folder"),
        ));
    }
    Ok(files.iter().map(|f| dir.join(f)).collect())
}

/// Opens the storage files of one rosbag2 recording (all `.db3` or all `.mcap`) as one stream, read
/// file after file ([`Chain`]).
pub fn open_split(files: &[PathBuf], format: Format, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut parts: Vec<Box<dyn Container>> = Vec::with_capacity(files.len());
    for f in files {
        let input = Input::open(f)?;
        parts.push(match format {
            Format::Db3 => Box::new(sqlite::Rosbag2Reader::open(input, &opts.limits)?),
            _ => Box::new(mcap::McapReader::open(input, &opts.limits)?),
        });
    }
    let path = files[0].parent().map_or_else(|| files[0].clone(), Path::to_path_buf);
    Ok(Box::new(RosSource::new(
        path,
        format,
        Box::new(Chain::new(parts)),
        opts,
    )?))
}

/// Several containers of one recording read as one, in order: their topics merged by name and type
/// (message counts added), each message's topic mapped to the merged list.
pub struct Chain {
    parts: Vec<Box<dyn Container>>,
    topics: Vec<Topic>,
    /// Per part: the merged index of each of its topics.
    to_merged: Vec<Vec<usize>>,
    cur: usize,
}

impl Chain {
    /// The chain of `parts`, read first to last.
    pub fn new(parts: Vec<Box<dyn Container>>) -> Chain {
        let mut topics: Vec<Topic> = Vec::new();
        let mut to_merged = Vec::new();
        for p in &parts {
            let mut map = Vec::new();
            for t in p.topics() {
                let k = match topics.iter().position(|m| m.name == t.name && m.msg_type == t.msg_type) {
                    Some(k) => {
                        topics[k].count += t.count;
                        if topics[k].meta.is_empty() {
                            topics[k].meta = t.meta.clone();
                        }
                        k
                    }
                    None => {
                        topics.push(t.clone());
                        topics.len() - 1
                    }
                };
                map.push(k);
            }
            to_merged.push(map);
        }
        Chain {
            parts,
            topics,
            to_merged,
            cur: 0,
        }
    }
}

impl Container for Chain {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }

    fn next(&mut self, want: &[usize]) -> Result<Option<(usize, i64)>> {
        while self.cur < self.parts.len() {
            let map = &self.to_merged[self.cur];
            let local: Vec<usize> = (0..map.len()).filter(|&i| want.contains(&map[i])).collect();
            if let Some((t, log)) = self.parts[self.cur].next(&local)? {
                return Ok(Some((map[t], log)));
            }
            self.cur += 1;
        }
        Ok(None)
    }

    fn message(&self) -> &[u8] {
        self.parts[self.cur.min(self.parts.len() - 1)].message()
    }

    fn place(&self) -> String {
        self.parts[self.cur.min(self.parts.len() - 1)].place()
    }
}

/// Opens a ROS 1 bag.
pub fn open_bag(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let path = input.path.clone();
    let c = bag::BagReader::open(input, &opts.limits)?;
    Ok(Box::new(RosSource::new(path, Format::Bag, Box::new(c), opts)?))
}

/// Opens an MCAP file.
pub fn open_mcap(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let path = input.path.clone();
    let c = mcap::McapReader::open(input, &opts.limits)?;
    Ok(Box::new(RosSource::new(path, Format::Mcap, Box::new(c), opts)?))
}

/// Opens a rosbag2 SQLite file.
pub fn open_db3(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let path = input.path.clone();
    let c = sqlite::Rosbag2Reader::open(input, &opts.limits)?;
    Ok(Box::new(RosSource::new(path, Format::Db3, Box::new(c), opts)?))
}

/// The topic to read: `wanted` by name, else the one event topic.
fn choose_topic(path: &Path, topics: &[Topic], wanted: Option<&str>) -> Result<usize> {
    let list = || {
        if topics.is_empty() {
            return "the file has no topics".to_string();
        }
        let items: Vec<String> = topics
            .iter()
            .map(|t| format!("{} ({}, {} messages)", t.name, t.msg_type, t.count))
            .collect();
        format!("topics: {}", items.join(", "))
    };
    if let Some(w) = wanted {
        let i = topics
            .iter()
            .position(|t| t.name == w)
            .ok_or_else(|| Error::param("--topic", format!("'{w}' is not in {}; {}", path.display(), list())))?;
        if MsgKind::of(&topics[i].msg_type).is_none() {
            return Err(Error::param(
                "--topic",
                format!(
                    "'{w}' in {} has type {}, not an event message (dvs_msgs/EventArray, \
                     prophesee_event_msgs/EventArray, event_camera_msgs/EventPacket); {}",
                    path.display(),
                    topics[i].msg_type,
                    list()
                ),
            ));
        }
        return Ok(i);
    }
    let events: Vec<usize> = (0..topics.len())
        .filter(|&i| MsgKind::of(&topics[i].msg_type).is_some())
        .collect();
    match events.as_slice() {
        [one] => Ok(*one),
        [] => Err(Error::format(
            path,
            "topics",
            format!(
                "no topic holds event messages (dvs_msgs/EventArray, prophesee_event_msgs/EventArray, \
                 event_camera_msgs/EventPacket); {}",
                list()
            ),
        )),
        _ => Err(Error::param(
            "--topic",
            format!(
                "{} has {} event topics: pass --topic NAME; {}",
                path.display(),
                events.len(),
                list()
            ),
        )),
    }
}

/// The image topic to read frames from: `wanted` by name (`none`: no frames), else the one image topic.
fn choose_frames_topic(path: &Path, topics: &[Topic], wanted: Option<&str>) -> Result<Option<usize>> {
    let images: Vec<usize> = (0..topics.len())
        .filter(|&i| image::is_image(&topics[i].msg_type))
        .collect();
    let list = || {
        let items: Vec<String> = images
            .iter()
            .map(|&i| format!("{} ({} messages)", topics[i].name, topics[i].count))
            .collect();
        format!(
            "image topics: {}",
            if items.is_empty() {
                "none".into()
            } else {
                items.join(", ")
            }
        )
    };
    match wanted {
        Some("none") => Ok(None),
        Some(w) => match images.iter().find(|&&i| topics[i].name == w) {
            Some(&i) => Ok(Some(i)),
            None => Err(Error::param(
                "--frames-topic",
                format!(
                    "'{w}' is not a sensor_msgs/Image topic of {}; {} (or 'none')",
                    path.display(),
                    list()
                ),
            )),
        },
        None => match images.as_slice() {
            [] => Ok(None),
            [one] => Ok(Some(*one)),
            _ => Err(Error::param(
                "--frames-topic",
                format!(
                    "{} has {} image topics: pass --frames-topic NAME (or 'none'); {}",
                    path.display(),
                    images.len(),
                    list()
                ),
            )),
        },
    }
}

/// How the current message is being decoded.
enum Cur {
    /// A packet: its encoding, `time_base` in µs, and the next payload byte / the end.
    Packet {
        enc: Encoding,
        base_ns: u64,
        base_us: i64,
        pos: usize,
        end: usize,
    },
    /// An array: events left, and the next byte.
    Array { left: u32, pos: usize },
}

/// The events of one topic of a ROS container.
pub struct RosSource {
    path: PathBuf,
    format: Format,
    c: Box<dyn Container>,
    topic: usize,
    kind: MsgKind,
    ser: Ser,
    layout: EventLayout,
    info: StreamInfo,
    cur: Option<Cur>,
    /// The first message was parsed at open and not yet decoded.
    first: Option<Cur>,
    pending: EventBatch,
    served: usize,
    evt3: Option<super::evt3::WordDecoder>,
    cmp: CmpState,
    triggers: u64,
    /// Added to evt3 times: the writer's time offset, from our metadata (0 in other files).
    evt3_t0: i64,
    /// libcaer: the last time in the packet (µs) and the rollovers seen in it.
    caer_last: i64,
    caer_wraps: i64,
    /// Encoding of the first packet (all packets of a topic must share it).
    encoding: Option<Encoding>,
    /// The image topic read as APS frames, its serialisation, and how its images map onto frames.
    frame_topic: Option<usize>,
    frame_ser: Ser,
    frame_map: image::FrameMapping,
    /// Our files: an image's log time is its exposure end.
    frame_end_is_log: bool,
    /// Frames decoded and not yet taken, the bytes reserved for them, and the next frame's index.
    frames: Vec<ApsFrame>,
    frames_bytes: u64,
    frame_index: u64,
    limits: Limits,
    /// Images skipped, by encoding.
    images_skipped: Vec<(String, u64)>,
    /// The IMU topic, the samples read (kept with `side_streams`) and their count; the triggers kept.
    imu_topic: Option<usize>,
    imu_ser: Ser,
    side_streams: bool,
    imu: Vec<ImuSample>,
    imu_count: u64,
    kept_triggers: Vec<Trigger>,
}

impl RosSource {
    /// Chooses the topic, reads its first message for the sensor size and builds the stream info.
    pub fn new(path: PathBuf, format: Format, c: Box<dyn Container>, opts: &SourceOptions) -> Result<RosSource> {
        let topic = choose_topic(&path, c.topics(), opts.topic.as_deref())?;
        let frame_topic = choose_frames_topic(&path, c.topics(), opts.frames_topic.as_deref())?;
        let t = c.topics()[topic].clone();
        let kind = MsgKind::of(&t.msg_type).expect("chosen topics hold event messages");
        let layout = match kind {
            MsgKind::Array => EventLayout::from_definition(&t.definition)
                .map_err(|p| Error::format(&path, format!("topic {} definition", t.name), p))?,
            MsgKind::Packet => EventLayout::default(),
        };
        let mut s = RosSource {
            path: path.clone(),
            format,
            c,
            topic,
            kind,
            ser: t.ser,
            layout,
            info: StreamInfo::mono(1, 1),
            cur: None,
            first: None,
            pending: EventBatch::default(),
            served: 0,
            evt3: None,
            cmp: CmpState::default(),
            triggers: 0,
            evt3_t0: 0,
            caer_last: 0,
            caer_wraps: 0,
            encoding: None,
            frame_topic,
            frame_ser: Ser::Ros1,
            frame_map: image::FrameMapping {
                cfa: Cfa::mono(),
                bits16: None,
            },
            frame_end_is_log: false,
            frames: Vec::new(),
            frames_bytes: 0,
            frame_index: 0,
            limits: opts.limits.clone(),
            images_skipped: Vec::new(),
            imu_topic: None,
            imu_ser: Ser::Ros1,
            side_streams: opts.side_streams,
            imu: Vec::new(),
            imu_count: 0,
            kept_triggers: Vec::new(),
        };
        let imus: Vec<usize> = (0..s.c.topics().len())
            .filter(|&i| msgs::is_imu(&s.c.topics()[i].msg_type))
            .collect();
        if let [one] = imus.as_slice() {
            s.imu_topic = Some(*one);
            s.imu_ser = s.c.topics()[*one].ser;
        }
        // The CFA first (it maps colour images onto frames, which may come before the first events).
        let mut info = StreamInfo::mono(1, 1);
        let has_cfa = read_meta(&path, &t.meta, &mut info)?;
        let cfa = apply_overrides(info, opts, has_cfa).cfa;
        if let Some(ft) = frame_topic {
            let f = &s.c.topics()[ft];
            s.frame_ser = f.ser;
            let get = |k: &str| f.meta.iter().find(|(m, _)| m == k).map(|(_, v)| v.clone());
            let bits16 = match get("aps_bits") {
                Some(v) => Some(v.parse::<u32>().ok().filter(|b| (1..=16).contains(b)).ok_or_else(|| {
                    Error::format(
                        &path,
                        format!("metadata {META_PREFIX}aps_bits"),
                        format!("'{v}' is not a number of bits (1 to 16)"),
                    )
                })?),
                None => None,
            };
            s.frame_end_is_log = get("aps_end").as_deref() == Some("log_time");
            s.frame_map = image::FrameMapping { cfa, bits16 };
        }
        let (w, h) = match s.next_event_message()? {
            true => {
                let (cur, w, h) = s.parse_message()?;
                s.first = Some(cur);
                (w as usize, h as usize)
            }
            false => (0, 0),
        };
        let (w, h) = match (opts.sensor_size, w, h) {
            (Some(sz), _, _) => sz,
            (None, 0, _) | (None, _, 0) => {
                return Err(Error::format(
                    &path,
                    format!("topic {}", t.name),
                    if s.first.is_none() {
                        "the topic has no messages, so no sensor size: pass --sensor-size WxH".to_string()
                    } else {
                        format!("the first message gives a {w}x{h} sensor: pass --sensor-size WxH")
                    },
                ))
            }
            (None, w, h) => (w, h),
        };
        check_side_of(&path, w, h)?;
        let mut info = StreamInfo::mono(w, h);
        let has_cfa = read_meta(&path, &t.meta, &mut info)?;
        if let Some((_, v)) = t.meta.iter().find(|(k, _)| k == "evt3_t0_us") {
            s.evt3_t0 = v.parse().map_err(|_| {
                Error::format(
                    &path,
                    format!("metadata {META_PREFIX}evt3_t0_us"),
                    format!("'{v}' is not a number"),
                )
            })?;
        }
        info.width = w;
        info.height = h;
        s.info = apply_overrides(info, opts, has_cfa);
        if s.encoding == Some(Encoding::Evt3) {
            if s.info.width > super::evt3::MAX_SIDE || s.info.height > super::evt3::MAX_SIDE {
                return Err(Error::format(
                    &path,
                    format!("topic {}", t.name),
                    format!(
                        "a {}x{} sensor, larger than EVT 3.0 can address",
                        s.info.width, s.info.height
                    ),
                ));
            }
            s.evt3 = Some(super::evt3::WordDecoder::new(s.info.width, s.info.height));
        }
        Ok(s)
    }

    fn err(&self, problem: impl Into<String>) -> Error {
        Error::format(&self.path, self.c.place(), problem)
    }

    /// Moves to the next message of the event topic, turning the images before it into frames; false
    /// at the end.
    fn next_event_message(&mut self) -> Result<bool> {
        let want: Vec<usize> = std::iter::once(self.topic)
            .chain(self.frame_topic)
            .chain(self.imu_topic)
            .collect();
        loop {
            match self.c.next(&want)? {
                None => return Ok(false),
                Some((t, _)) if t == self.topic => return Ok(true),
                Some((t, _)) if Some(t) == self.imu_topic => {
                    let v = msgs::imu_sample(self.c.message(), self.imu_ser).map_err(|p| self.err(p))?;
                    self.imu_count += 1;
                    if self.side_streams {
                        self.imu.push(v);
                    }
                }
                Some((_, log_ns)) => self.read_image(log_ns)?,
            }
        }
    }

    /// The current message, an image logged at `log_ns`, as a frame.
    fn read_image(&mut self, log_ns: i64) -> Result<()> {
        let msg = self.c.message();
        let h = image::image_head(msg, self.frame_ser).map_err(|p| self.err(p))?;
        if image::PixelFormat::parse(&h.encoding).is_err() {
            match self.images_skipped.iter_mut().find(|(e, _)| *e == h.encoding) {
                Some((_, n)) => *n += 1,
                None => self.images_skipped.push((h.encoding.clone(), 1)),
            }
            return Ok(());
        }
        let bytes = (h.width as u64 * h.height as u64).saturating_mul(2);
        let what = || format!("{}: an image of {}x{} pixels", self.path.display(), h.width, h.height);
        self.limits.reserve(bytes, what())?;
        self.frames_bytes += bytes;
        let mut f = image::to_frame(msg, &h, &self.frame_map).map_err(|p| self.err(p))?;
        if self.frame_end_is_log {
            f.t_end_us = log_ns.div_euclid(1000).max(f.t_start_us);
        }
        f.index = self.frame_index;
        self.frame_index += 1;
        self.frames.push(f);
        Ok(())
    }

    /// Parses the current message's head: how to decode it, and its width and height.
    fn parse_message(&mut self) -> Result<(Cur, u32, u32)> {
        let msg = self.c.message();
        match self.kind {
            MsgKind::Packet => {
                let h: PacketHead = msgs::packet_head(msg, self.ser).map_err(|p| self.err(p))?;
                let enc = Encoding::parse(&h.encoding).map_err(|p| self.err(p))?;
                match self.encoding {
                    None => self.encoding = Some(enc),
                    Some(e) if e != enc => {
                        return Err(self.err(format!(
                            "encoding '{}' after packets in {e:?}: a topic has one encoding",
                            h.encoding
                        )))
                    }
                    Some(_) => {}
                }
                let base_us = (h.time_base / 1000).min(i64::MAX as u64) as i64;
                let cur = Cur::Packet {
                    enc,
                    base_ns: h.time_base,
                    base_us,
                    pos: h.payload.start,
                    end: h.payload.end,
                };
                Ok((cur, h.width, h.height))
            }
            MsgKind::Array => {
                let h: ArrayHead = msgs::array_head(msg, self.ser).map_err(|p| self.err(p))?;
                Ok((
                    Cur::Array {
                        left: h.count,
                        pos: h.start,
                    },
                    h.width,
                    h.height,
                ))
            }
        }
    }

    /// Decodes the next piece into `pending`; false at the end of the topic.
    fn refill(&mut self) -> Result<bool> {
        self.pending.clear();
        self.served = 0;
        loop {
            if self.cur.is_none() {
                if let Some(f) = self.first.take() {
                    self.cur = Some(f);
                } else {
                    match self.next_event_message()? {
                        false => return Ok(false),
                        true => {
                            let (cur, _, _) = self.parse_message()?;
                            self.cur = Some(cur);
                        }
                    }
                }
                self.cmp.start_packet();
                self.caer_last = 0;
                self.caer_wraps = 0;
            }
            let done = self.decode_piece()?;
            if done {
                self.cur = None;
            }
            if !self.pending.is_empty() {
                return Ok(true);
            }
        }
    }

    /// Decodes up to [`PIECE_EVENTS`] events of the current message into `pending`; true when the message
    /// is done.
    fn decode_piece(&mut self) -> Result<bool> {
        let (w, h) = (self.info.width as i64, self.info.height as i64);
        let msg = self.c.message();
        let out = &mut self.pending;
        match self.cur.as_mut().expect("a current message") {
            Cur::Packet {
                enc,
                base_ns,
                base_us,
                pos,
                end,
            } => {
                let base_us = *base_us;
                match enc {
                    Encoding::Evt3 => {
                        // Pieces of PIECE_EVENTS / 2 words: PIECE_EVENTS events at one per word, and never more
                        // than 6 × PIECE_EVENTS (a vector word adds at most 12).
                        let n = ((*end - *pos) / 2).min(PIECE_EVENTS / 2) * 2;
                        let words = &msg[*pos..*pos + n];
                        let at = *pos;
                        let dec = self.evt3.as_mut().expect("an evt3 decoder for evt3 packets");
                        let n0 = out.len();
                        if let Err((i, x, y)) = dec.decode(words, out) {
                            let place = format!("{}, payload byte {}", self.c.place(), at + i * 2);
                            return Err(off_sensor(&self.path, place, x as u64, y as u64, &self.info));
                        }
                        if self.evt3_t0 != 0 {
                            for t in &mut out.t[n0..] {
                                *t = t.wrapping_add(self.evt3_t0);
                            }
                        }
                        *pos += n;
                        if n == 0 {
                            if *end - *pos == 1 {
                                return Err(Error::format(
                                    &self.path,
                                    self.c.place(),
                                    "an evt3 payload of an odd number of bytes",
                                ));
                            }
                            return Ok(true);
                        }
                        Ok(*pos >= *end)
                    }
                    Encoding::LibcaerCmp => {
                        // Up to 8 events per word.
                        let n = ((*end - *pos) / 2).min(PIECE_EVENTS / 8) * 2;
                        let words = &msg[*pos..*pos + n];
                        let mut bad = None;
                        self.cmp.decode(words, base_us, |t, x, y, p| {
                            if (x as i64) < w && (y as i64) < h {
                                out.t.push(t);
                                out.x.push(x);
                                out.y.push(y);
                                out.p.push(p);
                            } else if bad.is_none() {
                                bad = Some((x, y));
                            }
                        });
                        if let Some((x, y)) = bad {
                            return Err(off_sensor(&self.path, self.c.place(), x as u64, y as u64, &self.info));
                        }
                        *pos += n;
                        Ok(n == 0 || *pos >= *end)
                    }
                    Encoding::Libcaer | Encoding::Mono | Encoding::Trigger => {
                        let n = ((*end - *pos) / 8).min(PIECE_EVENTS);
                        let bytes = &msg[*pos..*pos + n * 8];
                        for c in bytes.chunks_exact(8) {
                            let lo = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                            let hi = u32::from_le_bytes([c[4], c[5], c[6], c[7]]);
                            let (t, x, y, p) = match enc {
                                Encoding::Libcaer => {
                                    let ts = hi as i32 as i64;
                                    if ts < self.caer_last {
                                        self.caer_wraps += 1;
                                    }
                                    self.caer_last = ts;
                                    let x = (lo >> 17) & 0x7FFF;
                                    let y = (lo >> 2) & 0x7FFF;
                                    (base_us + ts + (self.caer_wraps << 31), x as i64, y as i64, lo & 2 != 0)
                                }
                                Encoding::Mono => {
                                    let x = hi & 0xFFFF;
                                    let y = (hi >> 16) & 0x7FFF;
                                    let t = ((*base_ns).saturating_add(lo as u64) / 1000).min(i64::MAX as u64);
                                    (t as i64, x as i64, y as i64, hi >> 31 != 0)
                                }
                                _ => {
                                    self.triggers += 1;
                                    if self.side_streams {
                                        let t = ((*base_ns).saturating_add(lo as u64) / 1000).min(i64::MAX as u64);
                                        let kind = if hi >> 31 != 0 { 1 } else { 2 };
                                        self.kept_triggers.push(Trigger { t_us: t as i64, kind });
                                    }
                                    continue;
                                }
                            };
                            if x >= w || y >= h {
                                return Err(off_sensor(&self.path, self.c.place(), x as u64, y as u64, &self.info));
                            }
                            out.t.push(t);
                            out.x.push(x as u16);
                            out.y.push(y as u16);
                            out.p.push(p);
                        }
                        *pos += n * 8;
                        if n == 0 && *end > *pos {
                            return Err(Error::format(
                                &self.path,
                                self.c.place(),
                                format!("a {enc:?} payload whose length is not a multiple of 8 bytes"),
                            ));
                        }
                        Ok(*pos >= *end)
                    }
                }
            }
            Cur::Array { left, pos } => {
                let n = (*left as usize).min(PIECE_EVENTS);
                let fast = self.ser == Ser::Ros1 && self.layout.is_default();
                if fast {
                    // ROS 1, dvs_msgs layout: 13 packed bytes per event.
                    let need = n * 13;
                    if msg.len() < *pos || msg.len() - *pos < need {
                        return Err(Error::format(
                            &self.path,
                            self.c.place(),
                            format!("the message ends at byte {} inside its {} events", msg.len(), *left),
                        ));
                    }
                    let bytes = &msg[*pos..*pos + need];
                    let base = out.len();
                    out.t.reserve(n);
                    out.x.reserve(n);
                    out.y.reserve(n);
                    out.p.reserve(n);
                    let mut bad = None;
                    for c in bytes.chunks_exact(13) {
                        let x = u16::from_le_bytes([c[0], c[1]]);
                        let y = u16::from_le_bytes([c[2], c[3]]);
                        let sec = u32::from_le_bytes([c[4], c[5], c[6], c[7]]) as i64;
                        let nsec = u32::from_le_bytes([c[8], c[9], c[10], c[11]]) as i64;
                        bad = bad.or(((x as i64) >= w || (y as i64) >= h).then_some((x, y)));
                        out.t.push(sec * 1_000_000 + nsec / 1000);
                        out.x.push(x);
                        out.y.push(y);
                        out.p.push(c[12] != 0);
                    }
                    if let Some((x, y)) = bad {
                        let k = (base..out.len())
                            .find(|&i| out.x[i] == x && out.y[i] == y)
                            .unwrap_or(base)
                            - base;
                        let place = format!("{}, event {}", self.c.place(), k);
                        return Err(off_sensor(&self.path, place, x as u64, y as u64, &self.info));
                    }
                    *pos += need;
                } else if self.ser == Ser::Cdr && self.layout.is_default() && msg.get(1) == Some(&1) {
                    // CDR little-endian, dvs_msgs layout: each field's offset from its alignment (x and y to
                    // 2 bytes, the time to 4, counted from the encapsulation header's end), element by element.
                    let mut p = (*pos).max(4);
                    out.t.reserve(n);
                    out.x.reserve(n);
                    out.y.reserve(n);
                    out.p.reserve(n);
                    for _ in 0..n {
                        let xa = 4 + (p - 4).div_ceil(2) * 2;
                        let sa = 4 + (xa + 4 - 4).div_ceil(4) * 4;
                        let Some(e) = msg.get(xa..sa + 9) else {
                            return Err(Error::format(
                                &self.path,
                                self.c.place(),
                                format!("the message ends at byte {} inside its {} events", msg.len(), *left),
                            ));
                        };
                        let o = sa - xa;
                        let x = u16::from_le_bytes([e[0], e[1]]);
                        let y = u16::from_le_bytes([e[2], e[3]]);
                        let sec = i32::from_le_bytes([e[o], e[o + 1], e[o + 2], e[o + 3]]) as i64;
                        let nsec = u32::from_le_bytes([e[o + 4], e[o + 5], e[o + 6], e[o + 7]]) as i64;
                        if (x as i64) >= w || (y as i64) >= h {
                            return Err(off_sensor(&self.path, self.c.place(), x as u64, y as u64, &self.info));
                        }
                        out.t.push((sec * 1_000_000_000 + nsec).div_euclid(1000));
                        out.x.push(x);
                        out.y.push(y);
                        out.p.push(e[o + 8] != 0);
                        p = sa + 9;
                    }
                    *pos = p;
                } else {
                    let mut r = msgs::reader_at(msg, self.ser, *pos)
                        .map_err(|p| Error::format(&self.path, self.c.place(), p))?;
                    for _ in 0..n {
                        let (t, x, y, p) = msgs::read_element(&mut r, &self.layout)
                            .map_err(|p| Error::format(&self.path, self.c.place(), p))?;
                        if x < 0 || y < 0 || x >= w || y >= h {
                            return Err(off_sensor(&self.path, self.c.place(), x as u64, y as u64, &self.info));
                        }
                        out.t.push(t.div_euclid(1000));
                        out.x.push(x as u16);
                        out.y.push(y as u16);
                        out.p.push(p);
                    }
                    *pos = r.pos();
                }
                *left -= n as u32;
                Ok(*left == 0)
            }
        }
    }
}

/// Reads our metadata into `info`; true when it gave a CFA.
fn read_meta(path: &Path, meta: &[(String, String)], info: &mut StreamInfo) -> Result<bool> {
    let mut has_cfa = false;
    for (k, v) in meta {
        let bad = |what: &str| {
            Error::format(
                path,
                format!("metadata {META_PREFIX}{k}"),
                format!("'{v}' is not {what}"),
            )
        };
        match k.as_str() {
            "cfa" => {
                info.cfa = Cfa::parse(v).map_err(|_| bad("a CFA tile"))?;
                has_cfa = true;
            }
            "sensor" => info.sensor_name = v.clone(),
            "theta_on" => info.theta_on = v.parse().map_err(|_| bad("a number"))?,
            "theta_off" => info.theta_off = v.parse().map_err(|_| bad("a number"))?,
            "tool" => info.tool = v.clone(),
            "evt3_t0_us" => {}
            other => {
                if let Some(p) = other.strip_prefix("param_") {
                    info.params.push((p.to_string(), v.clone()));
                }
            }
        }
    }
    Ok(has_cfa)
}

/// Our metadata for `info`, as (key without prefix, value).
pub fn write_meta(info: &StreamInfo) -> Vec<(String, String)> {
    let mut m = vec![
        ("cfa".to_string(), info.cfa.to_string()),
        ("sensor".to_string(), info.sensor_name.clone()),
        ("theta_on".to_string(), format!("{}", info.theta_on)),
        ("theta_off".to_string(), format!("{}", info.theta_off)),
        ("tool".to_string(), info.tool.clone()),
    ];
    for (k, v) in &info.params {
        m.push((format!("param_{k}"), v.clone()));
    }
    m
}

impl Drop for RosSource {
    /// Gives back what the frames not taken hold.
    fn drop(&mut self) {
        self.limits.free(self.frames_bytes);
    }
}

impl EventSource for RosSource {
    fn format(&self) -> Format {
        self.format
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let mut k = 0;
        while k < max {
            if self.served == self.pending.len() && !self.refill()? {
                break;
            }
            let n = (max - k).min(self.pending.len() - self.served);
            out.extend_from(&self.pending, self.served..self.served + n);
            self.served += n;
            k += n;
        }
        Ok(k)
    }

    fn extras(&self) -> Extras {
        let mut e = Extras {
            frames: self.frame_index,
            imu: self.imu_count,
            triggers: self.triggers + self.evt3.as_ref().map_or(0, |d| d.triggers()),
            ..Extras::default()
        };
        for (enc, n) in &self.images_skipped {
            e.skip(&format!("images in encoding {enc} (not read)"), *n);
        }
        if let Some(n) = self.evt3.as_ref().map(|d| d.skipped_words()).filter(|&n| n > 0) {
            e.skip("evt3 words other than events and triggers", n);
        }
        if self.cmp.unknown > 0 {
            e.skip("libcaer_cmp words of an unknown code", self.cmp.unknown);
        }
        for (i, t) in self.c.topics().iter().enumerate() {
            if i != self.topic && Some(i) != self.frame_topic && Some(i) != self.imu_topic && t.count > 0 {
                e.skip(&format!("messages on {} ({})", t.name, t.msg_type), t.count);
            }
        }
        e
    }

    fn take_imu(&mut self) -> Vec<ImuSample> {
        std::mem::take(&mut self.imu)
    }

    fn take_triggers(&mut self) -> Vec<Trigger> {
        std::mem::take(&mut self.kept_triggers)
    }

    fn take_frames(&mut self) -> Vec<ApsFrame> {
        self.limits.free(std::mem::take(&mut self.frames_bytes));
        std::mem::take(&mut self.frames)
    }

    fn topics(&self) -> Vec<TopicSummary> {
        self.c
            .topics()
            .iter()
            .map(|t| TopicSummary {
                name: t.name.clone(),
                msg_type: t.msg_type.clone(),
                messages: t.count,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;

/// The first event of `t` (µs) that a ROS time of `what` cannot hold (0 to `max_s` seconds), as the
/// parameter error the writers give.
pub(crate) fn check_ros_times(path: &std::path::Path, t: &[i64], max_s: i64, what: &str) -> Result<()> {
    match t.iter().find(|&&v| v < 0 || v >= max_s * 1_000_000) {
        Some(v) => Err(Error::param(
            "event times",
            format!("{}: t = {v} µs cannot be a {what}", path.display()),
        )),
        None => Ok(()),
    }
}
