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
///
/// Read by hand rather than as an untagged enum, so that a bad table says which of its keys is
/// missing, unknown or of the wrong type ([`SCHEDULE_EXPECTED`] first).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Schedule {
    /// The same value at every iteration.
    Constant(f64),
    /// From `start` to `end`.
    Path(Path),
}

/// What a schedule's value must be, as its errors say.
pub const SCHEDULE_EXPECTED: &str = "a number, or a table \
     { kind = \"linear\" | \"exponential\", start, end, iterations }";

impl<'de> Deserialize<'de> for Schedule {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ScheduleVisitor)
    }
}

struct ScheduleVisitor;

impl<'de> serde::de::Visitor<'de> for ScheduleVisitor {
    type Value = Schedule;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(SCHEDULE_EXPECTED)
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Schedule, E> {
        Ok(Schedule::Constant(v))
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Schedule, E> {
        Ok(Schedule::Constant(v as f64))
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Schedule, E> {
        Ok(Schedule::Constant(v as f64))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Schedule, A::Error> {
        use serde::de::Error;
        let bad = |why: String| A::Error::custom(format!("{SCHEDULE_EXPECTED}; {why}"));
        let number = |key: &str, v: &toml::Value| match v {
            toml::Value::Float(x) => Ok(*x),
            toml::Value::Integer(i) => Ok(*i as f64),
            other => Err(bad(format!("`{key}` must be a number, got {other}"))),
        };
        let (mut kind, mut start, mut end, mut iterations) = (None, None, None, None);
        while let Some(key) = map.next_key::<String>()? {
            let value: toml::Value = map.next_value()?;
            match key.as_str() {
                "kind" => {
                    kind = Some(match value.as_str() {
                        Some("linear") => Shape::Linear,
                        Some("exponential") => Shape::Exponential,
                        _ => {
                            return Err(bad(format!(
                                "`kind` must be \"linear\" or \"exponential\", got {value}"
                            )));
                        }
                    })
                }
                "start" => start = Some(number("start", &value)?),
                "end" => end = Some(number("end", &value)?),
                "iterations" => match value {
                    toml::Value::Integer(i) if i >= 0 => iterations = Some(i as usize),
                    other => {
                        return Err(bad(format!(
                            "`iterations` must be a whole number ≥ 1, got {other}"
                        )));
                    }
                },
                other => return Err(bad(format!("unknown key `{other}`"))),
            }
        }
        let missing = |key: &str| bad(format!("`{key}` is missing"));
        Ok(Schedule::Path(Path {
            kind: kind.ok_or_else(|| missing("kind"))?,
            start: start.ok_or_else(|| missing("start"))?,
            end: end.ok_or_else(|| missing("end"))?,
            iterations: iterations.ok_or_else(|| missing("iterations"))?,
        }))
    }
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
