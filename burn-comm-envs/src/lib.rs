//! burn-comm-envs: the paper's environments (matrix game, error correction, MPE scenarios), batched and seeded.
