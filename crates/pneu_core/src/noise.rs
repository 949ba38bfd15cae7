//! Sensor noise: a small, fast, exactly reproducible pseudo-random generator whose state
//! lives in the plant state (so a checkpoint resumes the same noise sequence), and the
//! sensor model of the high-fidelity plant built on it.

/// The sensors' pseudo-random generator: xoshiro256** (Blackman & Vigna 2018) seeded by
/// splitmix64, with Box-Muller normals. Small, fast and exactly reproducible; its state
/// is part of [`crate::plant::hifi::HiFiState`] so that a cloned (checkpointed) state resumes the same
/// noise sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorRng {
    s: [u64; 4],
}

impl SensorRng {
    /// The generator seeded with `seed` (four splitmix64 outputs fill the state, which is
    /// therefore never all zero).
    pub fn from_seed(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Self {
            s: [next(), next(), next(), next()],
        }
    }

    /// The raw 256-bit state (for byte checkpoints).
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// A generator from a raw state; an all-zero state (a fixed point) is refused.
    pub fn from_state(s: [u64; 4]) -> Option<Self> {
        (s != [0; 4]).then_some(Self { s })
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let [s0, s1, s2, s3] = &mut self.s;
        let result = s1.wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = *s1 << 17;
        *s2 ^= *s0;
        *s3 ^= *s1;
        *s1 ^= *s2;
        *s0 ^= *s3;
        *s2 ^= t;
        *s3 = s3.rotate_left(45);
        result
    }

    /// Uniform in (0, 1], 53 bits.
    #[inline]
    pub fn next_unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// Two independent standard normal numbers (Box-Muller).
    #[inline]
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let r = (-2.0 * self.next_unit().ln()).sqrt();
        let theta = std::f64::consts::TAU * self.next_unit();
        (r * theta.cos(), r * theta.sin())
    }
}

/// Sensors of the high-fidelity plant: the position with Gaussian noise, then quantized to
/// multiples of `x_quantum`; the valve pressure with Gaussian noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Position noise, standard deviation, m.
    pub x_noise: f64,
    /// Position resolution, m (0: not quantized).
    pub x_quantum: f64,
    /// Pressure noise, standard deviation, Pa.
    pub p_noise: f64,
}

impl SensorModel {
    /// The readings `(x, p_v)` of the true values. Each call draws one Box-Muller pair from
    /// `rng` (also when the noise is off, so that the sequence does not depend on the
    /// options).
    #[inline]
    pub fn read(&self, rng: &mut SensorRng, x: f64, p_v: f64) -> (f64, f64) {
        let (n_x, n_p) = rng.normal_pair();
        let x = x + self.x_noise * n_x;
        let x = if self.x_quantum > 0.0 {
            self.x_quantum * (x / self.x_quantum).round()
        } else {
            x
        };
        (x, p_v + self.p_noise * n_p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_reference_sequence() {
        // The reference xoshiro256** from state [1, 2, 3, 4] (Blackman & Vigna's C code).
        let mut r = SensorRng::from_state([1, 2, 3, 4]).unwrap();
        let got: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(got, [11520, 0, 1509978240, 1215971899390074240]);
        assert!(SensorRng::from_state([0; 4]).is_none());
    }

    #[test]
    fn gaussian_statistics() {
        let mut r = SensorRng::from_seed(7);
        let n = 20_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n / 2 {
            let (a, b) = r.normal_pair();
            s1 += a + b;
            s2 += a * a + b * b;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // Standard errors: 1/sqrt(n) = 0.007 for the mean, sqrt(2/n) = 0.01 for the variance.
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn quantized_noiseless_reading() {
        let s = SensorModel {
            x_noise: 0.0,
            x_quantum: 1e-3,
            p_noise: 0.0,
        };
        let mut r = SensorRng::from_seed(1);
        for (x, want) in [(0.0123, 12.0), (-0.0127, -13.0)] {
            let (got, p) = s.read(&mut r, x, 3e5);
            assert_eq!((got / 1e-3, p), (want, 3e5));
        }
    }
}
