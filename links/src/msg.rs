//! Message bodies.
//!
//! Two families: *onboard* messages between the sim and a vehicle's own computer
//! (sensors in, actuators out: the vehicle's wiring, never emulated), and *link*
//! messages between vehicles, which always cross an emulated acoustic or RF channel.
//! Link payloads use `f32`: acoustic modems carry a few kbit/s, and every byte is
//! frame time. Both transports (in-process and Zenoh) carry link messages as encoded
//! bytes, so a receiver sees the same rounded values either way.

use crate::VehicleId;
use serde::{Deserialize, Serialize};

/// Sim → UUV computer: own navigation state and the forward-looking sonar reading.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UuvSensors {
    /// Posture ε = [x, y, z, θ, ψ] (m, rad), earth frame, z up.
    pub pose: [f64; 5],
    /// Velocity ν = [u, v, w, q, r] in body axes (m/s, rad/s).
    pub vel: [f64; 5],
    /// Sonar κ = [β, x, y, z]: β = 1 and the (noisy) earth-frame target position when
    /// detected, all zeros otherwise (paper Eq. 4–5).
    pub kappa: [f64; 4],
}

/// Sim → USV computer: own planar state. `oracle_target` is set only when the
/// scenario runs the oracle planner, which by definition knows the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UsvSensors {
    /// [x, y, ψ] (m, rad).
    pub pose: [f64; 3],
    /// [u, v, r] in body axes (m/s, rad/s).
    pub vel: [f64; 3],
    pub oracle_target: Option<[f64; 3]>,
}

/// Sim → UAV computer: own position and heading.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavSensors {
    pub pos: [f64; 3],
    pub heading: f64,
}

/// One vehicle's sensor reading for a tick, whatever the vehicle: what every
/// [vehicle computer](../../hhma_agents/computer/index.html) steps on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sensors {
    Uuv(UuvSensors),
    Usv(UsvSensors),
    Uav(UavSensors),
}

impl From<Sensors> for crate::wire::Body {
    fn from(s: Sensors) -> Self {
        use crate::wire::Body;
        match s {
            Sensors::Uuv(s) => Body::UuvSensors(s),
            Sensors::Usv(s) => Body::UsvSensors(s),
            Sensors::Uav(s) => Body::UavSensors(s),
        }
    }
}

impl crate::wire::Body {
    /// The body's sensor reading, if it is one.
    pub fn sensors(&self) -> Option<Sensors> {
        use crate::wire::Body;
        match self {
            Body::UuvSensors(s) => Some(Sensors::Uuv(*s)),
            Body::UsvSensors(s) => Some(Sensors::Usv(*s)),
            Body::UavSensors(s) => Some(Sensors::Uav(*s)),
            _ => None,
        }
    }
}

/// One vehicle computer's command for the tick, tagged with the tick it answers and
/// the number of link frames the computer sent in that tick (lockstep bookkeeping).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Actuators {
    pub tick: u64,
    pub frames_sent: u32,
    pub command: Command,
    /// Policy actions this computer has replaced by a safe default so far in the
    /// episode. Only the vehicle knows it; carrying it here lets the sim report
    /// the same `policy_fallbacks` as the in-process loop, which sums the
    /// computers' counters at the end of the episode.
    pub policy_fallbacks: u64,
}

/// What a vehicle asks its actuators to do for one tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// UUV accelerations a = [u̇, v̇, ẇ, q̇, ṙ] (kinematic motion mode).
    UuvAccel([f64; 5]),
    /// UUV point-mass step (ideal motion mode, as the paper ran its baselines):
    /// earth-frame velocity for the next tick and the heading to face.
    UuvVelocity { vel: [f64; 3], heading: f64 },
    /// USV desired earth-frame planar velocity; the sim applies speed/turn limits.
    UsvVelocity([f64; 2]),
    /// UAV desired earth-frame velocity (horizontal; altitude is held).
    UavVelocity([f64; 2]),
    /// No command: hold (zero acceleration for a UUV, stop for the others).
    Hold,
}

/// Link messages: everything that travels between vehicles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LinkMsg {
    /// UUV → USV (acoustic): navigation state and sonar reading of one tick.
    Report(UuvReport),
    /// USV → UUV (acoustic): the moving target points to follow.
    Mtp(MtpCommand),
    /// USV → UAV (RF), and UAV → HCC inside an [`HccSummary`].
    Summary(FormationSummary),
    /// UAV → HCC (RF): all formation summaries the UAV holds.
    Hcc(HccSummary),
    /// HCC → UAV → USV (RF): an operator override.
    Override(Override),
}

/// UUV → USV: what the USV needs for estimating and planning (paper Fig. 3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UuvReport {
    /// Tick at which the state was sensed (the receiver derives the report's age).
    pub tick: u64,
    pub pose: [f32; 5],
    pub vel: [f32; 5],
    pub kappa: [f32; 4],
}

impl UuvReport {
    /// Whether the report carries a sonar detection (β = 1): the one place
    /// the detection flag is read.
    pub fn detected(&self) -> bool {
        self.kappa[0] > 0.5
    }
}

impl UuvSensors {
    /// Whether the sonar detected the target this tick (β = 1).
    pub fn detected(&self) -> bool {
        self.kappa[0] > 0.5
    }
}

/// USV → UUV: the moving target point (MTP) and up to three more waypoints after
/// it, so a UUV on a planned path keeps moving while the next command is in transit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MtpCommand {
    /// Increases with every plan change (the plan's number, for logs and
    /// recordings). A UUV takes commands in delivery order, not by this
    /// number, which anyone who forges a command chooses.
    pub seq: u32,
    /// Earth-frame points to visit in order; the first is the MTP (1 to 4 entries).
    pub waypoints: Vec<[f32; 3]>,
}

/// Maximum number of waypoints in one [`MtpCommand`].
pub const MAX_WAYPOINTS: usize = 4;

/// USV → UAV: a formation's state as the human command centre sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FormationSummary {
    pub formation: u8,
    pub tick: u64,
    pub usv: [f32; 2],
    /// Target estimate [x, y, z, r] (centre and radius of the estimated globe).
    pub estimate: [f32; 4],
    pub uuvs: Vec<[f32; 3]>,
    /// Earth-frame positions of the sonar detections received this tick.
    pub detections: Vec<[f32; 3]>,
    /// Whether an operator override is in force.
    pub overridden: bool,
}

/// UAV → HCC: the latest summary of every formation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HccSummary {
    pub tick: u64,
    pub formations: Vec<FormationSummary>,
}

/// HCC → USV (relayed by the UAV): the paper's human-intervention interface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Override {
    pub formation: u8,
    pub action: OverrideAction,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum OverrideAction {
    /// Replace the estimating policy's output with this globe [x, y, z, r].
    Estimate([f32; 4]),
    /// Send this MTP to one UUV instead of the planner's.
    Mtp { uuv: VehicleId, point: [f32; 3] },
    /// Return control to the planner.
    Clear,
}
