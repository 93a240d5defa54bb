//! Decoder robustness: a deterministic mutator and a checked full decode, shared by the corruption tests
//! in `cargo test` and the stable-Rust fuzzer (`cargo run --release --example fuzz_decoders`).
//!
//! A decoder passes when, for any bytes, it either returns an error or returns events that all lie on the
//! sensor it reports — and never panics, hangs or allocates without bound.

use super::{open_input, EventSource, Input, SourceOptions};
use crate::error::ErrorKind;
use crate::event::EventBatch;

/// SplitMix64's finaliser (the simulator's `simulate::rng::mix64`, repeated here so the IO crate does
/// not depend on the simulator).
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A small counter-based random generator (splitmix64), so a seed reproduces a run exactly.
#[derive(Clone, Debug)]
pub struct Mutator {
    state: u64,
}

impl Mutator {
    /// A mutator seeded with `seed`.
    pub fn new(seed: u64) -> Mutator {
        Mutator { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.state)
    }

    /// A number in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// A mutated copy of `input`: one to eight edits, each a bit flip, an interesting byte or 32-bit value
    /// (0, −1, 2^31, a size near the file length), a truncation, a duplicated or deleted span, or random bytes.
    pub fn mutate(&mut self, input: &[u8]) -> Vec<u8> {
        let mut b = input.to_vec();
        let edits = 1 + self.below(8);
        for _ in 0..edits {
            if b.is_empty() {
                b.push(self.next_u64() as u8);
                continue;
            }
            let at = self.below(b.len());
            match self.below(8) {
                0 | 1 => b[at] ^= 1 << self.below(8),
                2 => b[at] = [0u8, 0xFF, 0x7F, 0x80, 0x01, 0x25][self.below(6)],
                3 => {
                    let len = b.len() as u32;
                    let v: u32 = [0, u32::MAX, 1 << 31, 0x7FFF_FFFF, len, len.wrapping_add(1), 1 << 20][self.below(7)];
                    let bytes = if self.below(2) == 0 {
                        v.to_le_bytes()
                    } else {
                        v.to_be_bytes()
                    };
                    for (k, &x) in bytes.iter().enumerate() {
                        if at + k < b.len() {
                            b[at + k] = x;
                        }
                    }
                }
                4 => b.truncate(at),
                5 => {
                    let n = 1 + self.below(64.min(b.len() - at));
                    let span: Vec<u8> = b[at..at + n].to_vec();
                    let to = self.below(b.len());
                    b.splice(to..to, span);
                }
                6 => {
                    let n = 1 + self.below(64.min(b.len() - at));
                    b.drain(at..at + n);
                }
                _ => {
                    let n = 1 + self.below(16);
                    for k in 0..n {
                        if at + k < b.len() {
                            b[at + k] = self.next_u64() as u8;
                        }
                    }
                }
            }
        }
        b
    }
}

/// What one checked decode gave.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The whole stream decoded: this many events, all on the sensor.
    Events(u64),
    /// The decoder reported an error (the expected result for most corrupt input): its kind (a cut
    /// file, corruption, an unsupported feature, or a size the run's budget refused) and message.
    Error(ErrorKind, String),
}

/// Decodes `bytes` completely (as file `name`, so detection by extension works) and checks every event lies on
/// the sensor the source reports. Returns `Err` with a description when the decoder breaks its contract
/// (an off-sensor event, a batch larger than asked, an empty read that is not the end); a panic propagates.
pub fn checked_decode(name: &str, bytes: Vec<u8>, opts: &SourceOptions) -> Result<Outcome, String> {
    let mut src: Box<dyn EventSource> = match open_input(Input::from_bytes(name, bytes), opts) {
        Ok(s) => s,
        Err(e) => return Ok(Outcome::Error(e.kind(), e.to_string())),
    };
    let (w, h) = (src.info().width, src.info().height);
    if w == 0 || h == 0 {
        return Err(format!("{name}: source reports a {w}x{h} sensor"));
    }
    let mut batch = EventBatch::with_capacity(4096);
    let mut total = 0u64;
    loop {
        batch.clear();
        let n = match src.read_batch(&mut batch, 4096) {
            Ok(n) => n,
            Err(e) => return Ok(Outcome::Error(e.kind(), e.to_string())),
        };
        if n != batch.len() {
            return Err(format!("{name}: read_batch said {n} but appended {}", batch.len()));
        }
        if n > 4096 {
            return Err(format!(
                "{name}: read_batch appended {n} events, more than the 4096 asked"
            ));
        }
        if n == 0 {
            break;
        }
        for i in 0..n {
            if batch.x[i] as usize >= w || batch.y[i] as usize >= h {
                return Err(format!(
                    "{name}: event {} at x={}, y={} outside the {w}x{h} sensor",
                    total + i as u64,
                    batch.x[i],
                    batch.y[i]
                ));
            }
        }
        total += n as u64;
        let _ = src.take_frames();
    }
    Ok(Outcome::Events(total))
}
