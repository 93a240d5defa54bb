//! `sensor_msgs/Image` as APS frames: the message in both serialisations, its pixel encodings, and the
//! mapping onto [`ApsFrame`] (one raw mosaic value per pixel, the pixel's own CFA channel).
//!
//! The message: `Header header, uint32 height, uint32 width, string encoding, uint8 is_bigendian,
//! uint32 step, uint8[] data`. Row `y` starts at byte `y · step` of `data` (`step` is at least
//! `width` × bytes per pixel and may be more: rows can be padded); 16-bit samples are big-endian when
//! `is_bigendian` is set, else little-endian.
//!
//! Encodings read (`sensor_msgs/image_encodings.hpp` names):
//!
//! | encoding | samples per pixel | the frame's value at (x, y) |
//! |---|---|---|
//! | `mono8`, `8UC1`, `mono16`, `16UC1` | 1 | the sample: a grey camera's value, or a colour camera's raw mosaic |
//! | `bayer_rggb8`, `bayer_bggr8`, `bayer_gbrg8`, `bayer_grbg8` and their `16` forms | 1 | the sample: the raw mosaic of a colour DAVIS, whose tile the name gives (`rggb`: `RG/GB`) |
//! | `rgb8`, `bgr8`, `rgba8`, `bgra8` and their `16` forms | 3 or 4 | the sample of the pixel's own CFA channel (R, G or B); for a W pixel or a mono sensor, the BT.601 luma 0.299 R + 0.587 G + 0.114 B, rounded, as AEDAT 4's colour frames |
//!
//! So a demosaiced colour image of a colour DAVIS becomes the mosaic its sensor saw again (each pixel
//! keeps the channel its filter passes), and a Bayer image is that mosaic already. A Bayer image whose
//! tile differs from the stream's colour CFA (`--sensor`, or our metadata) is an error naming both; on
//! a stream without a CFA its values pass through as a mosaic (pass `--sensor` for a colour
//! reconstruction).
//!
//! Depth: 8-bit encodings give `bits` 8. 16-bit encodings give `bits` 16, except in files chromadvs
//! wrote, which record the ADC's bits (`aps_bits`, e.g. 10) and hold its values in the top bits of each
//! 16-bit sample (as `simulate --aps-dir` does in its PNGs): they are shifted back.
//!
//! Times: the header stamp is the exposure start. A foreign image has no exposure end (`t_end` =
//! `t_start`); chromadvs writes the exposure end as the message's log time and says so in its metadata
//! (`aps_end` = `log_time`).

use super::msgs::{Problem, Rd, Ser, Wr};
use crate::event::ApsFrame;
use crate::sensor::{Cfa, Channel};

/// `sensor_msgs/Image`'s type name.
pub const IMAGE_TYPE: &str = "sensor_msgs/Image";

/// True for `sensor_msgs/Image` (or `sensor_msgs/msg/Image`).
pub fn is_image(msg_type: &str) -> bool {
    super::msgs::normal_type(msg_type) == IMAGE_TYPE
}

/// How the samples of a pixel encoding are laid out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Pixels {
    /// One grey (or raw mosaic) sample.
    Mono,
    /// One raw mosaic sample of a Bayer tile.
    Bayer(Cfa),
    /// Colour samples: the index of R, G and B in a pixel of `channels` samples.
    Colour {
        /// Index of R in a pixel.
        r: usize,
        /// Index of G.
        g: usize,
        /// Index of B.
        b: usize,
        /// Samples per pixel (3, or 4 with alpha).
        channels: usize,
    },
}

/// A pixel encoding: its layout and sample size.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelFormat {
    /// The layout.
    pub pixels: Pixels,
    /// Bytes per sample (1 or 2).
    pub bytes: usize,
}

