//! Seeded pseudo-random numbers and hashing with fixed, platform-independent output.
//!
//! The generator is SplitMix64 (Steele, Lea and Flood, 2014): tiny, fast and fully specified, so a
//! seed gives the same stream on every machine and with every compiler.

/// A SplitMix64 generator. The same seed always gives the same stream.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
}

/// Mixes a 64-bit value into a well-distributed 64-bit hash (the SplitMix64 finaliser).
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed` and a stream label, so that sub-systems (path, texture, noise) draw
    /// independent streams from one user seed.
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng {
            state: mix64(seed ^ mix64(stream.wrapping_add(0x9e37_79b9_7f4a_7c15))),
        }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    /// A uniform value in [0, 1) with 53 random bits.
    #[inline]
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform value in [lo, hi).
    #[inline]
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }

    /// A uniform value in [-a, a).
    #[inline]
    pub fn sym(&mut self, a: f64) -> f64 {
        self.range(-a, a)
    }

    /// Three approximately standard-normal values from one draw (each the sum of three 7-bit
    /// uniforms, scaled to unit variance; bounded to about +-3), for per-pixel sensor noise.
    #[inline]
    pub fn gauss3(&mut self) -> [f32; 3] {
        let r = self.next_u64();
        let mut out = [0f32; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let b = r >> (21 * k);
            let s = (b & 127) + ((b >> 7) & 127) + ((b >> 14) & 127);
            // Mean 190.5, variance 3 * (128^2 - 1) / 12.
            *o = (s as f32 - 190.5) * (1.0 / 63.998_05);
        }
        out
    }

    /// A uniform index in [0, n) (n > 0).
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }
}

/// 64-bit FNV-1a hash of a byte string: a stable fingerprint for golden tests.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Continues an FNV-1a hash `h` over more bytes.
pub fn fnv1a64_continue(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = Rng::new(7, 1);
        let mut b = Rng::new(7, 1);
        let mut c = Rng::new(7, 2);
        let va: Vec<u64> = (0..8).map(|_| a.next_u64()).collect();
        let vb: Vec<u64> = (0..8).map(|_| b.next_u64()).collect();
        let vc: Vec<u64> = (0..8).map(|_| c.next_u64()).collect();
        assert_eq!(va, vb);
        assert_ne!(va, vc);
    }

    #[test]
    fn gauss_has_unit_variance() {
        let mut r = Rng::new(1, 0);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).flat_map(|_| r.gauss3()).map(|v| v as f64).collect();
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "var {var}");
    }

    #[test]
    fn fnv_known_value() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
