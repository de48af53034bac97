//! What an episode was run from, written into every recording's `hhma`
//! metadata record so `hhma replay --check` can run it again and `--policy`
//! can rebuild a vehicle's computer: the scenario as the run resolved it
//! (overrides applied), the seed, the planner and the policy files with their
//! fingerprints.

use hhma_agents::policy::{PolicyFiles, Role};
use hhma_links::wire;
use hhma_sim::config::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The name of the metadata record holding a recording's [`RunInfo`].
pub const METADATA: &str = "hhma";

/// One policy file a run loaded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyRef {
    /// `moving`, `estimating` or `planning`.
    pub role: String,
    /// The path the run was given.
    pub path: String,
    /// BLAKE3 (hex) of the file's bytes when it was recorded: a replay that
    /// finds another file at `path` says so instead of comparing other
    /// networks.
    pub blake3: String,
}

/// What a recording says it was run from.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    pub scenario: Scenario,
    /// `None` where the recorder could not know it (`hhma record` hears only
    /// the wire).
    pub seed: Option<u64>,
    pub planner: Option<String>,
    /// The files the vehicles ran; empty where the recorder did not load
    /// them (the Zenoh sim: each agent loads its own).
    pub policies: Vec<PolicyRef>,
}

impl RunInfo {
    /// A run of `sc` whose seed, planner and policies the recorder does not
    /// know.
    pub fn scenario(sc: &Scenario) -> Self {
        RunInfo {
            scenario: sc.clone(),
            seed: None,
            planner: None,
            policies: Vec::new(),
        }
    }

    /// The policy files `files` names for a `planner` run, fingerprinted.
    /// A file that cannot be read gets an empty fingerprint (the run itself
    /// has already refused a missing file).
    pub fn policies_of(files: &PolicyFiles, needs_search_pair: bool) -> Vec<PolicyRef> {
        let mut roles = Vec::new();
        if files.moving.is_some() {
            roles.push(Role::Moving);
        }
        if needs_search_pair {
            roles.extend([Role::Estimating, Role::Planning]);
        }
        roles
            .into_iter()
            .filter_map(|role| {
                let path = files.path(role)?;
                Some(PolicyRef {
                    role: role.to_string(),
                    path: path.display().to_string(),
                    blake3: fingerprint(path).unwrap_or_default(),
                })
            })
            .collect()
    }

    /// The metadata record's key/value pairs.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let sc = &self.scenario;
        let mut m = BTreeMap::from([
            ("format".to_string(), crate::messages::FORMAT.to_string()),
            ("wire".to_string(), wire::VERSION.to_string()),
            ("geo.latitude".to_string(), sc.geo.latitude.to_string()),
            ("geo.longitude".to_string(), sc.geo.longitude.to_string()),
            // TOML, not JSON: JSON has no infinity (an unlimited range).
            (
                "scenario.toml".to_string(),
                toml::to_string(sc).expect("a scenario serialises to TOML"),
            ),
            ("scenario.hash".to_string(), scenario_hash(sc)),
            (
                "policies".to_string(),
                serde_json::to_string(&self.policies).expect("plain data serialises"),
            ),
        ]);
        if let Some(s) = self.seed {
            m.insert("seed".into(), s.to_string());
        }
        if let Some(p) = &self.planner {
            m.insert("planner".into(), p.clone());
        }
        m
    }
}

/// The 16-hex-digit fingerprint the sim and agents compare scenarios by.
pub fn scenario_hash(sc: &Scenario) -> String {
    hhma_rehearsal::tags::scenario_hash(sc)
}

/// BLAKE3 (hex) of a file's bytes.
pub fn fingerprint(path: &Path) -> std::io::Result<String> {
    Ok(blake3::hash(&std::fs::read(path)?).to_hex().to_string())
}
