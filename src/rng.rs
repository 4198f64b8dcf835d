//! A seeded, portable pseudo-random generator (xoshiro256**, seeded by
//! SplitMix64): the same seed gives the same bits on every machine.
//! Every random draw in sailtow comes from one of these, seeded from the
//! scenario.

/// xoshiro256** (Blackman & Vigna).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed`.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        Self { s: [splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x)] }
    }

    /// An independent stream for (seed, stream), e.g. one per sail.
    #[must_use]
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mut x = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Self::new(splitmix64(&mut x))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let r = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        r
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller; one draw per call, no cached pair so a
    /// stream's position depends only on the number of calls).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A point uniform in the disc of radius `r` in the x–y plane.
    pub fn in_disc(&mut self, r: f64) -> [f64; 3] {
        let rho = r * self.uniform().sqrt();
        let phi = std::f64::consts::TAU * self.uniform();
        [rho * phi.cos(), rho * phi.sin(), 0.0]
    }

    /// A point uniform in the ball of radius `r`.
    pub fn in_ball(&mut self, r: f64) -> [f64; 3] {
        loop {
            let p = [self.uniform_in(-1.0, 1.0), self.uniform_in(-1.0, 1.0), self.uniform_in(-1.0, 1.0)];
            let n2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            if n2 <= 1.0 {
                return [r * p[0], r * p[1], r * p[2]];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_bits_other_seed_other_bits() {
        let a: Vec<u64> = (0..5).scan(Rng::new(7), |r, _| Some(r.next_u64())).collect();
        let b: Vec<u64> = (0..5).scan(Rng::new(7), |r, _| Some(r.next_u64())).collect();
        let c: Vec<u64> = (0..5).scan(Rng::new(8), |r, _| Some(r.next_u64())).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_and_normal_moments() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let u: Vec<f64> = (0..n).map(|_| r.uniform()).collect();
        let mean = u.iter().sum::<f64>() / n as f64;
        let var = u.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // Standard errors: 1/√(12n) ≈ 6.5e-4 for the mean.
        assert!((mean - 0.5).abs() < 4e-3 && (var - 1.0 / 12.0).abs() < 2e-3);
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let g: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let m = g.iter().sum::<f64>() / n as f64;
        let v = g.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64;
        assert!(m.abs() < 1e-2 && (v - 1.0).abs() < 2e-2, "mean {m} var {v}");
    }

    #[test]
    fn disc_and_ball_stay_inside() {
        let mut r = Rng::new(3);
        for _ in 0..1000 {
            let d = r.in_disc(10.0);
            assert!(d[0].hypot(d[1]) <= 10.0 && d[2] == 0.0);
            let b = r.in_ball(10.0);
            assert!((b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt() <= 10.0);
        }
    }
}
