//! The `--scenario FILE` and `--set KEY=VALUE` flags every program takes, and loading them into
//! a validated scenario. All programs of a run must read the same resolved scenario; its
//! SHA-256 is how they check.

use crate::exit::BadInput;
use anyhow::{Context, Result};
use common::scenario::{Scenario, PAPER_TOML};
use sha2::{Digest, Sha256};
use std::path::PathBuf;

/// Scenario selection, flattened into every program's arguments.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ScenarioArgs {
    /// Scenario file (TOML, schema v1). Default: the built-in paper scenario
    /// (scenarios/paper.toml).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Override one key with a TOML value, e.g. `--set slave.arm.g_m_s2=1.0` or
    /// `--set 'slave.controller.gravity="none"'`. Repeatable; applied in order.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// A validated scenario with its resolved text and fingerprint.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The typed scenario.
    pub scenario: Scenario,
    /// The fully resolved scenario (after `--set`) as TOML.
    pub resolved_toml: String,
    /// SHA-256 of `resolved_toml`, lowercase hex.
    pub sha256_hex: String,
    /// Where it came from: a path or `built-in paper`.
    pub source: String,
}

impl ScenarioArgs {
    /// Read, override and validate. File and scenario errors are bad input.
    pub fn load(&self) -> Result<LoadedScenario> {
        self.load_or(PAPER_TOML, "built-in paper")
    }

    /// As [`ScenarioArgs::load`], with `default` (called `source`) when no file is given.
    pub fn load_or(&self, default: &str, source: &str) -> Result<LoadedScenario> {
        let (text, source) = match &self.scenario {
            Some(path) => (
                std::fs::read_to_string(path).map_err(|e| {
                    BadInput(format!("cannot read scenario {}: {e}", path.display()))
                })?,
                path.display().to_string(),
            ),
            None => (default.to_string(), source.to_string()),
        };
        // Files a scenario names (trace files) are relative to it.
        let base = self
            .scenario
            .as_ref()
            .and_then(|p| p.parent().map(|d| d.to_path_buf()))
            .unwrap_or_default();
        let mut read = |name: &str| {
            std::fs::read_to_string(base.join(name))
                .map_err(|e| format!("{}: {e}", base.join(name).display()))
        };
        let scenario = Scenario::from_toml_str_reading(&text, &self.set, &mut read)
            .with_context(|| format!("scenario {source}"))?;
        Ok(LoadedScenario::new(scenario, source))
    }
}

impl LoadedScenario {
    /// Wrap a validated scenario, computing its resolved text and fingerprint.
    pub fn new(scenario: Scenario, source: String) -> Self {
        let resolved_toml = scenario.to_toml_string();
        let sha256_hex = sha256_hex(resolved_toml.as_bytes());
        LoadedScenario {
            scenario,
            resolved_toml,
            sha256_hex,
            source,
        }
    }

    /// Arguments that make another program load exactly this scenario (a resolved file).
    pub fn fingerprint_bytes(&self) -> [u8; 32] {
        Sha256::digest(self.resolved_toml.as_bytes()).into()
    }
}

/// Lowercase hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