impl PixelFormat {
    /// The encoding named `s`.
    pub fn parse(s: &str) -> Result<PixelFormat, Problem> {
        let (stem, bytes) = match s {
            "8UC1" => ("mono", 1),
            "16UC1" => ("mono", 2),
            _ => match (s.strip_suffix("16"), s.strip_suffix('8')) {
                (Some(st), _) => (st, 2),
                (None, Some(st)) => (st, 1),
                _ => ("", 0),
            },
        };
        let colour = |r, g, b, channels| Pixels::Colour { r, g, b, channels };
        let pixels = match stem {
            "mono" => Pixels::Mono,
            "rgb" => colour(0, 1, 2, 3),
            "bgr" => colour(2, 1, 0, 3),
            "rgba" => colour(0, 1, 2, 4),
            "bgra" => colour(2, 1, 0, 4),
            "bayer_rggb" | "bayer_bggr" | "bayer_gbrg" | "bayer_grbg" => {
                let t = stem["bayer_".len()..].to_ascii_uppercase();
                Pixels::Bayer(Cfa::parse(&format!("{}/{}", &t[..2], &t[2..])).expect("a Bayer tile"))
            }
            _ => {
                return Err(format!(
                    "image encoding '{s}' is not read (known: mono8, mono16, 8UC1, 16UC1, rgb8, bgr8, rgba8, \
                     bgra8, bayer_rggb8, bayer_bggr8, bayer_gbrg8, bayer_grbg8, and the 16-bit forms)"
                ))
            }
        };
        Ok(PixelFormat { pixels, bytes })
    }

    /// Samples per pixel.
    pub fn channels(&self) -> usize {
        match self.pixels {
            Pixels::Colour { channels, .. } => channels,
            _ => 1,
        }
    }
}

/// The fields of a `sensor_msgs/Image`.
#[derive(Clone, Debug)]
pub struct ImageHead {
    /// Header stamp, ns.
    pub stamp_ns: i64,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `encoding`.
    pub encoding: String,
    /// `is_bigendian`.
    pub big_endian: bool,
    /// Bytes per row.
    pub step: u32,
    /// The pixel data's range in the message.
    pub data: std::ops::Range<usize>,
}

/// Parses a `sensor_msgs/Image`.
pub fn image_head(b: &[u8], ser: Ser) -> Result<ImageHead, Problem> {
    let mut r = Rd::new(b, ser)?;
    let stamp_ns = r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let encoding = r.string("encoding")?;
    let big_endian = r.u8("is_bigendian")? != 0;
    let step = r.u32("step")?;
    let data = r.bytes("data")?;
    Ok(ImageHead {
        stamp_ns,
        height,
        width,
        encoding,
        big_endian,
        step,
        data,
    })
}

/// How the reader turns images into frames.
#[derive(Clone, Debug)]
pub struct FrameMapping {
    /// The stream's CFA.
    pub cfa: Cfa,
    /// The ADC bits our metadata records for 16-bit samples (None: 16).
    pub bits16: Option<u32>,
}

/// True when the two CFAs give every pixel the same channel.
fn same_cfa(a: &Cfa, b: &Cfa) -> bool {
    (0..8).all(|y| (0..8).all(|x| a.channel_at(x, y) == b.channel_at(x, y)))
}

