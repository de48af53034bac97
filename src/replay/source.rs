//! What a recording says it was run from, checked against what this machine
//! has: the scenario file a user names, the policy files at their recorded
//! paths, the run its keys belong to.

use anyhow::Result;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyFiles, Role};
use hhma_node::usage;
use hhma_record::run_info::{fingerprint, scenario_hash};
use hhma_record::Recording;
use hhma_sim::config::Scenario;
use std::path::{Path, PathBuf};

/// One line on what `rec` holds.
pub fn describe(rec: &Recording) {
    let i = &rec.info;
    let or_unknown = |s: Option<String>| s.unwrap_or_else(|| "unknown".into());
    println!(
        "recording {}: {} messages ({} on /wire), scenario {}, planner {}, seed {}{}",
        rec.file.display(),
        rec.messages,
        rec.wire.len(),
        rec.scenario_hash,
        or_unknown(i.planner.clone()),
        or_unknown(i.seed.map(|s| s.to_string())),
        match (&rec.episode, &rec.truncated) {
            (Some(ep), _) => format!(", {} ticks, digest {}", ep.ticks, ep.digest),
            (None, Some(why)) => format!(", cut short ({why}): no episode summary"),
            (None, None) => ", no episode summary".into(),
        }
    );
}

/// Refuses `rec` unless `config` is the scenario it was recorded with.
///
/// # Errors
/// A usage error naming both fingerprints.
pub fn same_scenario(rec: &Recording, config: &Path) -> Result<()> {
    let sc = Scenario::from_file(config).map_err(usage)?;
    let theirs = scenario_hash(&sc);
    if theirs != rec.scenario_hash {
        return Err(usage(format!(
            "{} was recorded with scenario {}; {} is scenario {} (another scenario, or other overrides)",
            rec.file.display(),
            rec.scenario_hash,
            config.display(),
            theirs
        )));
    }
    Ok(())
}

/// The recording's planner.
///
/// # Errors
/// The recording does not name one (`hhma record` hears only the wire), or
/// names one this build does not have.
pub fn planner(rec: &Recording) -> Result<PlannerKind> {
    let name = rec.info.planner.as_deref().ok_or_else(|| {
        usage(format!(
            "{} does not say which planner ran (a recording from outside, `hhma record`, hears only the wire; the sim's own --record has it)",
            rec.file.display()
        ))
    })?;
    name.parse().map_err(usage)
}

/// The policy files the recorded vehicles ran, each checked to be the very
/// file that was recorded; where the recording names none (the Zenoh sim's:
/// its agents load their own), the shipped defaults, as `hhma run` gives them.
///
/// # Errors
/// A recorded file is missing or is now another file (both fingerprints
/// named).
pub fn policy_files(rec: &Recording, planner: PlannerKind) -> Result<PolicyFiles> {
    let mut files = PolicyFiles::default();
    if rec.info.policies.is_empty() {
        if !planner.drives_with_moving_policy() {
            files.moving = None;
        }
        if planner.needs_policies() || files.moving.is_some() {
            println!("  policies: not in the recording (the Zenoh sim's agents load their own); using the shipped ones in models/");
        }
        return Ok(files);
    }
    files.moving = None;
    for p in &rec.info.policies {
        let role = Role::from_name(&p.role).ok_or_else(|| {
            usage(format!(
                "{}: unknown policy role '{}' in its metadata",
                rec.file.display(),
                p.role
            ))
        })?;
        let path = PathBuf::from(&p.path);
        let now = fingerprint(&path).map_err(|e| {
            usage(format!(
                "{} ran the {} policy {}, which cannot be read here: {e}",
                rec.file.display(),
                role,
                p.path
            ))
        })?;
        if now != p.blake3 {
            return Err(usage(format!(
                "{} ran the {} policy {} with BLAKE3 {}; the file there now has {}: put the recorded file back",
                rec.file.display(),
                role,
                p.path,
                p.blake3,
                now
            )));
        }
        match role {
            Role::Moving => files.moving = Some(path),
            Role::Estimating => files.estimating = path,
            Role::Planning => files.planning = path,
        }
    }
    Ok(files)
}
