//! The event messages inside ROS containers, in both serialisations, and the payload encodings of
//! `event_camera_msgs/EventPacket`.
//!
//! Serialisations:
//! - ROS 1: little-endian, packed (no padding); strings and arrays are a `u32` length then the items.
//! - ROS 2 (CDR, the `cdr` of rosbag2 and MCAP's `ros2` profile): a 4-byte encapsulation header
//!   (`00 01` little-endian, `00 00` big-endian, then 2 option bytes), then each primitive aligned to its
//!   own size counted from the end of that header (so the padding before a field depends on where the
//!   field falls, and is computed here for every field, arrays included: no element stride is assumed);
//!   strings are a `u32` length counting a closing NUL.
//!
//! Messages (`pkg/msg/Type` and `pkg/Type` are the same type):
//!
//! | type | fields |
//! |---|---|
//! | `event_camera_msgs/EventPacket` (legacy `event_array_msgs/EventArray`) | `Header header, uint32 height, uint32 width, uint64 seq, uint64 time_base, string encoding, bool is_bigendian, uint8[] events` |
//! | `dvs_msgs/EventArray` | `Header header, uint32 height, uint32 width, Event[] events`; `Event`: `uint16 x, uint16 y, time ts, bool polarity` |
//! | `prophesee_event_msgs/EventArray` | as `dvs_msgs/EventArray` (its ROS 1 `Event` is the same) |
//!
//! `Header` is `uint32 seq, time stamp, string frame_id` in ROS 1 and `builtin_interfaces/Time stamp,
//! string frame_id` in ROS 2; `time` is `uint32 sec, uint32 nsec` (ROS 2: `int32 sec, uint32 nanosec`).
//! Where the container gives the message definition (ROS 1 connection headers, MCAP `ros2msg` schemas),
//! the array element's fields are taken from it (their order and integer types: a ROS 2 port of
//! prophesee's messages has `int32 x, int32 y, bool polarity, builtin_interfaces/Time ts`), else the
//! table's layout is assumed.
//!
//! `EventPacket` payload encodings (event_camera_codecs' decoders are the reference):
//!
//! | encoding | payload |
//! |---|---|
//! | `evt3` | Prophesee EVT 3.0 words, one stream across the packets of a topic (decoded by [`super::super::evt3`]); times are the sensor's µs, `time_base` unused |
//! | `libcaer_cmp` | 16-bit words, code in bits 15–12: 0 time high (bits 11–0 are time bits 23–12), 1 time low, 2 x (bits 10–0), 3 y (bits 10–0, polarity bit 11: one event at the current x), 4 vector base y with polarity, 5 vector: an event at (x, base + i) per set bit i of bits 7–0, then base += 8; t = `time_base` (ns) + time µs; the time resets at each packet, x and the vector base do not |
//! | `libcaer` | 8 bytes per event: a `u32` (bit 1 polarity, bits 16–2 y, bits 31–17 x; bit 0, valid, is not read, as in the reference decoder) and an `i32` µs time; t = `time_base` (ns) + time µs, plus 2^31 µs for each time that is less than the one before it in the packet (libcaer's 31-bit counter rolling over) |
//! | `mono` | a `u64` per event: bits 31–0 t − `time_base` (ns), 47–32 x, 62–48 y, 63 polarity |
//! | `trigger` | a `u64` per trigger: bits 31–0 t − `time_base` (ns), 62–48 id, 63 edge (1 rising, 0 falling); triggers (DV's kinds 1 and 2), handed out with `side_streams` |
//!
//! Times become µs (ns / 1000, rounded down).

/// Serialisation of a topic's messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ser {
    /// ROS 1.
    Ros1,
    /// ROS 2 CDR.
    Cdr,
}

/// The event message types read, by their name without `/msg/`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MsgKind {
    /// `event_camera_msgs/EventPacket` or `event_array_msgs/EventArray`.
    Packet,
    /// `dvs_msgs/EventArray` or `prophesee_event_msgs/EventArray`.
    Array,
}

