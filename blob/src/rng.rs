//! [`Rng`]: the seeded generator of the tests, benchmarks and test data of every crate, so that
//! they need no extra dependency and draw the same inputs on every run and machine.
//!
//! Two fully specified streams, both kept because committed digests depend on them:
//! - [`Rng::new`]: xorshift64* (Vigna, 2016) over a seed spread by a multiplication; the
//!   cross-crate suites' generator, whose stream `tests/data/numpy_digests.txt` records.
//! - [`Rng::xorshift`]: plain xorshift64 with shifts 13, 7, 17 (Marsaglia, 2003) from the state
//!   given; the kernel, parser and robustness tests' generator, whose stream the golden network
//!   run (`tests/data/network_golden.txt`) records.

/// Which recurrence an [`Rng`] steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stream {
    /// xorshift64*: shifts 12, 25, 27, then a multiplication of the output.
    Star,
    /// xorshift64: shifts 13, 7, 17, the state itself as the output.
    Plain,
}

/// A small seeded pseudo-random generator (see the [module](self) for its two streams). Not for
/// cryptography.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    stream: Stream,
}

impl Rng {
    /// The xorshift64* stream of `seed` (any seed, 0 included).
    pub fn new(seed: u64) -> Rng {
        Rng { state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1, stream: Stream::Star }
    }

    /// The plain xorshift64 stream started at `state` as given; a zero state stays zero forever,
    /// so pass a nonzero one.
    pub fn xorshift(state: u64) -> Rng {
        Rng { state, stream: Stream::Plain }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.state;
        match self.stream {
            Stream::Star => {
                *s ^= *s >> 12;
                *s ^= *s << 25;
                *s ^= *s >> 27;
                s.wrapping_mul(0x2545_F491_4F6C_DD1D)
            }
            Stream::Plain => {
                *s ^= *s << 13;
                *s ^= *s >> 7;
                *s ^= *s << 17;
                *s
            }
        }
    }

    /// A uniform value in [0, 1) (24 random bits).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A uniform byte (the top 8 bits).
    pub fn byte(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }

    /// A value in `0..n` (the next value modulo `n`; 0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// A value in `lo..=hi` (the next value modulo the range's length); `lo <= hi`.
    pub fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next_u64() % (hi - lo + 1) as u64) as i64
    }

    /// One element of `v` (not empty), chosen with [`Rng::below`].
    pub fn pick<T: Copy>(&mut self, v: &[T]) -> T {
        v[self.below(v.len())]
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    #[test]
    fn streams_are_the_documented_recurrences() {
        // xorshift64 from 1: 1 ^ 1 << 13 = 0x2001, ^ >> 7 = 0x2041, ^ << 17 = 0x4082_2041.
        assert_eq!(Rng::xorshift(1).next_u64(), 0x4082_2041);
        // xorshift64* from the spread seed 0 (state 1).
        let mut s = 1u64;
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        assert_eq!(Rng::new(0).next_u64(), s.wrapping_mul(0x2545_F491_4F6C_DD1D));
        let mut r = Rng::xorshift(7);
        for _ in 0..1000 {
            assert!(r.below(10) < 10 && (-3..=3).contains(&r.range(-3, 3)) && r.unit() < 1.0);
        }
        assert_eq!(r.below(0), 0);
    }
}
