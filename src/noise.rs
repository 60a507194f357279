//! The noise streams: every random draw of a run comes from the scenario's seed on a stream of
//! its own (ChaCha8's stream parameter), so the sources are independent of each other (adding
//! lidar noise does not change the encoders' noise, nor FastSLAM's draws) and each run is
//! reproducible from its seed alone. [`Stream`] is the one registry of them: a new source takes
//! a new number here, and a number is never reused (logs and results depend on them).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The sources of random draws, each on its own stream of the seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// `scenarios export-mjcf`'s lidar (its draws are never used: the export casts no ray).
    Export = 0,
    /// The wheel encoders' slip and tick noise (`hw::encoders`).
    Encoders = 1,
    /// The lidar's range noise and dropouts (`hw::lidar`).
    Lidar = 2,
    /// FastSLAM 2.0's draws (`slam::fastslam`: proposals and resampling), on `[estimator]
    /// seed` when it is given.
    FastSlam = 3,
    /// The IMU's noise and biases (`hw::imu`).
    Imu = 4,
}

/// A generator for one source: `seed` picks the sequence, `stream` the source.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_of_one_seed_are_independent_and_a_seed_repeats_its_draws() {
        let draws = |seed, stream| -> Vec<u64> {
            let mut r = rng(seed, stream);
            (0..64).map(|_| r.random()).collect()
        };
        let all = [
            Stream::Export,
            Stream::Encoders,
            Stream::Lidar,
            Stream::FastSlam,
            Stream::Imu,
        ];
        for (i, a) in all.iter().enumerate() {
            assert_eq!(draws(7, *a), draws(7, *a), "{a:?} repeats");
            for b in &all[i + 1..] {
                // 64 draws of 64 bits: two streams sharing one value would be a 2^-52 chance.
                let (x, y) = (draws(7, *a), draws(7, *b));
                assert!(x.iter().all(|v| !y.contains(v)), "{a:?} and {b:?} share draws");
            }
        }
        assert_ne!(draws(7, Stream::Lidar), draws(8, Stream::Lidar));
    }
}