impl MsgKind {
    /// The kind of a type name, or None for other types.
    pub fn of(msg_type: &str) -> Option<MsgKind> {
        match normal_type(msg_type).as_str() {
            "event_camera_msgs/EventPacket" | "event_array_msgs/EventArray" => Some(MsgKind::Packet),
            "dvs_msgs/EventArray" | "prophesee_event_msgs/EventArray" => Some(MsgKind::Array),
            _ => None,
        }
    }
}

/// `pkg/msg/Type` as `pkg/Type`.
pub fn normal_type(t: &str) -> String {
    t.replacen("/msg/", "/", 1)
}

/// A bounded reader over one serialised message.
pub struct Rd<'a> {
    b: &'a [u8],
    pos: usize,
    /// Where CDR alignment counts from (after the encapsulation header).
    base: usize,
    cdr: bool,
    be: bool,
}

/// A problem with a message, as text (the caller adds the file and the place).
pub type Problem = String;

impl<'a> Rd<'a> {
    /// A reader over `b` in serialisation `ser` (for CDR, reads the encapsulation header).
    pub fn new(b: &'a [u8], ser: Ser) -> Result<Rd<'a>, Problem> {
        match ser {
            Ser::Ros1 => Ok(Rd {
                b,
                pos: 0,
                base: 0,
                cdr: false,
                be: false,
            }),
            Ser::Cdr => {
                if b.len() < 4 {
                    return Err(format!("{} bytes, too short for a CDR message", b.len()));
                }
                let be = match (b[0], b[1]) {
                    (0, 1) | (0, 3) => false,
                    (0, 0) | (0, 2) => true,
                    (x, y) => return Err(format!("CDR encapsulation {x:#04x} {y:#04x} is not plain CDR")),
                };
                Ok(Rd {
                    b,
                    pos: 4,
                    base: 4,
                    cdr: true,
                    be,
                })
            }
        }
    }

    /// Bytes read so far.
    pub fn pos(&self) -> usize {
        self.pos
    }

    fn align(&mut self, n: usize) {
        if self.cdr {
            let rel = self.pos - self.base;
            self.pos = self.base + rel.div_ceil(n) * n;
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], Problem> {
        if self.b.len() < self.pos || self.b.len() - self.pos < n {
            return Err(format!(
                "the message ends at byte {} inside {what} (needs {n} bytes at byte {})",
                self.b.len(),
                self.pos
            ));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// A `u8`.
    pub fn u8(&mut self, what: &str) -> Result<u8, Problem> {
        Ok(self.take(1, what)?[0])
    }

    /// A `u16`.
    pub fn u16(&mut self, what: &str) -> Result<u16, Problem> {
        self.align(2);
        let s = self.take(2, what)?;
        let a = [s[0], s[1]];
        Ok(if self.be {
            u16::from_be_bytes(a)
        } else {
            u16::from_le_bytes(a)
        })
    }

    /// A `u32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, Problem> {
        self.align(4);
        let s = self.take(4, what)?;
        let a = [s[0], s[1], s[2], s[3]];
        Ok(if self.be {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    /// A `u64`.
    pub fn u64(&mut self, what: &str) -> Result<u64, Problem> {
        self.align(8);
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(if self.be {
            u64::from_be_bytes(a)
        } else {
            u64::from_le_bytes(a)
        })
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, Problem> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    /// A string (lossy UTF-8).
    pub fn string(&mut self, what: &str) -> Result<String, Problem> {
        let n = self.u32(what)? as usize;
        let s = self.take(n, what)?;
        let s = if self.cdr {
            s.strip_suffix(b"\0").unwrap_or(s)
        } else {
            s
        };
        Ok(String::from_utf8_lossy(s).into_owned())
    }

    /// A `uint8[]`: its bytes' range in the message.
    pub fn bytes(&mut self, what: &str) -> Result<std::ops::Range<usize>, Problem> {
        let n = self.u32(what)? as usize;
        let start = self.pos;
        self.take(n, what)?;
        Ok(start..start + n)
    }

    /// A `std_msgs/Header` (ROS 1 has a `seq` first); returns the stamp, ns.
    pub fn header(&mut self) -> Result<i64, Problem> {
        if !self.cdr {
            self.u32("header.seq")?;
        }
        let t = self.time("header.stamp")?;
        self.string("header.frame_id")?;
        Ok(t)
    }

    /// A `time` / `builtin_interfaces/Time`, ns (ROS 2's `sec` is signed).
    pub fn time(&mut self, what: &str) -> Result<i64, Problem> {
        let sec = self.u32(what)?;
        let nsec = self.u32(what)?;
        let sec = if self.cdr { sec as i32 as i64 } else { sec as i64 };
        Ok(sec * 1_000_000_000 + nsec as i64)
    }
}

/// `sensor_msgs/Imu`: `Header header, geometry_msgs/Quaternion orientation, float64[9]
/// orientation_covariance, geometry_msgs/Vector3 angular_velocity (rad/s), float64[9]
/// angular_velocity_covariance, geometry_msgs/Vector3 linear_acceleration (m/s²), float64[9]
/// linear_acceleration_covariance`, as an [`ImuSample`](crate::formats::ImuSample) in AEDAT 4's units:
/// degrees per second (× 180 / π) and g (÷ 9.80665, standard gravity); the message has no temperature
/// or magnetic field (0).
pub fn imu_sample(b: &[u8], ser: Ser) -> Result<crate::formats::ImuSample, Problem> {
    let mut r = Rd::new(b, ser)?;
    let stamp = r.header()?;
    for _ in 0..4 + 9 {
        r.f64("orientation")?;
    }
    let mut gyro = [0f32; 3];
    for g in &mut gyro {
        *g = r.f64("angular_velocity")?.to_degrees() as f32;
    }
    for _ in 0..9 {
        r.f64("angular_velocity_covariance")?;
    }
    let mut accel = [0f32; 3];
    for a in &mut accel {
        *a = (r.f64("linear_acceleration")? / 9.80665) as f32;
    }
    for _ in 0..9 {
        r.f64("linear_acceleration_covariance")?;
    }
    Ok(crate::formats::ImuSample {
        t_us: stamp.div_euclid(1000),
        temperature_c: 0.0,
        accel_g: accel,
        gyro_dps: gyro,
        mag_ut: [0.0; 3],
    })
}

/// True for `sensor_msgs/Imu` (or `sensor_msgs/msg/Imu`).
pub fn is_imu(msg_type: &str) -> bool {
    normal_type(msg_type) == "sensor_msgs/Imu"
}

/// The fields of an `EventPacket` before its payload.
#[derive(Clone, Debug)]
pub struct PacketHead {
    /// Sensor width.
    pub width: u32,
    /// Sensor height.
    pub height: u32,
    /// `time_base`, ns.
    pub time_base: u64,
    /// `encoding`.
    pub encoding: String,
    /// The payload's range in the message.
    pub payload: std::ops::Range<usize>,
}

/// Parses an `EventPacket`.
pub fn packet_head(b: &[u8], ser: Ser) -> Result<PacketHead, Problem> {
    let mut r = Rd::new(b, ser)?;
    r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    r.u64("seq")?;
    let time_base = r.u64("time_base")?;
    let encoding = r.string("encoding")?;
    let big = r.u8("is_bigendian")?;
    if big != 0 {
        return Err("is_bigendian is set: big-endian payloads are not supported".into());
    }
    let payload = r.bytes("events")?;
    Ok(PacketHead {
        width,
        height,
        time_base,
        encoding,
        payload,
    })
}

/// An integer or time type of an event field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldType {
    /// `bool`, `uint8`, `int8`, `byte`, `char`.
    U8,
    /// `uint16`.
    U16,
    /// `int16`.
    I16,
    /// `uint32`.
    U32,
    /// `int32`.
    I32,
    /// `time` / `builtin_interfaces/Time`.
    Time,
}

/// What an event field holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Column.
    X,
    /// Row.
    Y,
    /// Time.
    T,
    /// Polarity (non-zero and positive: ON).
    P,
    /// Anything else (read and dropped).
    Other,
}

/// The fields of one array element, in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EventLayout {
    /// (type, role) per field.
    pub fields: Vec<(FieldType, Role)>,
}

impl Default for EventLayout {
    /// `uint16 x, uint16 y, time ts, bool polarity` (dvs_msgs and prophesee_event_msgs).
    fn default() -> Self {
        EventLayout {
            fields: vec![
                (FieldType::U16, Role::X),
                (FieldType::U16, Role::Y),
                (FieldType::Time, Role::T),
                (FieldType::U8, Role::P),
            ],
        }
    }
}

impl EventLayout {
    /// The element layout a message definition gives for `pkg/Event` (ROS 1 `MSG: pkg/Event` section or
    /// ROS 2 `MSG: pkg/msg/Event`), or the default when the definition has none; an error when it names
    /// a field type this reader does not know or lacks x, y, a time or the polarity.
    pub fn from_definition(def: &str) -> Result<EventLayout, Problem> {
        let mut section = None;
        let mut cur = String::new();
        let mut lines: Vec<&str> = Vec::new();
        for line in def.lines() {
            if line.starts_with("====") {
                if cur.ends_with("/Event") && section.is_none() {
                    section = Some(std::mem::take(&mut lines));
                }
                lines.clear();
                cur.clear();
                continue;
            }
            if let Some(name) = line.strip_prefix("MSG:") {
                cur = normal_type(name.trim());
                continue;
            }
            lines.push(line);
        }
        if cur.ends_with("/Event") && section.is_none() {
            section = Some(lines);
        }
        let Some(section) = section else {
            return Ok(EventLayout::default());
        };
        let mut fields = Vec::new();
        for line in section {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() || line.contains('=') {
                continue;
            }
            let mut it = line.split_whitespace();
            let (Some(ty), Some(name)) = (it.next(), it.next()) else {
                continue;
            };
            let ft = match ty {
                "bool" | "uint8" | "int8" | "byte" | "char" => FieldType::U8,
                "uint16" => FieldType::U16,
                "int16" => FieldType::I16,
                "uint32" => FieldType::U32,
                "int32" => FieldType::I32,
                "time" | "builtin_interfaces/Time" | "builtin_interfaces/msg/Time" => FieldType::Time,
                other => return Err(format!("event field '{name}' has type '{other}', which is not read")),
            };
            let role = match name {
                "x" => Role::X,
                "y" => Role::Y,
                "ts" | "t" | "stamp" => Role::T,
                "polarity" | "p" => Role::P,
                _ => Role::Other,
            };
            fields.push((ft, role));
        }
        for (r, n) in [(Role::X, "x"), (Role::Y, "y"), (Role::T, "ts"), (Role::P, "polarity")] {
            if !fields.iter().any(|&(_, fr)| fr == r) {
                return Err(format!("the event definition has no field '{n}'"));
            }
        }
        if fields.iter().any(|&(ft, r)| r == Role::T && ft != FieldType::Time) {
            return Err("the event time is not a 'time'".into());
        }
        Ok(EventLayout { fields })
    }

    /// True for the default layout (the fast ROS 1 path: 13 bytes per event).
    pub fn is_default(&self) -> bool {
        *self == EventLayout::default()
    }
}

/// The fields of an `EventArray` before its events.
#[derive(Clone, Debug)]
pub struct ArrayHead {
    /// Sensor width.
    pub width: u32,
    /// Sensor height.
    pub height: u32,
    /// Number of events.
    pub count: u32,
    /// Byte where the first event starts (before any CDR padding).
    pub start: usize,
}

/// Parses an `EventArray` up to its events.
pub fn array_head(b: &[u8], ser: Ser) -> Result<ArrayHead, Problem> {
    let mut r = Rd::new(b, ser)?;
    r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let count = r.u32("the event count")?;
    Ok(ArrayHead {
        width,
        height,
        count,
        start: r.pos(),
    })
}

/// One decoded event: (t ns, x, y, on).
pub type Ev = (i64, i64, i64, bool);

/// Reads one array element at `r` in `layout`.
pub fn read_element(r: &mut Rd<'_>, layout: &EventLayout) -> Result<Ev, Problem> {
    let (mut t, mut x, mut y, mut p) = (0i64, 0i64, 0i64, false);
    for &(ft, role) in &layout.fields {
        let v: i64 = match ft {
            FieldType::U8 => r.u8("an event")? as i64,
            FieldType::U16 => r.u16("an event")? as i64,
            FieldType::I16 => r.u16("an event")? as i16 as i64,
            FieldType::U32 => r.u32("an event")? as i64,
            FieldType::I32 => r.u32("an event")? as i32 as i64,
            FieldType::Time => r.time("an event")?,
        };
        match role {
            Role::X => x = v,
            Role::Y => y = v,
            Role::T => t = v,
            Role::P => p = v > 0,
            Role::Other => {}
        }
    }
    Ok((t, x, y, p))
}

/// Positions a reader at byte `pos` of `b` (for resuming an array part-way).
pub fn reader_at(b: &[u8], ser: Ser, pos: usize) -> Result<Rd<'_>, Problem> {
    let mut r = Rd::new(b, ser)?;
    r.pos = pos.max(r.pos);
    Ok(r)
}

/// The payload encodings of `EventPacket`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// Prophesee EVT 3.0.
    Evt3,
    /// libcaer, compressed.
    LibcaerCmp,
    /// libcaer polarity events.
    Libcaer,
    /// event_camera_codecs' mono.
    Mono,
    /// Triggers.
    Trigger,
}

impl Encoding {
    /// The encoding named `s`.
    pub fn parse(s: &str) -> Result<Encoding, Problem> {
        Ok(match s {
            "evt3" => Encoding::Evt3,
            "libcaer_cmp" => Encoding::LibcaerCmp,
            "libcaer" => Encoding::Libcaer,
            "mono" => Encoding::Mono,
            "trigger" => Encoding::Trigger,
            other => {
                return Err(format!(
                    "encoding '{other}' is not read (known: evt3, libcaer_cmp, libcaer, mono, trigger)"
                ))
            }
        })
    }
}

/// The state of the `libcaer_cmp` decoder carried between words and packets.
#[derive(Clone, Debug, Default)]
pub struct CmpState {
    x: u16,
    high: u64,
    low: u64,
    base_y: u16,
    pol: bool,
    /// Words of an unknown code.
    pub unknown: u64,
}

impl CmpState {
    /// Starts a packet (its time starts again from `time_base`).
    pub fn start_packet(&mut self) {
        self.high = 0;
        self.low = 0;
    }

    /// Decodes `words` (little-endian 16-bit words), calling `ev(t_us, x, y, on)` per event; `base_us` is
    /// `time_base` in µs.
    #[inline]
    pub fn decode(&mut self, words: &[u8], base_us: i64, mut ev: impl FnMut(i64, u16, u16, bool)) {
        for c in words.chunks_exact(2) {
            let w = u16::from_le_bytes([c[0], c[1]]);
            let v = w & 0xFFF;
            match w >> 12 {
                0 => self.high = (v as u64) << 12,
                1 => self.low = v as u64,
                2 => self.x = v & 0x7FF,
                3 => ev(
                    base_us + (self.high | self.low) as i64,
                    self.x,
                    v & 0x7FF,
                    v & 0x800 != 0,
                ),
                4 => {
                    self.base_y = v & 0x7FF;
                    self.pol = v & 0x800 != 0;
                }
                5 => {
                    let t = base_us + (self.high | self.low) as i64;
                    let mut m = v & 0xFF;
                    while m != 0 {
                        let i = m.trailing_zeros() as u16;
                        ev(t, self.x, self.base_y.wrapping_add(i), self.pol);
                        m &= m - 1;
                    }
                    self.base_y = self.base_y.wrapping_add(8);
                }
                _ => self.unknown += 1,
            }
        }
    }
}

/// A message writer in ROS 1 or CDR (little-endian) serialisation: the mirror of [`Rd`].
pub struct Wr {
    /// The bytes so far.
    pub b: Vec<u8>,
    cdr: bool,
}

impl Wr {
    /// An empty message (CDR: the encapsulation header `00 01 00 00` first).
    pub fn new(ser: Ser, capacity: usize) -> Wr {
        let mut b = Vec::with_capacity(capacity);
        let cdr = ser == Ser::Cdr;
        if cdr {
            b.extend_from_slice(&[0, 1, 0, 0]);
        }
        Wr { b, cdr }
    }

    fn align(&mut self, n: usize) {
        if self.cdr {
            let rel = self.b.len() - 4;
            let pad = rel.div_ceil(n) * n - rel;
            self.b.resize(self.b.len() + pad, 0);
        }
    }

    /// A `u8`.
    pub fn u8(&mut self, v: u8) {
        self.b.push(v);
    }

    /// A `u16`.
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.b.extend_from_slice(&v.to_le_bytes());
    }

    /// A `u32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.b.extend_from_slice(&v.to_le_bytes());
    }

