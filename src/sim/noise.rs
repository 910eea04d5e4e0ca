//! Deterministic randomness for the simulator: a small seeded generator
//! (wyrand), stream derivation so that every camera and frame draws from
//! its own stream (parallel rendering stays reproducible), and a Gaussian
//! table for per-pixel sensor noise.
//!
//! Contract: the same seed gives the same numbers on every platform; no
//! global state.

/// Mixes a seed with stream labels into an independent stream seed
/// (splitmix64 finaliser over each label).
pub fn stream_seed(seed: u64, labels: &[u64]) -> u64 {
    let mut h = splitmix(seed ^ 0x6e61_6469_7273_696d); // "nadirsim"
    for &label in labels {
        h = splitmix(h ^ splitmix(label.wrapping_add(0x9e37_79b9_7f4a_7c15)));
    }
    h
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// wyrand: 64 bits of state, fast, good enough statistics for noise.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator for one stream.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0xa076_1d64_78bd_642f);
        let t = (self.state as u128).wrapping_mul((self.state ^ 0xe703_7ed1_a0b4_28db) as u128);
        ((t >> 64) ^ t) as u64
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Bits of table index per noise sample.
const TABLE_BITS: u32 = 12;

/// A table of Gaussian samples scaled by sigma: five per-pixel noise
/// values come out of one 64-bit draw, ten times cheaper than Box-Muller
/// per pixel. The table is the standard normal's quantiles at 4096
/// equally spaced probabilities, so its distribution is exact to the
/// table's resolution.
#[derive(Debug, Clone)]
pub struct GaussianTable {
    values: Vec<f32>,
}

impl GaussianTable {
    /// Samples of N(0, sigma^2).
    pub fn new(sigma: f64) -> Self {
        let n = 1usize << TABLE_BITS;
        let values =
            (0..n).map(|i| (sigma * normal_quantile((i as f64 + 0.5) / n as f64)) as f32).collect();
        Self { values }
    }

    /// Fills `out` with noise samples from `rng`.
    pub fn fill(&self, rng: &mut Rng, out: &mut [f32]) {
        let mask = (1u64 << TABLE_BITS) - 1;
        for chunk in out.chunks_mut(5) {
            let mut bits = rng.next_u64();
            for value in chunk {
                *value = self.values[(bits & mask) as usize];
                bits >>= TABLE_BITS;
            }
        }
    }
}

/// The standard normal quantile (Acklam's rational approximation, relative
/// error below 1.2e-9).
// The coefficients are quoted as published.
#[allow(clippy::excessive_precision)]
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] =
        [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| Rng::new(stream_seed(7, &[1, 2])).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let seeds = [
            stream_seed(7, &[1, 2]),
            stream_seed(7, &[2, 1]),
            stream_seed(8, &[1, 2]),
            stream_seed(7, &[1, 3]),
        ];
        for i in 0..seeds.len() {
            for j in i + 1..seeds.len() {
                assert_ne!(seeds[i], seeds[j]);
            }
        }
    }

    #[test]
    fn gaussian_table_has_the_requested_sigma() {
        let table = GaussianTable::new(2.5);
        let mut rng = Rng::new(3);
        let mut samples = vec![0.0f32; 200_000];
        table.fill(&mut rng, &mut samples);
        let n = samples.len() as f64;
        let mean = samples.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = samples.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var.sqrt() - 2.5).abs() < 0.05, "sigma {}", var.sqrt());
    }

    #[test]
    fn quantile_matches_known_values() {
        for (p, z) in
            [(0.5, 0.0), (0.975, 1.959_963_985), (0.001, -3.090_232_306), (0.8413447461, 1.0)]
        {
            assert!((normal_quantile(p) - z).abs() < 1e-6, "{p}");
        }
    }

    #[test]
    fn box_muller_is_standard_normal() {
        let mut rng = Rng::new(11);
        let samples: Vec<f64> = (0..100_000).map(|_| rng.gaussian()).collect();
        let mean = samples.iter().sum::<f64>() / 1e5;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 1e5;
        assert!(mean.abs() < 0.02 && (var - 1.0).abs() < 0.03, "{mean} {var}");
    }
}
