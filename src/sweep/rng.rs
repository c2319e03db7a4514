//! The sweep's random numbers: a small generator written out here, so a
//! world's values depend only on (spec seed, class, world index) and never
//! on a crate's version, the platform, the thread count or the shard.

/// SplitMix64 (Steele, Lea, Flood 2014): 64 bits of state, passes BigCrush,
/// and its output is fixed by its definition.
#[derive(Debug, Clone)]
pub struct SweepRng {
    state: u64,
}

impl SweepRng {
    pub fn new(seed: u64) -> Self {
        SweepRng { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.state)
    }

    /// Uniform in [0, 1): the top 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in (0, 1], for logarithms.
    pub fn next_f64_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller; one value per call, so a draw's place
    /// in the stream never depends on an earlier call's parity).
    pub fn next_normal(&mut self) -> f64 {
        let u1 = self.next_f64_open0();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// SplitMix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a of a name: a class's part of its worlds' seeds.
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The seed of one world: a function of the spec's seed, the class's name
/// and the world's index only.
pub fn world_seed(spec_seed: u64, class: &str, world: u64) -> u64 {
    mix(mix(spec_seed ^ fnv1a(class)).wrapping_add(mix(world.wrapping_add(0x5EED))))
}

/// A world's stream for one named draw (a parameter, an event).
pub fn stream(world_seed: u64, name: &str) -> SweepRng {
    SweepRng::new(mix(world_seed ^ fnv1a(name)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64's published reference values for seed 1234567.
    #[test]
    fn splitmix_reference_values() {
        let mut r = SweepRng::new(1_234_567);
        assert_eq!(r.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(r.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(r.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn world_seeds_differ_by_class_world_and_seed() {
        let a = world_seed(1, "rtk", 0);
        assert_eq!(a, world_seed(1, "rtk", 0));
        assert_ne!(a, world_seed(1, "rtk", 1));
        assert_ne!(a, world_seed(1, "gnss", 0));
        assert_ne!(a, world_seed(2, "rtk", 0));
    }

    #[test]
    fn unit_draws_stay_in_their_intervals_and_average_a_half() {
        let mut r = SweepRng::new(7);
        let mut sum = 0.0;
        for _ in 0..100_000 {
            let x = r.next_f64();
            assert!((0.0..1.0).contains(&x));
            let y = r.next_f64_open0();
            assert!(y > 0.0 && y <= 1.0);
            sum += x;
        }
        assert!((sum / 100_000.0 - 0.5).abs() < 0.005, "{}", sum / 1e5);
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut r = SweepRng::new(11);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.next_normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
    }
}