    /// A `u64`.
    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.b.extend_from_slice(&v.to_le_bytes());
    }

    /// A string (CDR: its length counts a closing NUL).
    pub fn string(&mut self, s: &str) {
        if self.cdr {
            self.u32(s.len() as u32 + 1);
            self.b.extend_from_slice(s.as_bytes());
            self.b.push(0);
        } else {
            self.u32(s.len() as u32);
            self.b.extend_from_slice(s.as_bytes());
        }
    }

    /// A time, ns (non-negative, below 2^32 s).
    pub fn time(&mut self, ns: i64) {
        self.u32((ns / 1_000_000_000) as u32);
        self.u32((ns % 1_000_000_000) as u32);
    }

    /// A `std_msgs/Header` with `stamp` (ns) and an empty frame id (ROS 1: `seq` first).
    pub fn header(&mut self, seq: u32, stamp: i64) {
        if !self.cdr {
            self.u32(seq);
        }
        self.time(stamp);
        self.string("");
    }
}

/// `dvs_msgs/EventArray`'s definition as ROS 1 tools write it (`gendeps --cat`): the md5 of
/// [`DVS_ARRAY_MD5`] is computed from it by the ROS rules.
pub const DVS_ARRAY_DEF: &str = "# This message contains an array of events\n\
# (0, 0) is at top-left corner of image\n\
#\n\
\n\
Header header\n\
\n\
uint32 height         # image height, that is, number of rows\n\
uint32 width          # image width, that is, number of columns\n\
\n\
# an array of events\n\
Event[] events\n\
\n\
================================================================================\n\
MSG: std_msgs/Header\n\
# Standard metadata for higher-level stamped data types.\n\
uint32 seq\n\
time stamp\n\
string frame_id\n\
\n\
================================================================================\n\
MSG: dvs_msgs/Event\n\
# A DVS event\n\
uint16 x\n\
uint16 y\n\
time ts\n\
bool polarity\n";

