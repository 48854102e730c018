//! The environments a run can name, and the presets a command line can start from.
//!
//! A [`Registry`] maps `[env] kind` to a constructor: the paper's four environments
//! ([`Registry::paper`]) and any of your own ([`Registry::env`]). A constructor of your own
//! reads its keys from the rest of the `[env]` table ([`EnvTable`]) and returns your
//! [`Environment`]; the registry batches it ([`VecEnv`]) for E episodes, refuses a key the
//! constructor did not read, and checks the environment against its contract ([`check_env`])
//! before a trainer is built on it. The CLI of your own binary takes the registry
//! ([`crate::cli::main_with`]), so every command knows your environments and presets.
//!
//! ```
//! use burn_comm_envs::{EnvRng, EnvSpec, Environment};
//! use burn_comm_train::experiment::registry::{EnvTable, EnvTableError, Registry};
//! # #[derive(Clone)] struct MyTask { spec: EnvSpec }
//! # impl Environment for MyTask {
//! #   fn spec(&self) -> &EnvSpec { &self.spec }
//! #   fn reset(&mut self, _: &mut EnvRng) {}
//! #   fn step(&mut self, _: &[usize], _: &mut EnvRng, _: &mut [f64]) {}
//! #   fn observe(&self, _: usize, _: &mut [f64]) {}
//! #   fn t(&self) -> usize { 0 }
//! # }
//! # impl MyTask { fn new(_: usize) -> Self { unimplemented!() } }
//! impl MyTask {
//!     /// `[env] kind = "my-task"`, `size = N` (default 4).
//!     fn from_table(table: &EnvTable) -> Result<Self, EnvTableError> {
//!         let size: usize = table.get_or("size", 4)?;
//!         if size < 2 {
//!             return Err(table.bad("size", "at least 2", size));
//!         }
//!         Ok(MyTask::new(size))
//!     }
//! }
//! let registry = Registry::paper().env("my-task", MyTask::from_table);
//! assert!(registry.knows("my-task") && registry.knows("matrix"));
//! ```

use std::cell::RefCell;
use std::collections::BTreeSet;
use std::sync::Arc;

use burn_comm_envs::matrix::MatrixConfig;
use burn_comm_envs::mpe::{MpeEnv, SimpleReference, SpeakerListener};
use burn_comm_envs::{BatchEnv, EnvError, Environment, VecEnv, check_env};
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::error::TrainError;
use crate::experiment::config::origin::{fault_of, problem, table_fault};
use crate::experiment::config::{CustomEnv, EnvConfig, Message, PRESETS, PaperEnv};

/// What a constructor of your own refuses in its table; the message names the key.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum EnvTableError {
    /// A value out of range, or of the wrong type.
    #[error("env.{key} must be {expected}, got {value}")]
    Value {
        /// The key, without `env.`.
        key: String,
        /// What the constructor expects.
        expected: String,
        /// What the table holds.
        value: String,
    },
    /// A key the constructor needs that the table lacks.
    #[error("env.{0} is missing")]
    Missing(String),
    /// Keys the constructor did not read.
    #[error("env.{key}: unknown key for environment `{kind}` (its constructor reads: {reads})")]
    Unknown {
        /// The first unknown key.
        key: String,
        /// The environment.
        kind: String,
        /// The keys it read, comma-separated (or `none`).
        reads: String,
    },
    /// The environment's own configuration error.
    #[error(transparent)]
    Env(#[from] EnvError),
}