/// The frame of image `h` in message `msg` (times still to be set by the caller: `t_start_us` is the
/// stamp, `t_end_us` the same).
pub fn to_frame(msg: &[u8], h: &ImageHead, map: &FrameMapping) -> Result<ApsFrame, Problem> {
    let f = PixelFormat::parse(&h.encoding)?;
    let (w, ht) = (h.width as usize, h.height as usize);
    if w == 0 || ht == 0 {
        return Err(format!("an image of {w}x{ht} pixels"));
    }
    let row = w
        .checked_mul(f.channels() * f.bytes)
        .ok_or_else(|| format!("an image {w} pixels wide"))?;
    if (h.step as usize) < row {
        return Err(format!(
            "step {} is less than a row of {w} {} pixels ({row} bytes)",
            h.step, h.encoding
        ));
    }
    let data = &msg[h.data.clone()];
    let need = (h.step as u64) * (ht as u64 - 1) + row as u64;
    if (data.len() as u64) < need {
        return Err(format!(
            "{} bytes of data for {ht} rows of step {} ({need} bytes needed)",
            data.len(),
            h.step
        ));
    }
    if let (Pixels::Bayer(tile), false) = (&f.pixels, map.cfa.is_mono()) {
        if !same_cfa(tile, &map.cfa) {
            return Err(format!(
                "a {} image (tile {tile}) on a sensor whose CFA is {}: pass the --sensor of the camera",
                h.encoding, map.cfa
            ));
        }
    }
    let (bits, shift) = match (f.bytes, map.bits16) {
        (1, _) => (8, 0),
        (_, Some(b)) if (1..=16).contains(&b) => (b, 16 - b),
        _ => (16, 0),
    };
    let big = h.big_endian;
    let sample = |i: usize| -> u32 {
        if f.bytes == 1 {
            data[i] as u32
        } else {
            let a = [data[i], data[i + 1]];
            (if big {
                u16::from_be_bytes(a)
            } else {
                u16::from_le_bytes(a)
            }) as u32
        }
    };
    let mut values = Vec::with_capacity(w * ht);
    for y in 0..ht {
        let r0 = y * h.step as usize;
        match f.pixels {
            Pixels::Mono | Pixels::Bayer(_) => {
                for x in 0..w {
                    values.push((sample(r0 + x * f.bytes) >> shift) as u16);
                }
            }
            Pixels::Colour { r, g, b, channels } => {
                for x in 0..w {
                    let p = r0 + x * channels * f.bytes;
                    let s = |c: usize| sample(p + c * f.bytes);
                    let v = match map.cfa.channel_at(x, y) {
                        Channel::R => s(r),
                        Channel::G => s(g),
                        Channel::B => s(b),
                        Channel::W => (299 * s(r) + 587 * s(g) + 114 * s(b) + 500) / 1000,
                    };
                    values.push((v >> shift) as u16);
                }
            }
        }
    }
    let t = h.stamp_ns.div_euclid(1000);
    Ok(ApsFrame {
        t_start_us: t,
        t_end_us: t,
        index: 0,
        bits,
        width: w,
        height: ht,
        values,
    })
}

/// The encoding the writers use for frames of a sensor with `cfa` at `bits`: the Bayer encoding of a
/// 2 × 2 Bayer CFA (the raw mosaic, as a colour DAVIS gives it), else mono; 8-bit for `bits` ≤ 8, else
/// 16-bit with the values in the top bits.
pub fn encoding_for(cfa: &Cfa, bits: u32) -> String {
    let depth = if bits <= 8 { "8" } else { "16" };
    for name in ["rggb", "bggr", "gbrg", "grbg"] {
        let u = name.to_ascii_uppercase();
        let tile = Cfa::parse(&format!("{}/{}", &u[..2], &u[2..])).expect("a Bayer tile");
        if same_cfa(&tile, cfa) {
            return format!("bayer_{name}{depth}");
        }
    }
    format!("mono{depth}")
}

/// Serialises `f` as a `sensor_msgs/Image` with `encoding` (from [`encoding_for`]), stamped at the
/// exposure start, rows unpadded, little-endian.
pub fn write_image(ser: Ser, seq: u32, f: &ApsFrame, encoding: &str) -> Vec<u8> {
    let wide = encoding.ends_with("16");
    let bytes = if wide { 2 } else { 1 };
    let mut m = Wr::new(ser, 64 + f.values.len() * bytes);
    m.header(seq, f.t_start_us * 1000);
    m.u32(f.height as u32);
    m.u32(f.width as u32);
    m.string(encoding);
    m.u8(0);
    m.u32((f.width * bytes) as u32);
    m.u32((f.values.len() * bytes) as u32);
    let bits = f.bits.clamp(1, 16);
    if wide {
        let shift = 16 - bits;
        for &v in &f.values {
            m.b.extend_from_slice(&(v << shift).to_le_bytes());
        }
    } else {
        // bits ≤ 8: the values as they are.
        m.b.extend(f.values.iter().map(|&v| v.min(255) as u8));
    }
    m.b
}