/// The ROS 1 md5 of `dvs_msgs/EventArray` (as `rosbags` computes it from the definition).
pub const DVS_ARRAY_MD5: &str = "5e8beee5a6c107e504c2e78903c224b8";

/// `dvs_msgs/msg/EventArray` as a ROS 2 `ros2msg` schema.
pub const DVS_ARRAY_DEF_ROS2: &str = "std_msgs/Header header\n\
uint32 height\n\
uint32 width\n\
dvs_msgs/Event[] events\n\
================================================================================\n\
MSG: std_msgs/Header\n\
builtin_interfaces/Time stamp\n\
string frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\n\
int32 sec\n\
uint32 nanosec\n\
================================================================================\n\
MSG: dvs_msgs/Event\n\
uint16 x\n\
uint16 y\n\
builtin_interfaces/Time ts\n\
bool polarity\n";

/// `event_camera_msgs/msg/EventPacket` as a ROS 2 `ros2msg` schema.
pub const PACKET_DEF_ROS2: &str = "std_msgs/Header header\n\
uint32 height\n\
uint32 width\n\
uint64 seq\n\
uint64 time_base\n\
string encoding\n\
bool is_bigendian\n\
uint8[] events\n\
================================================================================\n\
MSG: std_msgs/Header\n\
builtin_interfaces/Time stamp\n\
string frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\n\
int32 sec\n\
uint32 nanosec\n";

