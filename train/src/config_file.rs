//! Training configuration files (`hhma train --train-config FILE`): a TOML
//! overlay on a preset, so a run can change one reward constant or PPO
//! setting without restating the rest. Unknown keys are refused (the
//! configs deny unknown fields), and every error names the file.

use crate::moving::Preset;
use crate::TrainError;
use serde::{de::DeserializeOwned, Serialize};
use std::path::Path;

/// A run configuration that starts from a preset.
pub trait PresetConfig: Serialize + DeserializeOwned {
    /// The values of `preset`.
    fn from_preset(preset: Preset) -> Self;

    /// The master seed of the run's streams (so `--seed` can set it).
    fn seed_mut(&mut self) -> &mut u64;

    /// Parses a TOML text: keys left out keep the values of the preset the
    /// text names (`preset = "paper" | "default"`), else of `fallback`.
    fn from_toml(text: &str, fallback: Preset) -> Result<Self, TrainError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| TrainError::Config(one_line(e)))?;
        let preset = match table.get("preset") {
            None => fallback,
            Some(v) => v.clone().try_into().map_err(|e: toml::de::Error| {
                TrainError::Config(format!("preset: {}", one_line(e)))
            })?,
        };
        let mut base = toml::Table::try_from(Self::from_preset(preset))
            .map_err(|e| TrainError::Config(e.to_string()))?;
        merge(&mut base, table);
        base.try_into()
            .map_err(|e: toml::de::Error| TrainError::Config(one_line(e)))
    }

    /// [`PresetConfig::from_toml`] on the file at `path`.
    fn load(path: &Path, fallback: Preset) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| TrainError::Config(format!("{}: cannot read: {e}", path.display())))?;
        Self::from_toml(&text, fallback).map_err(|e| match e {
            TrainError::Config(m) => TrainError::Config(format!("{}: {m}", path.display())),
            other => other,
        })
    }
}

/// A TOML error on one line (they end with a line naming the table).
fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Overlays `over` onto `base`, table by table, so a config file may set one
/// nested key without repeating its siblings.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