/// Checks a frame the writers are given: a positive size whose pixel count matches its values, at
/// most 2^16 − 1 bits per sample, and exposure times a ROS time of `what` can hold (0 to `max_s` s),
/// the end not before the start.
pub fn check_frame(
    path: &std::path::Path,
    f: &ApsFrame,
    info: &crate::formats::StreamInfo,
    max_s: i64,
    what: &str,
) -> crate::error::Result<()> {
    use crate::error::Error;
    if f.width == 0 || f.height == 0 || f.values.len() != f.width * f.height || !(1..=16).contains(&f.bits) {
        return Err(Error::param(
            "APS frame",
            format!(
                "frame {}: {} values of {} bits for {}x{} pixels",
                f.index,
                f.values.len(),
                f.bits,
                f.width,
                f.height
            ),
        ));
    }
    if (f.width, f.height) != (info.width, info.height) {
        return Err(Error::param(
            "APS frame",
            format!(
                "frame {} is {}x{} but the sensor is {}x{}",
                f.index, f.width, f.height, info.width, info.height
            ),
        ));
    }
    if f.t_end_us < f.t_start_us {
        return Err(Error::param(
            "APS frame",
            format!(
                "frame {} ends ({} µs) before it starts ({} µs)",
                f.index, f.t_end_us, f.t_start_us
            ),
        ));
    }
    super::check_ros_times(path, &[f.t_start_us, f.t_end_us], max_s, what)
}

/// `sensor_msgs/Image`'s ROS 1 definition (`gendeps --cat`).
pub const IMAGE_DEF: &str = "Header header\n\
uint32 height\n\
uint32 width\n\
string encoding\n\
uint8 is_bigendian\n\
uint32 step\n\
uint8[] data\n\
\n\
================================================================================\n\
MSG: std_msgs/Header\n\
uint32 seq\n\
time stamp\n\
string frame_id\n";

/// `sensor_msgs/Image`'s ROS 1 md5 (the one `rosmsg md5 sensor_msgs/Image` prints).
pub const IMAGE_MD5: &str = "060021388200f6f0f447d0fcd9c64743";

