//! The flag checks `hhma run` and `hhma-sim` share: `hhma run` hands its
//! episode count and clock flags on to the sim, so both refuse a bad value with
//! the same one-line usage error before anything starts.

use crate::usage;
use anyhow::Result;

/// `--episodes`: at least one.
pub fn episodes(n: u64) -> Result<()> {
    if n == 0 {
        return Err(usage("--episodes must be at least 1"));
    }
    Ok(())
}

/// `--speed` (simulated seconds per wall second), `--episodes` and
/// `--tick-timeout` (seconds), in that order: each a finite number > 0, and at
/// least one episode.
pub fn run_flags(episodes: u64, speed: f64, tick_timeout: f64) -> Result<()> {
    if !(speed.is_finite() && speed > 0.0) {
        return Err(usage(format!("--speed {speed}: expected a factor > 0")));
    }
    self::episodes(episodes)?;
    if !(tick_timeout.is_finite() && tick_timeout > 0.0) {
        return Err(usage(format!(
            "--tick-timeout {tick_timeout}: expected seconds > 0"
        )));
    }
    Ok(())
}