impl EnvTableError {
    /// The key refused (without `env.`), where the error names one.
    pub fn key(&self) -> Option<&str> {
        match self {
            EnvTableError::Value { key, .. } if !key.is_empty() => Some(key),
            EnvTableError::Missing(key) | EnvTableError::Unknown { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// The `[env]` table of a run, as a constructor of your own reads it: its keys (without
/// `kind` and the message fields, which the trainers read), each read by name, and the
/// message each sender sends. Every key of the table must be read: one that is not is
/// refused, naming it ([`EnvTableError::Unknown`]).
pub struct EnvTable<'a> {
    env: &'a CustomEnv,
    message: Message,
    read: RefCell<BTreeSet<String>>,
}

impl<'a> EnvTable<'a> {
    /// The table of `env`.
    pub fn new(env: &'a CustomEnv) -> Self {
        let message = EnvConfig::Custom(env.clone()).message();
        Self {
            env,
            message,
            read: RefCell::new(BTreeSet::new()),
        }
    }

    /// `[env] kind`.
    pub fn kind(&self) -> &str {
        &self.env.kind
    }

    /// What each sender sends (`[env] bits`, or `vocab_size` with `message_length`): the
    /// environment's spec must declare this width ([`Message::width`]) for every sender.
    pub fn message(&self) -> Message {
        self.message
    }

    /// The value of `key`, if the table has it.
    pub fn get<T: DeserializeOwned>(&self, key: &str) -> Result<Option<T>, EnvTableError> {
        self.read.borrow_mut().insert(key.to_string());
        let Some(value) = self.env.table.get(key) else {
            return Ok(None);
        };
        value
            .clone()
            .try_into()
            .map(Some)
            .map_err(|_| EnvTableError::Value {
                key: key.to_string(),
                expected: expected::<T>(),
                value: value.to_string(),
            })
    }

    /// The value of `key`, or `default` where the table lacks it.
    pub fn get_or<T: DeserializeOwned>(&self, key: &str, default: T) -> Result<T, EnvTableError> {
        Ok(self.get(key)?.unwrap_or(default))
    }

    /// The value of `key`, which the table must have.
    pub fn require<T: DeserializeOwned>(&self, key: &str) -> Result<T, EnvTableError> {
        self.get(key)?
            .ok_or_else(|| EnvTableError::Missing(key.to_string()))
    }

    /// The whole table as one struct of yours (`#[derive(Deserialize)]`, with
    /// `#[serde(deny_unknown_fields)]` to refuse unknown keys by serde's message, or
    /// `#[serde(default)]` for defaults): every key counts as read.
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, EnvTableError> {
        let table = &self.env.table;
        self.read.borrow_mut().extend(table.keys().cloned());
        let value = toml::Value::Table(table.clone());
        value.clone().try_into().map_err(|e: toml::de::Error| {
            let fault = table_fault::<T>("", &value).unwrap_or_else(|| fault_of(e.message()));
            match fault.missing {
                true => EnvTableError::Missing(fault.key),
                false if fault.message.contains("unknown field `") => EnvTableError::Unknown {
                    reads: fault
                        .message
                        .split_once("expected ")
                        .map_or("none", |(_, r)| r)
                        .replace(['`'], "")
                        .replace("one of ", "")
                        .replace(" or ", ", "),
                    kind: self.env.kind.clone(),
                    key: fault.key,
                },
                false => EnvTableError::Value {
                    value: table
                        .get(&fault.key)
                        .map_or_else(|| value.to_string(), |v| v.to_string()),
                    expected: problem(&fault.message)
                        .strip_prefix("expected ")
                        .map_or_else(|| problem(&fault.message), str::to_string),
                    key: fault.key,
                },
            }
        })
    }

    /// A value of `key` your constructor refuses: `env.KEY must be EXPECTED, got VALUE`.
    pub fn bad(&self, key: &str, expected: &str, value: impl ToString) -> EnvTableError {
        EnvTableError::Value {
            key: key.to_string(),
            expected: expected.to_string(),
            value: value.to_string(),
        }
    }

    /// Refuses a key of the table that was not read.
    fn finish(&self) -> Result<(), EnvTableError> {
        let read = self.read.borrow();
        match self.env.table.keys().find(|k| !read.contains(*k)) {
            Some(key) => Err(EnvTableError::Unknown {
                key: key.clone(),
                kind: self.env.kind.clone(),
                reads: match read.is_empty() {
                    true => "none".to_string(),
                    false => read.iter().cloned().collect::<Vec<_>>().join(", "),
                },
            }),
            None => Ok(()),
        }
    }
}

/// What a value of type `T` is, in words.
fn expected<T>() -> String {
    let name = std::any::type_name::<T>();
    match name {
        "usize" | "u64" | "u32" | "u16" | "u8" => "a whole number ≥ 0".to_string(),
        "isize" | "i64" | "i32" | "i16" | "i8" => "a whole number".to_string(),
        "f64" | "f32" => "a number".to_string(),
        "bool" => "true or false".to_string(),
        "alloc::string::String" => "a string".to_string(),
        other if other.starts_with("alloc::vec::Vec") => "an array".to_string(),
        other => format!("a value of type {other}"),
    }
}

/// A batched environment of `config`'s table for E episodes.
type MakeBatch = dyn Fn(&EnvConfig, usize) -> Result<Box<dyn BatchEnv>, TrainError> + Send + Sync;

/// A preset a command line can start from (`train --experiment NAME`, `reproduce
/// --experiments NAME`): a resolved configuration's TOML, every hyperparameter visible.
#[derive(Clone, Debug)]
pub struct Preset {
    /// Its name (the experiment).
    pub name: String,
    /// One line on what it is.
    pub description: String,
    /// The TOML text.
    pub toml: String,
}

/// The environments by name, and the presets.
#[derive(Clone)]
pub struct Registry {
    envs: Vec<(String, Arc<MakeBatch>)>,
    presets: Vec<Preset>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Registry")
            .field("envs", &self.names())
            .field(
                "presets",
                &self.presets.iter().map(|p| &p.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl Default for Registry {
    fn default() -> Self {
        Self::paper()
    }
}

impl Registry {
    /// The paper's environments (`matrix`, `speaker-listener`, `simple-reference`,
    /// `parallel-speaker-listener`) and its presets.
    pub fn paper() -> Self {
        let paper = |kind: &str| (kind.to_string(), Arc::new(paper_env) as Arc<MakeBatch>);
        Self {
            envs: crate::experiment::config::PAPER_KINDS.map(paper).into(),
            presets: PRESETS
                .iter()
                .map(|(name, description, toml)| Preset {
                    name: name.to_string(),
                    description: description.to_string(),
                    toml: toml.to_string(),
                })
                .collect(),
        }
    }

    /// This registry with your environment `name`, built by `make` from its `[env]` table.
    ///
    /// # Panics
    /// If `name` is registered already (one of the paper's kinds, say).
    pub fn env<E, F>(mut self, name: &str, make: F) -> Self
    where
        E: Environment + 'static,
        F: Fn(&EnvTable) -> Result<E, EnvTableError> + Send + Sync + 'static,
    {
        assert!(
            !self.knows(name),
            "Registry::env: an environment `{name}` is registered already"
        );
        let kind = name.to_string();
        let batch = move |config: &EnvConfig, n_episodes: usize| {
            let EnvConfig::Custom(custom) = config else {
                unreachable!("a paper kind is never registered twice")
            };
            let table = EnvTable::new(custom);
            let refused = |e: EnvTableError| TrainError::EnvTable {
                kind: kind.clone(),
                key: e.key().map(str::to_string),
                message: e.to_string(),
            };
            let env = make(&table).map_err(refused)?;
            table.finish().map_err(refused)?;
            check_env(&env).map_err(|problems| TrainError::EnvContract {
                kind: kind.clone(),
                problems,
            })?;
            Ok(Box::new(VecEnv::new(env, n_episodes)?) as Box<dyn BatchEnv>)
        };
        self.envs.push((name.to_string(), Arc::new(batch)));
        self
    }

    /// This registry with a preset of yours (a configuration's TOML, its `[env] kind` one of
    /// this registry's environments).
    pub fn preset(mut self, name: &str, description: &str, toml: &str) -> Self {
        self.presets.push(Preset {
            name: name.to_string(),
            description: description.to_string(),
            toml: toml.to_string(),
        });
        self
    }

    /// Whether an environment `name` is registered.
    pub fn knows(&self, name: &str) -> bool {
        self.envs.iter().any(|(n, _)| n == name)
    }

    /// The registered environments, in order.
    pub fn names(&self) -> Vec<&str> {
        self.envs.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The presets, in order.
    pub fn presets(&self) -> &[Preset] {
        &self.presets
    }

    /// The preset `name`.
    pub fn find_preset(&self, name: &str) -> Result<&Preset, TrainError> {
        self.presets
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| TrainError::UnknownExperiment(name.to_string()))
    }

    /// Refuses a configuration whose `[env] kind` is not registered, naming the closest
    /// registered ones.
    pub fn check_kind(&self, config: &EnvConfig) -> Result<(), TrainError> {
        let kind = config.kind();
        if self.knows(kind) {
            return Ok(());
        }
        let mut close: Vec<(usize, &str)> = self
            .names()
            .into_iter()
            .map(|n| (strsim::levenshtein(n, kind), n))
            .filter(|(d, n)| *d <= 3.max(n.len() / 3))
            .collect();
        close.sort();
        Err(TrainError::UnknownEnv {
            kind: kind.to_string(),
            closest: close.into_iter().map(|(_, n)| n.to_string()).collect(),
            registered: self.names().join(", "),
        })
    }

    /// Whether `config`'s environment is registered and, for one of yours, whether its
    /// constructor takes the table and the environment keeps its contract (built once, for one
    /// episode), before anything is written.
    pub fn check_table(&self, config: &EnvConfig) -> Result<(), TrainError> {
        self.check_kind(config)?;
        if matches!(config, EnvConfig::Custom(_)) {
            self.batch_env(config, 1)?;
        }
        Ok(())
    }

    /// `n_episodes` parallel episodes of the environment `config` names.
    pub fn batch_env(
        &self,
        config: &EnvConfig,
        n_episodes: usize,
    ) -> Result<Box<dyn BatchEnv>, TrainError> {
        self.check_kind(config)?;
        let (_, make) = self
            .envs
            .iter()
            .find(|(n, _)| n == config.kind())
            .expect("checked above");
        make(config, n_episodes)
    }
}

/// One of the paper's environments, batched.
fn paper_env(config: &EnvConfig, n_episodes: usize) -> Result<Box<dyn BatchEnv>, TrainError> {
    let bits = config.message().width();
    let EnvConfig::Paper(paper) = config else {
        unreachable!("the paper's kinds parse as PaperEnv")
    };
    let no_bits = || -> Result<(), TrainError> {
        match bits {
            0 => Err(EnvError::NoBits.into()),
            _ => Ok(()),
        }
    };
    Ok(match *paper {
        PaperEnv::Matrix {
            n_agents, n_values, ..
        } => {
            let game = MatrixConfig::new(n_agents, n_values)
                .with_bits(bits)
                .build()?;
            Box::new(VecEnv::new(game, n_episodes)?)
        }
        PaperEnv::SpeakerListener { .. } => {
            no_bits()?;
            let env = MpeEnv::new(SpeakerListener::new(bits));
            Box::new(VecEnv::new(env, n_episodes)?)
        }
        PaperEnv::ParallelSpeakerListener { listeners, .. } => {
            no_bits()?;
            let env = MpeEnv::new(SpeakerListener::parallel(listeners, bits)?);
            Box::new(VecEnv::new(env, n_episodes)?)
        }
        PaperEnv::SimpleReference { .. } => {
            no_bits()?;
            let env = MpeEnv::new(SimpleReference::new(bits));
            Box::new(VecEnv::new(env, n_episodes)?)
        }
    })
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    use super::*;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Corridor {
        cells: usize,
        name: String,
    }

    fn parse(table: &str) -> Result<Corridor, EnvTableError> {
        let mut env = CustomEnv::new("corridor", 1);
        env.table = table.parse().unwrap();
        EnvTable::new(&env).parse::<Corridor>()
    }

    #[test]
    fn a_table_read_as_one_struct_names_the_key_it_refuses() {
        assert!(parse("cells = 5\nname = \"a\"").is_ok());
        assert_eq!(
            parse("cells = \"five\"\nname = \"a\"").unwrap_err(),
            EnvTableError::Value {
                key: "cells".into(),
                expected: "a whole number ≥ 0".into(),
                value: "\"five\"".into(),
            }
        );
        assert_eq!(
            parse("cells = 5").unwrap_err(),
            EnvTableError::Missing("name".into())
        );
        let unknown = parse("cells = 5\nname = \"a\"\ncolour = 3").unwrap_err();
        assert_eq!(unknown.key(), Some("colour"));
        assert_eq!(
            unknown.to_string(),
            "env.colour: unknown key for environment `corridor` (its constructor reads: cells, \
             name)"
        );
    }
}