#[cfg(test)]
mod tests {
    use super::*;

    /// CDR: the padding before each field depends on where it falls, counted after the 4-byte
    /// encapsulation header (a u64 after a 5-byte string is padded to the next multiple of 8).
    #[test]
    fn cdr_alignment_counts_from_the_encapsulation_header() {
        // header: stamp (8), frame_id "abcd" (4 + 5 bytes with NUL) → at 17 (rel.), height pads to 20.
        let mut b = vec![0u8, 1, 0, 0];
        b.extend_from_slice(&7i32.to_le_bytes());
        b.extend_from_slice(&9u32.to_le_bytes());
        b.extend_from_slice(&5u32.to_le_bytes());
        b.extend_from_slice(b"abcd\0");
        b.extend_from_slice(&[0, 0, 0]); // to 20
        b.extend_from_slice(&480u32.to_le_bytes()); // height at 20
        b.extend_from_slice(&640u32.to_le_bytes()); // width at 24, ends at 28
        let mut c = b;
        c.extend_from_slice(&[0; 4]); // a u64 is 8-aligned: 28 → 32
        c.extend_from_slice(&1u64.to_le_bytes()); // seq at 32
        c.extend_from_slice(&123_000u64.to_le_bytes()); // time_base at 40
        c.extend_from_slice(&5u32.to_le_bytes()); // encoding at 48
        c.extend_from_slice(b"mono\0"); // to 57
        c.push(0); // is_bigendian at 57
        c.extend_from_slice(&[0, 0]); // to 60
        c.extend_from_slice(&8u32.to_le_bytes()); // events length at 60
        c.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
        let h = packet_head(&c, Ser::Cdr).unwrap();
        assert_eq!((h.width, h.height, h.time_base), (640, 480, 123_000));
        assert_eq!(h.encoding, "mono");
        assert_eq!(&c[h.payload.clone()], &[1, 2, 3, 4, 5, 6, 7, 8]);
        // One byte short: an error naming the field, not a panic.
        let e = packet_head(&c[..c.len() - 1], Ser::Cdr).unwrap_err();
        assert!(e.contains("events"), "{e}");
    }

