//! Little-endian (and the odd big-endian) reads for the binary decoders: fixed-offset reads from a slice
//! whose length the caller has checked, a checked read that says `None` past the end, and [`ByteCursor`],
//! a bounded forward cursor. Each format keeps its own error words: a `None` here becomes that format's
//! "truncated" error, with its file, place and kind.

/// `N` bytes at `at`, or `None` when they run past the end of `b` (never panics, even on overflow).
#[inline(always)]
pub(crate) fn array<const N: usize>(b: &[u8], at: usize) -> Option<[u8; N]> {
    let s = b.get(at..at.checked_add(N)?)?;
    let mut a = [0u8; N];
    a.copy_from_slice(s);
    Some(a)
}

/// The `N` bytes at `at` of a slice the caller has checked holds them.
///
/// # Panics
/// When `b` is shorter than `at + N`: a decoder's bug, not bad input.
#[inline(always)]
fn fixed<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    b[at..at + N].try_into().expect("the caller checked the length")
}

macro_rules! fixed_reads {
    ($($(#[$doc:meta])* $name:ident => $t:ty, $from:ident;)*) => {$(
        $(#[$doc])*
        #[inline(always)]
        pub(crate) fn $name(b: &[u8], at: usize) -> $t {
            <$t>::$from(fixed(b, at))
        }
    )*};
}

fixed_reads! {
    /// A little-endian `u16` at `at` (checked length; see [`fixed`]).
    le_u16 => u16, from_le_bytes;
    /// A little-endian `u32` at `at` (checked length).
    le_u32 => u32, from_le_bytes;
    /// A little-endian `u64` at `at` (checked length).
    le_u64 => u64, from_le_bytes;
    /// A little-endian `i16` at `at` (checked length).
    le_i16 => i16, from_le_bytes;
    /// A little-endian `i32` at `at` (checked length).
    le_i32 => i32, from_le_bytes;
    /// A little-endian `i64` at `at` (checked length).
    le_i64 => i64, from_le_bytes;
    /// A big-endian `u32` at `at` (checked length; AEDAT 2.0 records).
    be_u32 => u32, from_be_bytes;
}

/// A bounded little-endian reader over one block of bytes: every read checks the bytes left and says
/// `None` rather than reading past the end.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ByteCursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> ByteCursor<'a> {
    /// A cursor at the start of `buf`.
    pub(crate) fn new(buf: &'a [u8]) -> ByteCursor<'a> {
        ByteCursor { buf, pos: 0 }
    }

    /// Position of the next byte within the block.
    pub(crate) fn pos(&self) -> usize {
        self.pos
    }

    /// Bytes left.
    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Moves to `pos` within the block; `None` (and no move) past its end.
    pub(crate) fn seek(&mut self, pos: usize) -> Option<()> {
        (pos <= self.buf.len()).then(|| self.pos = pos)
    }

    /// The next `n` bytes; `None` (and no move) when fewer are left.
    pub(crate) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.remaining() {
            return None;
        }
        let b = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Some(b)
    }

    /// An unsigned little-endian integer of `n` bytes (0 to 8; bytes past the 8th are read and ignored).
    pub(crate) fn uint(&mut self, n: usize) -> Option<u64> {
        let b = self.take(n)?;
        Some(
            b.iter()
                .take(8)
                .enumerate()
                .fold(0u64, |v, (i, &x)| v | (x as u64) << (8 * i)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_reads_follow_byte_order() {
        let b = [0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09];
        // Little-endian: the first byte is the least significant.
        assert_eq!(le_u16(&b, 1), 0x0302);
        assert_eq!(le_u32(&b, 0), 0x0403_0201);
        assert_eq!(le_u64(&b, 1), 0x0908_0706_0504_0302);
        assert_eq!(be_u32(&b, 0), 0x0102_0304);
        assert_eq!(le_i16(&[0xFE, 0xFF], 0), -2);
        assert_eq!(le_i32(&[0xFF, 0xFF, 0xFF, 0x80], 0), i32::MIN + 0x00FF_FFFF);
        assert_eq!(le_i64(&[0xFF; 8], 0), -1);
    }

    #[test]
    fn checked_reads_stop_at_the_end() {
        let b = [1u8, 2, 3, 4];
        assert_eq!(array::<4>(&b, 0), Some([1, 2, 3, 4]));
        assert_eq!(array::<2>(&b, 3), None);
        assert_eq!(array::<1>(&b, usize::MAX), None, "no overflow");
        let mut c = ByteCursor::new(&b);
        assert_eq!(c.uint(3), Some(0x03_0201));
        assert_eq!((c.pos(), c.remaining()), (3, 1));
        assert_eq!(c.take(2), None);
        assert_eq!(c.pos(), 3, "a failed read does not move");
        assert_eq!(c.seek(5), None);
        assert_eq!(c.seek(4), Some(()));
        assert_eq!(c.take(0), Some(&[][..]));
        assert_eq!(c.uint(1), None);
        let mut wide = ByteCursor::new(&[0xFF; 10]);
        assert_eq!(wide.uint(10), Some(u64::MAX), "bytes past the 8th ignored");
        assert_eq!(wide.remaining(), 0);
    }
}
