//! Seeded random streams: every random consumer of the simulator draws from its own ChaCha8
//! stream, all derived from `simulation.seed`.
//!
//! Derivation (stable; changing it changes every seeded run):
//!
//! 1. The 256-bit ChaCha key is four SplitMix64 outputs from the state `seed`, little-endian
//!    (`key[8k..8k + 8] = splitmix64_k(seed).to_le_bytes()`, `k = 0..4`).
//! 2. Each consumer sets its own 64-bit ChaCha stream number ([`Stream::id`]) on that key.
//!
//! Streams with different numbers are independent keystreams, so adding a consumer (a new
//! [`Stream`] variant with a new number) never shifts the numbers any other consumer draws,
//! and the order in which consumers draw does not matter either.
//!
//! Uniform samples are built from raw 64-bit words ([`uniform01`]), not from `rand`'s
//! distributions, so that they cannot change with a `rand` release.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plant::Chain;

/// A random consumer of the simulator, naming its ChaCha stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stream {
    /// The lumped disturbance `d(t)` of one chain's motor (eq. 16): stream `0x100 + chain`.
    Disturbance(Chain),
    /// Reserved for the drive emulation of one chain (e.g. timing jitter): `0x200 + chain`.
    Drive(Chain),
    /// Reserved for the vision node's measurement noise: `0x300`.
    Vision,
    /// Reserved for fault injection: `0x400`.
    Faults,
}

impl Stream {
    /// The ChaCha stream number of this consumer.
    #[must_use]
    pub const fn id(self) -> u64 {
        match self {
            Self::Disturbance(c) => 0x100 + c.number() as u64,
            Self::Drive(c) => 0x200 + c.number() as u64,
            Self::Vision => 0x300,
            Self::Faults => 0x400,
        }
    }
}

/// One step of SplitMix64 (Steele, Lea, Flood 2014): advances `state`, returns the output.
const fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 256-bit ChaCha key of `seed` (see the module doc).
#[must_use]
pub fn key(seed: u64) -> [u8; 32] {
    let mut state = seed;
    let mut key = [0u8; 32];
    for chunk in key.chunks_exact_mut(8) {
        chunk.copy_from_slice(&splitmix64(&mut state).to_le_bytes());
    }
    key
}

/// The random stream of `consumer` for `seed`.
#[must_use]
pub fn stream(seed: u64, consumer: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::from_seed(key(seed));
    rng.set_stream(consumer.id());
    rng
}

/// A uniform sample in `[0, 1)` with 53 random bits: `(next_u64 >> 11) * 2^-53`, the
/// counterpart of MATLAB's `rand`.
pub fn uniform01(rng: &mut impl RngCore) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    (rng.next_u64() >> 11) as f64 * SCALE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let c1 = Chain::One;
        let a: Vec<u64> = (0..4)
            .map(|_| stream(7, Stream::Disturbance(c1)).next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut d1 = stream(7, Stream::Disturbance(c1));
        let mut d2 = stream(7, Stream::Disturbance(Chain::Two));
        assert_ne!(d1.next_u64(), d2.next_u64());
        let mut other_seed = stream(8, Stream::Disturbance(c1));
        assert_ne!(
            stream(7, Stream::Disturbance(c1)).next_u64(),
            other_seed.next_u64()
        );
    }

    #[test]
    fn uniform_is_in_the_unit_interval() {
        let mut rng = stream(1, Stream::Vision);
        for _ in 0..10_000 {
            let u = uniform01(&mut rng);
            assert!((0.0..1.0).contains(&u));
        }
    }
}
