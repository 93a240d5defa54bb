//! NumPy `.npy` arrays of 32-bit floats: a writer (format version 1.0, little-endian `<f4`,
//! C order, written atomically) and a defensive reader (versions 1.0–3.0, `<f4` or `<f8`
//! converted to f32, C order) that checks every header field against the file's real size before
//! allocating anything. The header is read by the event readers' parser,
//! [`chromadvs_io::formats::npy::read_npy_header`], so there is one `.npy` header parser.
//!
//! Format: <https://numpy.org/doc/stable/reference/generated/numpy.lib.format.html>.

use std::fs::File;
use std::io::{Read, Write};
use std::path::Path;

use crate::error::{Error, Result, ResultExt};
use crate::formats::npy::{npy_header_v1, read_npy_header, Lit};
use crate::io::atomic::AtomicFile;

#[cfg(test)]
const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Alignment of the data start, in bytes (the NPY spec asks for 64).
const ALIGN: usize = 64;

/// The header bytes of a version 1.0 `<f4` C-order file with `shape` (written by the event writers'
/// [`npy_header_v1`], so there is one `.npy` header writer); its length is a multiple of 64. `None`
/// when the shape is too long for a 1.0 header.
fn header_v1(shape: &[usize]) -> Option<Vec<u8>> {
    let shape_str = match shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    };
    let out = npy_header_v1("'<f4'", &shape_str)?;
    debug_assert_eq!(out.len() % ALIGN, 0);
    Some(out)
}

/// Writes `data` (C order, row-major) as a little-endian float32 `.npy` file (format 1.0) with
/// `shape`, atomically (via a temporary file): a new file, never replacing one. `data.len()` must equal
/// the product of `shape`.
pub fn write_npy_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| Error::param("npy shape", format!("{shape:?} overflows")))?;
    if count != data.len() {
        return Err(Error::param(
            "npy shape",
            format!(
                "shape {shape:?} has {count} elements but {} values were given",
                data.len()
            ),
        ));
    }
    let Some(header) = header_v1(shape).filter(|h| h.len() <= u16::MAX as usize) else {
        return Err(Error::param(
            "npy shape",
            format!("{shape:?} gives a header too long for .npy 1.0"),
        ));
    };
    let mut f = AtomicFile::create(path, &crate::io::output::Outputs::default())?;
    let io = |e| Error::io(path, e);
    f.write_all(&header).map_err(io)?;
    let mut buf = Vec::with_capacity(4 * data.len().min(1 << 16));
    for chunk in data.chunks(1 << 16) {
        buf.clear();
        for v in chunk {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        f.write_all(&buf).map_err(io)?;
    }
    f.commit()
}

/// A parsed `.npy` header.
pub(crate) struct NpyHeader {
    /// The dtype string, e.g. `<f4`.
    pub descr: String,
    /// Fortran order.
    pub fortran: bool,
    /// The shape.
    pub shape: Vec<usize>,
    /// Byte offset of the data.
    pub data_start: u64,
    /// Length of the file, bytes.
    pub file_len: u64,
}

/// Reads and checks the header of the `.npy` file `f` (at its start) with the one `.npy` header parser,
/// [`chromadvs_io::formats::npy::read_npy_header`]: magic, version (1.0, 2.0, 3.0), header length
/// within the file and dict syntax; then that `descr` is a type string. Errors name `path`; `f` is left
/// at the data.
pub(crate) fn read_header(f: &mut File, path: &Path) -> Result<NpyHeader> {
    let file_len = f.metadata().at(path)?.len();
    let h = read_npy_header(f, file_len, path)?;
    let bad = |problem: String| Error::format(path, "header", problem);
    let descr = match h.descr {
        Lit::Str(s) => s,
        other => return Err(bad(format!("dtype {other:?} is not a plain type string such as '<f4'"))),
    };
    let shape = h
        .shape
        .iter()
        .map(|&d| usize::try_from(d))
        .collect::<std::result::Result<Vec<usize>, _>>()
        .map_err(|_| bad(format!("shape {:?} is too large", h.shape)))?;
    Ok(NpyHeader {
        descr,
        fortran: h.fortran_order,
        shape,
        data_start: h.data_start,
        file_len,
    })
}

