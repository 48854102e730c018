//! The run's random streams: every random draw of a run comes from a stream named by
//! (seed, purpose, iteration).
//!
//! At the start of iteration i a trainer seeds the device RNG (unit noise, channel flips) with
//! `stream(seed, TRAIN_DEVICE, i)`, resets its E training episodes from
//! `stream(seed, TRAIN_EPISODES, i)` and draws its exploration from
//! `stream(seed, TRAIN_EXPLORE, i)`; an evaluation after i iterations uses the `EVAL_*` streams
//! of i. A run is therefore fixed by its seed, and a checkpoint needs no RNG state beyond the
//! iteration count: resuming replays exactly what an uninterrupted run does.
//!
//! The networks are drawn on the device when a trainer is built, member by member: the paper's
//! ([`crate::networks::PaperNets`]) right after seeding it with `stream(seed, EVAL_DEVICE, 0)`,
//! whose draws the first evaluation then skips in the member's RNG replica; a user's own
//! ([`crate::networks::OwnNets`]) from `stream(seed, NETWORKS, 0)`. COMA-DIAL's critic (with
//! its target) is drawn at the first iteration, after that iteration's play has drawn from
//! `stream(seed, TRAIN_DEVICE, 0)`. A GPU's RNG is not the CPU's: a wgpu run starts from other
//! networks than a flex run.

use burn_comm_envs::splitmix64;

/// Stream purposes, mixed into the per-iteration seeds.
pub(crate) const TRAIN_DEVICE: u64 = 1;
pub(crate) const TRAIN_EPISODES: u64 = 2;
pub(crate) const TRAIN_EXPLORE: u64 = 3;
pub(crate) const EVAL_DEVICE: u64 = 4;
pub(crate) const EVAL_EPISODES: u64 = 5;
pub(crate) const NETWORKS: u64 = 6;

/// The seed of stream `purpose` at `iteration` of a run seeded with `seed`.
pub(crate) fn stream(seed: u64, purpose: u64, iteration: usize) -> u64 {
    let mut s = seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(purpose.wrapping_mul(0xd1b5_4a32_d192_ed03))
        ^ (iteration as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    splitmix64(&mut s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_seed_purpose_and_iteration() {
        let s = stream(0, TRAIN_DEVICE, 0);
        assert_ne!(s, stream(1, TRAIN_DEVICE, 0));
        assert_ne!(s, stream(0, TRAIN_EPISODES, 0));
        assert_ne!(s, stream(0, TRAIN_DEVICE, 1));
        assert_eq!(s, stream(0, TRAIN_DEVICE, 0));
    }
}
