//! Where a pass's random draws come from — the unit's noise and the channel's flip masks — and
//! the tape that keeps a play's draws for its replay over all steps; the unit on every member's
//! logits with its draws.

use burn::tensor::Tensor;
use burn_comm::population::{MemberRng, member_categorical_noise, member_noise};
use burn_comm::{BitFlipChannel, Discretizer, Mode};

use super::Comm;

/// Where a pass's random draws — the unit's noise, the channel's flip masks — come from.
pub(crate) enum Draws<'a> {
    /// Member p's from `rngs[p]`, now; written to `tape` (one step's draws, in draw order)
    /// where one is given.
    Streams {
        rngs: &'a mut [MemberRng],
        tape: Option<&'a mut Vec<Option<Tensor<3>>>>,
    },
    /// A played batch's draws over all its steps, in draw order ([`Tape::over_steps`]).
    Replay {
        n_members: usize,
        draws: std::vec::IntoIter<Option<Tensor<3>>>,
    },
}

impl<'a> Draws<'a> {
    /// Draws from the members' streams, kept nowhere.
    pub(crate) fn streams(rngs: &'a mut [MemberRng]) -> Self {
        Draws::Streams { rngs, tape: None }
    }

    /// P.
    pub(super) fn n_members(&self) -> usize {
        match self {
            Draws::Streams { rngs, .. } => rngs.len(),
            Draws::Replay { n_members, .. } => *n_members,
        }
    }

    /// The next draw, shaped `dims`: `draw` on the streams (and onto the tape), or the
    /// tape's next.
    fn next<const D: usize>(
        &mut self,
        dims: [usize; D],
        draw: impl FnOnce(&mut [MemberRng]) -> Option<Tensor<D>>,
    ) -> Option<Tensor<D>> {
        match self {
            Draws::Streams { rngs, tape } => {
                let d = draw(rngs);
                if let Some(tape) = tape {
                    let p = rngs.len();
                    tape.push(d.clone().map(|t| {
                        // `[P, .., last]`, member-major, as `[P, rest, last]`.
                        let last = dims[D - 1];
                        t.reshape([p, dims.iter().product::<usize>() / (p * last), last])
                    }));
                }
                d
            }
            Draws::Replay { draws, .. } => {
                let d = draws.next().expect("a replay draws as its play drew");
                d.map(|t| t.reshape(dims))
            }
        }
    }

    /// The channel's flip mask for `message`, `[P · rows, .., bits]`.
    pub(super) fn flip_mask(&mut self, channel: &BitFlipChannel, message: &Tensor<3>) -> Tensor<3> {
        let draw = |rngs: &mut [MemberRng]| Some(channel.sample_member_flip_mask(message, rngs));
        self.next(message.dims(), draw).expect("a flip mask")
    }
}

/// Every step's draws of a played batch (each `[P, rows, last]`), for its replay.
#[derive(Default)]
pub(crate) struct Tape {
    steps: Vec<Vec<Option<Tensor<3>>>>,
}

impl Tape {
    /// The next step's draws, to write.
    pub(crate) fn step(&mut self) -> &mut Vec<Option<Tensor<3>>> {
        self.steps.push(Vec::new());
        self.steps.last_mut().expect("just pushed")
    }

    /// The draws of all steps at once, in the draw order of one step: each draw's steps side
    /// by side, `[P, T · rows, last]` (member-major, then step-major: the rows of a pass over
    /// all steps).
    pub(crate) fn over_steps(self, n_members: usize) -> Draws<'static> {
        let n_draws = self.steps.first().map_or(0, Vec::len);
        let mut columns: Vec<Vec<Tensor<3>>> = vec![Vec::new(); n_draws];
        let mut present = vec![true; n_draws];
        for step in self.steps {
            for (i, d) in step.into_iter().enumerate() {
                match d {
                    Some(t) => columns[i].push(t),
                    None => present[i] = false,
                }
            }
        }
        let draws: Vec<Option<Tensor<3>>> = columns
            .into_iter()
            .zip(present)
            .map(|(c, here)| (here && !c.is_empty()).then(|| Tensor::cat(c, 1)))
            .collect();
        Draws::Replay {
            n_members,
            draws: draws.into_iter(),
        }
    }
}

/// The unit on every member's logits `[P, rows, width]`, member p's noise from `draws`:
/// elementwise for bits, over each symbol's K logits for symbols (`[P, rows, length, K]` as
/// `[P, rows · length, K]`).
///
/// # Shapes
/// - `logits`: `[P, rows, width]`; output: the same shape
pub(super) fn discretize_members(
    comm: &Comm,
    disc: &Discretizer,
    logits: Tensor<3>,
    mode: Mode,
    draws: &mut Draws<'_>,
) -> Tensor<3> {
    match comm.vocab {
        None => {
            let noise = draws.next(logits.dims(), |rngs| {
                member_noise(disc, &logits, mode, rngs)
            });
            match noise {
                Some(noise) => disc.forward_with_noise(logits, noise, mode),
                None => disc.forward(logits, mode),
            }
        }
        Some(k) => {
            let [p, rows, width] = logits.dims();
            // Member p's rows, symbol by symbol: the single run's `[rows, width / K, K]`.
            let symbols = logits.reshape([p, rows * width / k, k]);
            let noise = draws.next(symbols.dims(), |rngs| {
                member_categorical_noise(disc, &symbols, mode, rngs)
            });
            let out = match noise {
                Some(noise) => disc.forward_categorical_with_noise(symbols, noise, mode),
                None => disc.forward_categorical(symbols, mode),
            };
            out.reshape([p, rows, width])
        }
    }
}
