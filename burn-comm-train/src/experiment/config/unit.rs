//! The unit and channel tables (`[unit]`, `[channel]`): σ_G, τ and their schedules, a user's
//! unit by name, and the bit-flip channel.

use burn_comm::{BitFlipChannelConfig, DiscretizerConfig, Method};
use serde::{Deserialize, Serialize};

use super::{Message, RunConfig, Schedule, bad, is_false};
use crate::error::TrainError;

/// The discretization unit's hyperparameters (the method comes from [`RunConfig::method`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitConfig {
    /// σ_G of DRU and ST-DRU: a number, or a schedule ([`Schedule`]).
    pub noise_std: Schedule,
    /// τ of GS and ST-GS: a number, or a schedule ([`Schedule`]).
    pub temperature: Schedule,
    /// Whether GS and ST-GS keep their Gumbel noise in evaluation (the paper: yes).
    pub gs_eval_noise: bool,
    /// The name of a user's own unit that replaced `method` (set by `Dial::with_unit` /
    /// `ComaDial::with_unit`; such a run is resumed through the library, with the unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub custom: Option<String>,
}

/// The bit-flip error channel (error correction).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// p, the probability that a message is corrupted.
    pub error_prob: f64,
    /// k, the bits flipped in a corrupted message.
    pub flips: usize,
    /// Each receiver its own corrupted copy (true) or one copy for all (false).
    pub per_receiver: bool,
    /// Flip every bit independently with probability p instead of exactly k bits of a message
    /// corrupted with probability p (not the paper's model; off: absent from the file).
    #[serde(default, skip_serializing_if = "is_false")]
    pub per_bit: bool,
    /// Corrupt the messages of evaluation plays only; training messages arrive intact (not the
    /// paper's setup; off: absent from the file).
    #[serde(default, skip_serializing_if = "is_false")]
    pub eval_only: bool,
}

impl RunConfig {
    /// The unit's name: `rial` for RIAL (`[dial] rial`), the user's unit's (`unit.custom`), or
    /// the method's.
    pub fn unit_name(&self) -> String {
        if self.dial().is_some_and(|d| d.rial) {
            return "rial".to_string();
        }
        match &self.unit.custom {
            Some(name) => name.clone(),
            None => self.method.to_string(),
        }
    }

    /// The unit's Burn configuration at the start of training (iteration 0).
    pub fn discretizer(&self) -> DiscretizerConfig {
        self.discretizer_at(0)
    }

    /// The unit's Burn configuration at training iteration `iteration`: σ_G and τ from their
    /// schedules.
    pub fn discretizer_at(&self, iteration: usize) -> DiscretizerConfig {
        DiscretizerConfig::new(self.method)
            .with_noise_std(self.unit.noise_std.at(iteration))
            .with_temperature(self.unit.temperature.at(iteration))
            .with_gs_eval_noise(self.unit.gs_eval_noise)
    }

    /// The channel's Burn configuration.
    pub fn channel_config(&self) -> Option<BitFlipChannelConfig> {
        self.channel.as_ref().map(|c| {
            BitFlipChannelConfig::new()
                .with_error_prob(c.error_prob)
                .with_flips(c.flips)
                .with_per_receiver(c.per_receiver)
                .with_per_bit(c.per_bit)
        })
    }

    /// Checks the unit table: a user's unit's name, σ_G's and τ's schedules, and the values
    /// the method accepts at both ends of them.
    pub(super) fn validate_unit(&self) -> Result<(), TrainError> {
        if let Some(name) = &self.unit.custom {
            let ok = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                && name.parse::<Method>().is_err();
            if !ok {
                return Err(bad(
                    "unit.custom",
                    "a name of letters, digits, '-' and '_' that is not one of the five methods",
                    format!("{name:?}"),
                ));
            }
        }
        for (field, schedule) in [
            ("unit.noise_std", &self.unit.noise_std),
            ("unit.temperature", &self.unit.temperature),
        ] {
            if let Some(why) = schedule.shape_error() {
                return Err(bad(field, "a valid schedule", why));
            }
        }
        // The paths are monotone: their ends are their extremes.
        for i in 0..2 {
            let unit = DiscretizerConfig::new(self.method)
                .with_noise_std(self.unit.noise_std.extremes()[i])
                .with_temperature(self.unit.temperature.extremes()[i]);
            unit.validate()?;
        }
        Ok(())
    }

    /// Checks the channel table against the message it corrupts.
    pub(super) fn validate_channel(&self) -> Result<(), TrainError> {
        let Some(c) = self.channel_config() else {
            return Ok(());
        };
        match self.message() {
            Message::Bits(bits) => c.validate_for_bits(bits)?,
            // On symbols the channel replaces `flips` of a message's symbols.
            Message::Symbols { length, .. } => {
                c.validate()?;
                if c.flips > length {
                    return Err(bad(
                        "channel.flips",
                        format!("at most env.message_length = {length} (symbols replaced)")
                            .as_str(),
                        c.flips,
                    ));
                }
            }
        }
        Ok(())
    }
}
