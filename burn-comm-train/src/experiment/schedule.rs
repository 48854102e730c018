//! Schedules of the unit's σ_G and τ: a constant (a plain number in the TOML, the paper's
//! setting), or a linear or exponential path from `start` to `end` over `iterations` training
//! iterations, constant at `end` after them.
//!
//! ```toml
//! [unit]
//! noise_std = 2.0                                                            # constant
//! temperature = { kind = "exponential", start = 5.0, end = 0.5, iterations = 4000 }
//! ```
//!
//! The value at iteration i depends on i alone, so a resumed run follows the same schedule as an
//! uninterrupted one. With i' = min(i, iterations) / iterations: linear
//! start + (end − start) · i', exponential start · (end / start)^i' (annealing as in Jang et al.'s
//! Gumbel-Softmax).

use serde::{Deserialize, Serialize};

/// The shape of a non-constant schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// start + (end − start) · progress.
    Linear,
    /// start · (end / start)^progress (start, end > 0).
    Exponential,
}

/// A path from `start` to `end`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Path {
    /// Linear or exponential.
    pub kind: Shape,
    /// The value at iteration 0.
    pub start: f64,
    /// The value from `iterations` on.
    pub end: f64,
    /// Iterations from start to end (at least 1).
    pub iterations: usize,
}

/// A hyperparameter's value over training: a number, or a [`Path`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Schedule {
    /// The same value at every iteration.
    Constant(f64),
    /// From `start` to `end`.
    Path(Path),
}

impl Schedule {
    /// The value at training iteration `iteration` (0-based).
    pub fn at(&self, iteration: usize) -> f64 {
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Path(p) => {
                let progress = iteration.min(p.iterations) as f64 / p.iterations.max(1) as f64;
                match p.kind {
                    Shape::Linear => p.start + (p.end - p.start) * progress,
                    Shape::Exponential => p.start * (p.end / p.start).powf(progress),
                }
            }
        }
    }

    /// The extreme values the schedule takes (both ends: the paths are monotone).
    pub fn extremes(&self) -> [f64; 2] {
        match *self {
            Schedule::Constant(v) => [v, v],
            Schedule::Path(p) => [p.start, p.end],
        }
    }

    /// Why the schedule is invalid as a whole (beyond the range of its values), if it is.
    pub fn shape_error(&self) -> Option<String> {
        match *self {
            Schedule::Constant(_) => None,
            Schedule::Path(p) if p.iterations == 0 => Some("iterations must be at least 1".into()),
            Schedule::Path(p)
                if p.kind == Shape::Exponential && !(p.start > 0.0 && p.end > 0.0) =>
            {
                Some(format!(
                    "an exponential schedule needs start and end > 0, got {} and {}",
                    p.start, p.end
                ))
            }
            Schedule::Path(_) => None,
        }
    }
}

impl From<f64> for Schedule {
    fn from(v: f64) -> Self {
        Schedule::Constant(v)
    }
}

impl PartialEq<f64> for Schedule {
    fn eq(&self, other: &f64) -> bool {
        *self == Schedule::Constant(*other)
    }
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Schedule::Constant(v) => write!(f, "{v}"),
            Schedule::Path(p) => write!(
                f,
                "{:?} {} → {} over {} iterations",
                p.kind, p.start, p.end, p.iterations
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(kind: Shape) -> Schedule {
        Schedule::Path(Path {
            kind,
            start: 4.0,
            end: 1.0,
            iterations: 100,
        })
    }

    #[test]
    fn schedules_take_their_values_from_the_iteration_alone() {
        assert_eq!(Schedule::Constant(2.0).at(12345), 2.0);
        let linear = path(Shape::Linear);
        assert_eq!(
            [linear.at(0), linear.at(50), linear.at(100), linear.at(1000)],
            [4.0, 2.5, 1.0, 1.0]
        );
        let exp = path(Shape::Exponential);
        assert_eq!(exp.at(0), 4.0);
        assert!(
            (exp.at(50) - 2.0).abs() < 1e-12,
            "the geometric mean half way"
        );
        assert_eq!(exp.at(100), 1.0);
        assert_eq!(exp.at(7), exp.at(7), "deterministic");
    }

    #[test]
    fn a_number_or_a_table_in_toml() {
        #[derive(Deserialize, Serialize)]
        struct T {
            a: Schedule,
            b: Schedule,
        }
        let t: T = toml::from_str(
            "a = 2.0\nb = { kind = \"linear\", start = 2.0, end = 0.5, iterations = 10 }\n",
        )
        .unwrap();
        assert_eq!(t.a, 2.0);
        assert_eq!(t.b.at(10), 0.5);
        assert!(
            toml::to_string(&t).unwrap().starts_with("a = 2.0\n"),
            "a constant stays a number"
        );
        let bad = Schedule::Path(Path {
            kind: Shape::Exponential,
            start: 0.0,
            end: 1.0,
            iterations: 5,
        });
        assert!(bad.shape_error().unwrap().contains("start and end > 0"));
        assert!(
            toml::from_str::<T>(
                "a = 1\nb = { kind = \"cubic\", start = 1.0, end = 2.0, iterations = 3 }"
            )
            .is_err()
        );
    }
}