    /// Element layouts from message definitions: the default, and a reordered one with other types.
    #[test]
    fn event_layouts_from_definitions() {
        let dvs = "Header header\nuint32 height\nuint32 width\nEvent[] events\n\
                   ================================================================================\n\
                   MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n\
                   ================================================================================\n\
                   MSG: dvs_msgs/Event\n# A DVS event\nuint16 x\nuint16 y\ntime ts\nbool polarity\n";
        assert!(EventLayout::from_definition(dvs).unwrap().is_default());
        let other = "Event[] events\n=====\nMSG: prophesee_event_msgs/msg/Event\nint32 x\nint32 y\nbool polarity\n\
                     builtin_interfaces/Time ts\n";
        let l = EventLayout::from_definition(other).unwrap();
        assert_eq!(
            l.fields,
            vec![
                (FieldType::I32, Role::X),
                (FieldType::I32, Role::Y),
                (FieldType::U8, Role::P),
                (FieldType::Time, Role::T)
            ]
        );
        assert!(EventLayout::from_definition("=====\nMSG: a/Event\nfloat64 x\n").is_err());
        assert!(EventLayout::from_definition("uint32 width\n").unwrap().is_default());
    }

    /// libcaer_cmp words from its spec: time high/low, x, y with polarity, a vector of 8.
    #[test]
    fn libcaer_cmp_words() {
        let words: Vec<u16> = vec![
            0x0001,             // time high 1 → bits 23–12
            0x1005,             // time low 5 → t = 4096 + 5 µs
            0x2000 | 17,        // x = 17
            0x3000 | 0x800 | 3, // y = 3, ON
            0x4000 | 10,        // vector base y 10, OFF
            0x5000 | 0b101,     // y 10 and 12
            0x5000 | 0b1,       // y 18 (base advanced by 8)
        ];
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let mut s = CmpState::default();
        s.start_packet();
        let mut got = Vec::new();
        s.decode(&bytes, 1_000_000, |t, x, y, p| got.push((t, x, y, p)));
        let t = 1_000_000 + 4096 + 5;
        assert_eq!(
            got,
            vec![
                (t, 17, 3, true),
                (t, 17, 10, false),
                (t, 17, 12, false),
                (t, 17, 18, false)
            ]
        );
    }
}