/// Reads a `.npy` file of little-endian float32 (`<f4`) or float64 (`<f8`, converted to f32) in
/// C order. Returns (shape, values in C order).
///
/// The header is validated before any data is allocated: magic, version (1.0, 2.0, 3.0), header
/// length within the file, dict syntax, dtype, C order, and that the shape's byte size equals the
/// rest of the file exactly. Errors name the file and the problem.
pub fn read_npy_f32(path: &Path) -> Result<(Vec<usize>, Vec<f32>)> {
    let bad = |place: &str, problem: String| Error::format(path, place, problem);
    let mut f = File::open(path).at(path)?;
    let NpyHeader {
        descr,
        fortran,
        shape,
        data_start,
        file_len,
    } = read_header(&mut f, path)?;
    let item = match descr.as_str() {
        "<f4" => 4u64,
        "<f8" => 8u64,
        other => {
            return Err(bad(
                "header",
                format!("dtype '{other}' is not supported (expected '<f4' or '<f8')"),
            ))
        }
    };
    if fortran {
        return Err(bad(
            "header",
            "Fortran-order arrays are not supported (save in C order)".into(),
        ));
    }
    let count = shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
        .ok_or_else(|| bad("header", format!("shape {shape:?} is too large")))?;
    let data_len = file_len - data_start;
    if count.checked_mul(item) != Some(data_len) {
        return Err(bad(
            "data",
            format!(
                "shape {shape:?} needs {} bytes of data but the file has {data_len}",
                count.saturating_mul(item)
            ),
        ));
    }
    let mut raw = vec![0u8; data_len as usize];
    f.read_exact(&mut raw).at(path)?;
    let values: Vec<f32> = if item == 4 {
        raw.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        raw.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")) as f32)
            .collect()
    };
    Ok((shape, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw_npy(version: (u8, u8), dict: &str, data: &[u8]) -> Vec<u8> {
        let mut v = MAGIC.to_vec();
        v.extend_from_slice(&[version.0, version.1]);
        if version.0 == 1 {
            v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        } else {
            v.extend_from_slice(&(dict.len() as u32).to_le_bytes());
        }
        v.extend_from_slice(dict.as_bytes());
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn round_trip_and_layout() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 1.0).collect();
        write_npy_f32(&p, &[3, 4], &data).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(bytes[10 + hlen - 1], b'\n');
        let h = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
        assert!(
            h.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }"),
            "{h}"
        );
        assert_eq!(bytes.len(), 10 + hlen + 48);
        let (shape, back) = read_npy_f32(&p).unwrap();
        assert_eq!(shape, vec![3, 4]);
        assert_eq!(back, data);
    }

    #[test]
    fn header_is_the_bytes_numpy_writes() {
        // NPY 1.0 as numpy.save writes it: magic, 1.0, the dict's length (u16 LE), the dict, spaces and
        // `\n` up to a multiple of 64 bytes. These four dicts all end up in a 128-byte header (118 after
        // the 10-byte preamble).
        for (shape, literal) in [
            (vec![2, 3], "(2, 3)"),
            (vec![5], "(5,)"),
            (vec![], "()"),
            (vec![346, 260, 3], "(346, 260, 3)"),
        ] {
            let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {literal}, }}");
            let mut want = b"\x93NUMPY\x01\x00\x76\x00".to_vec();
            want.extend_from_slice(dict.as_bytes());
            want.resize(127, b' ');
            want.push(b'\n');
            assert_eq!(header_v1(&shape).unwrap(), want, "{literal}");
            // And the file starts with it.
            let dir = tempfile::tempdir().unwrap();
            let p = dir.path().join("h.npy");
            let n: usize = shape.iter().product();
            write_npy_f32(&p, &shape, &vec![0.25; n]).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert_eq!(&bytes[..128], &want[..], "{literal}");
            assert_eq!(bytes.len(), 128 + 4 * n);
        }
        // A shape whose dict no 16-bit length can hold is refused, not written with a wrapped length.
        let long = vec![1usize; 30_000];
        assert!(header_v1(&long).is_none());
    }

    #[test]
    fn one_and_zero_dimensional_shapes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.npy");
        write_npy_f32(&p, &[5], &[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(read_npy_f32(&p).unwrap(), (vec![5], vec![1.0, 2.0, 3.0, 4.0, 5.0]));
        std::fs::remove_file(&p).unwrap();
        write_npy_f32(&p, &[], &[7.5]).unwrap();
        assert_eq!(read_npy_f32(&p).unwrap(), (vec![], vec![7.5]));
        std::fs::remove_file(&p).unwrap();
        write_npy_f32(&p, &[0, 3], &[]).unwrap();
        assert_eq!(read_npy_f32(&p).unwrap(), (vec![0, 3], vec![]));
    }

    #[test]
    fn wrong_length_is_rejected_on_write() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.npy");
        assert!(write_npy_f32(&p, &[2, 2], &[1.0; 3]).is_err());
        assert!(!p.exists());
    }

    #[test]
    fn reads_f8_and_v2() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npy");
        let data: Vec<u8> = [0.25f64, -3.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let dict = "{\"descr\": \"<f8\", \"fortran_order\": False, \"shape\": (2,)}\n";
        std::fs::write(&p, raw_npy((2, 0), dict, &data)).unwrap();
        assert_eq!(read_npy_f32(&p).unwrap(), (vec![2], vec![0.25, -3.0]));
    }

    #[test]
    fn truncated_file_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.npy");
        write_npy_f32(&p, &[4, 4], &[1.0; 16]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let err = read_npy_f32(&p).unwrap_err().to_string();
        assert!(err.contains("t.npy") && err.contains("needs 64 bytes"), "{err}");
        std::fs::write(&p, &bytes[..40]).unwrap();
        let err = read_npy_f32(&p).unwrap_err().to_string();
        assert!(err.contains("t.npy") && err.contains("header length"), "{err}");
        std::fs::write(&p, &bytes[..5]).unwrap();
        assert!(read_npy_f32(&p).is_err());
    }

    #[test]
    fn hostile_headers_are_rejected_without_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.npy");
        let cases: &[(&str, &str)] = &[
            // A shape claiming exabytes of data in a tiny file.
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (65536, 65536, 1024), }",
                "needs",
            ),
            // Overflowing shape product.
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (18446744073709551615, 18446744073709551615), }",
                "too large",
            ),
            ("{'descr': '>f4', 'fortran_order': False, 'shape': (1,), }", "dtype"),
            ("{'descr': '<i4', 'fortran_order': False, 'shape': (1,), }", "dtype"),
            ("{'descr': '<f4', 'fortran_order': True, 'shape': (1,), }", "Fortran"),
            ("{'descr': '<f4', 'shape': (1,), }", "fortran_order"),
            ("{'descr': '<f4', 'fortran_order': False, 'shape': (1,-2), }", "shape"),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'evil': 'x'}",
                "unexpected key",
            ),
            ("[1, 2, 3]", "'{'"),
            ("{'descr': '<f4", "unterminated"),
        ];
        for (dict, expect) in cases {
            std::fs::write(&p, raw_npy((1, 0), dict, &[0u8; 4])).unwrap();
            let err = read_npy_f32(&p).unwrap_err().to_string();
            assert!(err.contains("h.npy") && err.contains(expect), "{dict}: {err}");
        }
        // Header length pointing far past the end of the file (v2 u32 length).
        let mut v = MAGIC.to_vec();
        v.extend_from_slice(&[2, 0]);
        v.extend_from_slice(&u32::MAX.to_le_bytes());
        v.extend_from_slice(b"{}");
        std::fs::write(&p, &v).unwrap();
        assert!(read_npy_f32(&p).unwrap_err().to_string().contains("header length"));
        // Bad magic and version.
        std::fs::write(&p, b"NOTNUMPYxxxxxxxxxxxx").unwrap();
        assert!(read_npy_f32(&p).unwrap_err().to_string().contains("magic"));
        std::fs::write(&p, raw_npy((9, 9), "{}", &[])).unwrap();
        assert!(read_npy_f32(&p).unwrap_err().to_string().contains("version"));
    }
}