/// `sensor_msgs/msg/Image` as a ROS 2 `ros2msg` schema.
pub const IMAGE_DEF_ROS2: &str = "std_msgs/Header header\n\
uint32 height\n\
uint32 width\n\
string encoding\n\
uint8 is_bigendian\n\
uint32 step\n\
uint8[] data\n\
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

    /// A ROS 1 image message built field by field from the message definition.
    fn ros1_image(w: u32, h: u32, enc: &str, big: bool, step: u32, data: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&7u32.to_le_bytes()); // seq
        b.extend_from_slice(&3u32.to_le_bytes()); // stamp: 3 s
        b.extend_from_slice(&250_000_000u32.to_le_bytes()); // + 0.25 s
        b.extend_from_slice(&0u32.to_le_bytes()); // frame_id ""
        b.extend_from_slice(&h.to_le_bytes());
        b.extend_from_slice(&w.to_le_bytes());
        b.extend_from_slice(&(enc.len() as u32).to_le_bytes());
        b.extend_from_slice(enc.as_bytes());
        b.push(big as u8);
        b.extend_from_slice(&step.to_le_bytes());
        b.extend_from_slice(&(data.len() as u32).to_le_bytes());
        b.extend_from_slice(data);
        b
    }

    fn frame(msg: &[u8], ser: Ser, cfa: &str, bits16: Option<u32>) -> Result<ApsFrame, Problem> {
        let h = image_head(msg, ser)?;
        to_frame(
            msg,
            &h,
            &FrameMapping {
                cfa: Cfa::parse(cfa).unwrap(),
                bits16,
            },
        )
    }

    /// mono16 big-endian with rows padded to a step of 8 bytes (3 pixels use 6): the padding is skipped
    /// and the bytes are read most significant first; the stamp becomes µs.
    #[test]
    fn mono16_big_endian_with_padded_rows() {
        let data = [
            0x01, 0x02, 0x00, 0xFF, 0xFF, 0xFF, 0xAA, 0xAA, // row 0: 0x0102, 0x00FF, 0xFFFF, pad
            0x00, 0x00, 0x10, 0x00, 0x00, 0x01, 0xAA, 0xAA, // row 1: 0, 0x1000, 1, pad
        ];
        let f = frame(&ros1_image(3, 2, "mono16", true, 8, &data), Ser::Ros1, "W", None).unwrap();
        assert_eq!(f.values, vec![0x0102, 0x00FF, 0xFFFF, 0, 0x1000, 1]);
        assert_eq!((f.bits, f.width, f.height), (16, 3, 2));
        assert_eq!((f.t_start_us, f.t_end_us), (3_250_000, 3_250_000));
        // The same little-endian, and 16UC1 is the same encoding.
        let le: Vec<u8> = data.chunks(2).flat_map(|c| [c[1], c[0]]).collect();
        let g = frame(&ros1_image(3, 2, "16UC1", false, 8, &le), Ser::Ros1, "W", None).unwrap();
        assert_eq!(g.values, f.values);
        // Our 10-bit frames: values in the top bits, shifted back.
        let top = [0xFF, 0xC0, 0x00, 0x40]; // 1023 << 6, 1 << 6 (big-endian)
        let t = frame(&ros1_image(2, 1, "mono16", true, 4, &top), Ser::Ros1, "W", Some(10)).unwrap();
        assert_eq!((t.values.clone(), t.bits), (vec![1023, 1], 10));
    }

    /// rgb8 / bgr8 / rgba8 on a colour CFA keep each pixel's own channel; on a mono sensor, BT.601 luma.
    #[test]
    fn colour_images_become_the_mosaic_of_the_cfa() {
        // 2 × 2 pixels, (R, G, B) = (10·k, 20·k, 30·k) for pixel k = 1..4.
        let px: Vec<[u8; 3]> = (1..=4u8).map(|k| [10 * k, 20 * k, 30 * k]).collect();
        let rgb: Vec<u8> = px.iter().flatten().copied().collect();
        let bgr: Vec<u8> = px.iter().flat_map(|p| [p[2], p[1], p[0]]).collect();
        let bgra: Vec<u8> = px.iter().flat_map(|p| [p[2], p[1], p[0], 255]).collect();
        // RG/GB: (0,0) R, (1,0) G, (0,1) G, (1,1) B.
        let want = vec![10, 40, 60, 120];
        for (enc, data, step) in [("rgb8", &rgb, 6), ("bgr8", &bgr, 6), ("bgra8", &bgra, 8)] {
            let f = frame(&ros1_image(2, 2, enc, false, step, data), Ser::Ros1, "RG/GB", None).unwrap();
            assert_eq!(f.values, want, "{enc}");
            assert_eq!(f.bits, 8);
        }
        // Mono: 0.299 R + 0.587 G + 0.114 B of pixel 1 = 2.99 + 11.74 + 3.42 = 18.15 → 18.
        let f = frame(&ros1_image(2, 2, "rgb8", false, 6, &rgb), Ser::Ros1, "W", None).unwrap();
        assert_eq!(f.values[0], 18);
        // rgb16, a W pixel of an RGBW tile: luma too.
        let rgb16: Vec<u8> = [1000u16, 2000, 3000].iter().flat_map(|v| v.to_le_bytes()).collect();
        let f = frame(&ros1_image(1, 1, "rgb16", false, 6, &rgb16), Ser::Ros1, "W", None).unwrap();
        assert_eq!(f.values[0], 1815); // 299 + 1174 + 342
    }

    /// Bayer images are the raw mosaic; a tile that contradicts the stream's CFA is refused.
    #[test]
    fn bayer_images_are_the_mosaic() {
        let data = [1u8, 2, 3, 4];
        let f = frame(
            &ros1_image(2, 2, "bayer_rggb8", false, 2, &data),
            Ser::Ros1,
            "RG/GB",
            None,
        )
        .unwrap();
        assert_eq!(f.values, vec![1, 2, 3, 4]);
        // No CFA known: passes through.
        let f = frame(&ros1_image(2, 2, "bayer_grbg8", false, 2, &data), Ser::Ros1, "W", None).unwrap();
        assert_eq!(f.values, vec![1, 2, 3, 4]);
        let e = frame(
            &ros1_image(2, 2, "bayer_bggr8", false, 2, &data),
            Ser::Ros1,
            "RG/GB",
            None,
        )
        .unwrap_err();
        assert!(e.contains("BG/GR") && e.contains("RG/GB"), "{e}");
        // A 4 × 4 statement of the same tile is the same CFA.
        assert!(frame(
            &ros1_image(2, 2, "bayer_rggb8", false, 2, &data),
            Ser::Ros1,
            "RGRG/GBGB/RGRG/GBGB",
            None
        )
        .is_ok());
    }

    /// A step shorter than a row, data shorter than the rows, an unknown encoding: errors, no panic.
    #[test]
    fn bad_images_are_errors() {
        let d = [0u8; 12];
        let e = frame(&ros1_image(3, 2, "rgb8", false, 8, &d), Ser::Ros1, "W", None).unwrap_err();
        assert!(e.contains("step 8"), "{e}");
        let e = frame(&ros1_image(3, 2, "mono8", false, 7, &d[..9]), Ser::Ros1, "W", None).unwrap_err();
        assert!(e.contains("10 bytes needed"), "{e}");
        let e = frame(&ros1_image(1, 1, "yuv422", false, 2, &d), Ser::Ros1, "W", None).unwrap_err();
        assert!(e.contains("yuv422"), "{e}");
        assert!(frame(&ros1_image(0, 1, "mono8", false, 0, &d), Ser::Ros1, "W", None).is_err());
        // Cut messages.
        let m = ros1_image(3, 2, "mono8", false, 3, &d[..6]);
        for n in 0..m.len() {
            assert!(frame(&m[..n], Ser::Ros1, "W", None).is_err(), "{n}");
        }
    }

    /// CDR: our writer's bytes read back (alignment after the encoding string), in both depths.
    #[test]
    fn written_images_read_back() {
        let f = ApsFrame {
            t_start_us: 1_500_000,
            t_end_us: 1_510_000,
            index: 0,
            bits: 10,
            width: 3,
            height: 2,
            values: vec![0, 1, 2, 511, 1022, 1023],
        };
        let cfa = Cfa::parse("RG/GB").unwrap();
        let enc = encoding_for(&cfa, 10);
        assert_eq!(enc, "bayer_rggb16");
        for ser in [Ser::Ros1, Ser::Cdr] {
            let m = write_image(ser, 0, &f, &enc);
            let g = frame(&m, ser, "RG/GB", Some(10)).unwrap();
            assert_eq!(
                (g.values.clone(), g.bits, g.t_start_us),
                (f.values.clone(), 10, 1_500_000)
            );
        }
        assert_eq!(encoding_for(&Cfa::mono(), 8), "mono8");
        assert_eq!(encoding_for(&Cfa::parse("RG/BW").unwrap(), 10), "mono16");
        assert_eq!(encoding_for(&Cfa::parse("GB/RG").unwrap(), 8), "bayer_gbrg8");
        let f8 = ApsFrame {
            bits: 8,
            values: vec![0, 1, 2, 3, 254, 255],
            ..f
        };
        let m = write_image(Ser::Cdr, 0, &f8, "mono8");
        assert_eq!(frame(&m, Ser::Cdr, "W", None).unwrap().values, f8.values);
    }
}
