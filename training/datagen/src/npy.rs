//! `.npy` writers for the two arrays of a sequence (NumPy format 1.0, little-endian, C order).

use half::f16;
use std::io::Write;
use std::path::Path;

fn header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let tuple = if dims.len() == 1 {
        format!("{},", dims[0])
    } else {
        dims.join(", ")
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({tuple}), }}");
    // Magic (6) + version (2) + length (2) + dict + newline, padded to a multiple of 64.
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    h.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h
}

fn write(path: &Path, head: Vec<u8>, body: &[u8]) -> Result<(), String> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?);
    f.write_all(&head)
        .and_then(|_| f.write_all(body))
        .and_then(|_| f.flush())
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Writes `data` as float16.
pub fn write_f16(path: &Path, shape: &[usize], data: &[f32]) -> Result<(), String> {
    let body: Vec<u8> = data.iter().flat_map(|&v| f16::from_f32(v).to_le_bytes()).collect();
    write(path, header("<f2", shape), &body)
}

/// Writes `data` as uint8.
pub fn write_u8(path: &Path, shape: &[usize], data: &[u8]) -> Result<(), String> {
    write(path, header("|u1", shape), data)
}
