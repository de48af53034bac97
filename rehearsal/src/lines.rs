//! What the sim node reports: one JSON object per stdout line, read by
//! `hhma run` and by anyone scripting a rehearsal.

use crate::drops::Drops;
use hhma_agents::mission::EpisodeResult;
use hhma_sim::world::Snapshot;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How ticks advance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// A tick ends when every live vehicle has reported it: reproducible, and
    /// bit-identical to the in-process loop.
    Lockstep,
    /// Ticks follow the wall clock; frames arrive after their emulated delay.
    Realtime,
}

impl ClockMode {
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}

/// Real-time pacing measured over an episode (milliseconds of wall time).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RealtimeStats {
    /// How late each tick started against its schedule: median and 99th percentile.
    pub tick_jitter_ms_p50: f64,
    pub tick_jitter_ms_p99: f64,
    /// How late each frame was published against its emulated arrival time.
    pub frame_delay_error_ms_p99: f64,
    pub frames: usize,
}

/// One line of the sim's stdout.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SimLine {
    /// The session is open; agents may connect.
    Ready {
        endpoint: Option<String>,
        run: String,
        /// The scenario's fingerprint: every agent must run the same file.
        #[serde(default)]
        scenario: String,
        /// Where the live view serves (`ws://IP:PORT`), with `--foxglove`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        foxglove: Option<String>,
    },
    /// About once per `--status-every`.
    Status(Status),
    /// An episode is over.
    Episode(Box<SimEpisode>),
}

/// Progress of the running episode.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Status {
    pub episode: u64,
    pub seed: u64,
    pub tick: u64,
    pub time: f64,
    pub live: usize,
    pub vehicles: usize,
    pub misses: u64,
    pub dropped: u64,
    /// Ticks per wall second since the previous status line.
    pub ticks_per_s: f64,
}

/// One finished episode as the sim saw it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimEpisode {
    /// The same summary the in-process loop produces (digest included).
    pub result: EpisodeResult,
    /// Ticks each vehicle missed (no complete report before the timeout, or not live).
    pub misses: BTreeMap<String, u64>,
    /// Ticks each vehicle spent on Hold because it had been silent for
    /// `--hold-after` ticks in a row (instead of repeating its last command).
    #[serde(default)]
    pub held: BTreeMap<String, u64>,
    pub clock: ClockMode,
    /// Real time: actuator messages that arrived after their tick and were applied
    /// to a later one.
    pub late: u64,
    /// Messages the sim dropped since it started, by cause.
    pub dropped: Drops,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeStats>,
    /// Wall time of the episode (s) and its tick rate.
    pub wall_s: f64,
    pub ticks_per_s: f64,
    /// Every tick's true state, with `--trace`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<Vec<Snapshot>>,
    /// The sonar detections the USVs received, with their time, with
    /// `--trace` (for the trajectory plot, like the in-process one's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detections: Option<Vec<(f64, [f64; 3])>>,
}

impl SimEpisode {
    /// Missed ticks over all vehicles.
    pub fn total_misses(&self) -> u64 {
        self.misses.values().sum()
    }
}
