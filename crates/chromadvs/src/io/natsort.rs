//! Natural ("human") ordering of file names: runs of ASCII digits compare by numeric value, so
//! `frame2.png` sorts before `frame10.png`. Used to order image folders.

use std::cmp::Ordering;
use std::path::PathBuf;

/// Compares two strings naturally: runs of ASCII digits are compared as numbers (of any length, no
/// overflow), everything else character by character.
///
/// Ties between numerically equal digit runs (`007` vs `7`) are broken by the run with fewer
/// leading zeros first, and a final plain comparison keeps the order total and consistent with
/// equality (`natural_cmp(a, b) == Equal` only when `a == b`).
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (ab, bb) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    let mut zeros_tiebreak = Ordering::Equal;
    while i < ab.len() && j < bb.len() {
        if ab[i].is_ascii_digit() && bb[j].is_ascii_digit() {
            let si = i;
            while i < ab.len() && ab[i].is_ascii_digit() {
                i += 1;
            }
            let sj = j;
            while j < bb.len() && bb[j].is_ascii_digit() {
                j += 1;
            }
            let ra = &ab[si..i];
            let rb = &bb[sj..j];
            let za = ra.iter().take_while(|&&c| c == b'0').count();
            let zb = rb.iter().take_while(|&&c| c == b'0').count();
            let (na, nb) = (&ra[za..], &rb[zb..]);
            let ord = na.len().cmp(&nb.len()).then_with(|| na.cmp(nb));
            if ord != Ordering::Equal {
                return ord;
            }
            if zeros_tiebreak == Ordering::Equal {
                zeros_tiebreak = za.cmp(&zb);
            }
        } else {
            // Compare one (possibly multi-byte) character; UTF-8 byte order equals code point order.
            let ca = a[i..].chars().next().unwrap_or('\0');
            let cb = b[j..].chars().next().unwrap_or('\0');
            match ca.cmp(&cb) {
                Ordering::Equal => {
                    i += ca.len_utf8();
                    j += cb.len_utf8();
                }
                ord => return ord,
            }
        }
    }
    // The shorter remainder (a prefix) comes first.
    (ab.len() - i)
        .cmp(&(bb.len() - j))
        .then(zeros_tiebreak)
        .then_with(|| a.cmp(b))
}

/// Sorts paths in place by the natural order of their file names (the last path component),
/// falling back to the whole path for equal names.
pub fn sort_natural(paths: &mut [PathBuf]) {
    paths.sort_by(|a, b| {
        let na = a.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
        let nb = b.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
        natural_cmp(&na, &nb).then_with(|| a.cmp(b))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digits_compare_numerically() {
        assert_eq!(natural_cmp("frame2", "frame10"), Ordering::Less);
        assert_eq!(natural_cmp("frame10", "frame2"), Ordering::Greater);
        assert_eq!(natural_cmp("frame10", "frame10"), Ordering::Equal);
        assert_eq!(natural_cmp("a", "b"), Ordering::Less);
        assert_eq!(natural_cmp("img", "img1"), Ordering::Less);
        assert_eq!(natural_cmp("x9y", "x10a"), Ordering::Less);
        assert_eq!(natural_cmp("x10a", "x10b"), Ordering::Less);
    }

    #[test]
    fn huge_numbers_do_not_overflow() {
        let a = "f99999999999999999999999999999.png";
        let b = "f100000000000000000000000000000.png";
        assert_eq!(natural_cmp(a, b), Ordering::Less);
    }

    #[test]
    fn leading_zeros_are_total_order() {
        assert_eq!(natural_cmp("7", "007"), Ordering::Less);
        assert_eq!(natural_cmp("007", "7"), Ordering::Greater);
        assert_eq!(natural_cmp("0008", "9"), Ordering::Less);
    }

    #[test]
    fn sorts_paths_by_file_name() {
        let mut v: Vec<PathBuf> = ["d/frame10.png", "d/frame2.png", "d/frame1.png", "d/frame0002b.png"]
            .iter()
            .map(PathBuf::from)
            .collect();
        sort_natural(&mut v);
        let names: Vec<_> = v.iter().map(|p| p.to_str().unwrap()).collect();
        assert_eq!(
            names,
            ["d/frame1.png", "d/frame2.png", "d/frame0002b.png", "d/frame10.png"]
        );
    }
}
