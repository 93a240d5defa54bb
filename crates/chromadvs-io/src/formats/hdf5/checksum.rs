//! The two checksums HDF5 uses: Jenkins' lookup3 `hashlittle` (initial value 0) over metadata blocks of
//! the 1.8+ format (superblock 2/3, object header 2, fixed and extensible arrays, v2 B-trees), and
//! HDF5's Fletcher-32 variant for the `fletcher32` chunk filter (filter 3).

/// Whether `block` ends in the lookup3 checksum of the bytes before it (4 bytes, little-endian), as
/// every version-2 metadata structure does; a block shorter than 4 bytes does not.
pub(crate) fn ends_in_lookup3(block: &[u8]) -> bool {
    match block.len().checked_sub(4) {
        Some(n) => lookup3(&block[..n]) == crate::bytes::le_u32(block, n),
        None => false,
    }
}

/// Jenkins' lookup3 `hashlittle(key, initval = 0)`, as `H5_checksum_metadata` computes it.
pub(crate) fn lookup3(key: &[u8]) -> u32 {
    #[inline]
    fn mix(a: &mut u32, b: &mut u32, c: &mut u32) {
        *a = a.wrapping_sub(*c);
        *a ^= c.rotate_left(4);
        *c = c.wrapping_add(*b);
        *b = b.wrapping_sub(*a);
        *b ^= a.rotate_left(6);
        *a = a.wrapping_add(*c);
        *c = c.wrapping_sub(*b);
        *c ^= b.rotate_left(8);
        *b = b.wrapping_add(*a);
        *a = a.wrapping_sub(*c);
        *a ^= c.rotate_left(16);
        *c = c.wrapping_add(*b);
        *b = b.wrapping_sub(*a);
        *b ^= a.rotate_left(19);
        *a = a.wrapping_add(*c);
        *c = c.wrapping_sub(*b);
        *c ^= b.rotate_left(4);
        *b = b.wrapping_add(*a);
    }
    #[inline]
    fn fin(a: &mut u32, b: &mut u32, c: &mut u32) {
        *c ^= *b;
        *c = c.wrapping_sub(b.rotate_left(14));
        *a ^= *c;
        *a = a.wrapping_sub(c.rotate_left(11));
        *b ^= *a;
        *b = b.wrapping_sub(a.rotate_left(25));
        *c ^= *b;
        *c = c.wrapping_sub(b.rotate_left(16));
        *a ^= *c;
        *a = a.wrapping_sub(c.rotate_left(4));
        *b ^= *a;
        *b = b.wrapping_sub(a.rotate_left(14));
        *c ^= *b;
        *c = c.wrapping_sub(b.rotate_left(24));
    }
    let word = |k: &[u8]| -> u32 {
        let mut v = 0u32;
        for (i, &byte) in k.iter().enumerate() {
            v |= (byte as u32) << (8 * i);
        }
        v
    };
    let init = 0xdead_beefu32.wrapping_add(key.len() as u32);
    let (mut a, mut b, mut c) = (init, init, init);
    let mut k = key;
    while k.len() > 12 {
        a = a.wrapping_add(word(&k[0..4]));
        b = b.wrapping_add(word(&k[4..8]));
        c = c.wrapping_add(word(&k[8..12]));
        mix(&mut a, &mut b, &mut c);
        k = &k[12..];
    }
    if k.is_empty() {
        return c;
    }
    // The tail (1..=12 bytes) is added as zero-padded little-endian words.
    a = a.wrapping_add(word(&k[..k.len().min(4)]));
    if k.len() > 4 {
        b = b.wrapping_add(word(&k[4..k.len().min(8)]));
    }
    if k.len() > 8 {
        c = c.wrapping_add(word(&k[8..]));
    }
    fin(&mut a, &mut b, &mut c);
    c
}

/// HDF5's Fletcher-32 (`H5_checksum_fletcher32`): 16-bit words read big-endian, a trailing odd byte as
/// the high byte of a last word, sums folded every 360 words.
pub(crate) fn fletcher32(data: &[u8]) -> u32 {
    let mut sum1: u32 = 0;
    let mut sum2: u32 = 0;
    let words = data.chunks_exact(2);
    let rem = words.remainder();
    let mut n = 0;
    for w in words {
        sum1 += ((w[0] as u32) << 8) | w[1] as u32;
        sum2 += sum1;
        n += 1;
        if n == 360 {
            n = 0;
            sum1 = (sum1 & 0xffff) + (sum1 >> 16);
            sum2 = (sum2 & 0xffff) + (sum2 >> 16);
        }
    }
    if n != 0 {
        sum1 = (sum1 & 0xffff) + (sum1 >> 16);
        sum2 = (sum2 & 0xffff) + (sum2 >> 16);
    }
    if let [last] = rem {
        sum1 += (*last as u32) << 8;
        sum2 += sum1;
        sum1 = (sum1 & 0xffff) + (sum1 >> 16);
        sum2 = (sum2 & 0xffff) + (sum2 >> 16);
    }
    sum1 = (sum1 & 0xffff) + (sum1 >> 16);
    sum2 = (sum2 & 0xffff) + (sum2 >> 16);
    (sum2 << 16) | sum1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup3_matches_published_vectors() {
        // Bob Jenkins' driver5 vectors for hashlittle with initval 0.
        assert_eq!(lookup3(b""), 0xdeadbeef);
        assert_eq!(lookup3(b"Four score and seven years ago"), 0x17770551);
    }

    #[test]
    fn lookup3_matches_an_h5py_superblock() {
        // The first 48 bytes of a file h5py 3.16 (HDF5 2.0) wrote with libver='latest': superblock
        // version 3, checksum in the last four bytes.
        let sb: [u8; 48] = [
            0x89, 0x48, 0x44, 0x46, 0x0d, 0x0a, 0x1a, 0x0a, 0x03, 0x08, 0x08, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff,
            0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x60, 0x08, 0, 0, 0, 0, 0, 0, 0x30, 0, 0, 0, 0, 0, 0, 0, 0x24, 0x8e,
            0x74, 0xa6,
        ];
        assert_eq!(lookup3(&sb[..44]), u32::from_le_bytes([sb[44], sb[45], sb[46], sb[47]]));
    }

    #[test]
    fn fletcher32_small_cases() {
        // Two big-endian words 0x0102, 0x0304: sum1 = 0x0406, sum2 = 0x0102 + 0x0406.
        assert_eq!(fletcher32(&[1, 2, 3, 4]), (0x0508 << 16) | 0x0406);
        // An odd byte counts as the high byte of a word.
        assert_eq!(fletcher32(&[1, 2, 3]), ((0x0102 + 0x0402) << 16) | 0x0402);
        assert_eq!(fletcher32(&[]), 0);
    }
}
