//! The contract between a policy file and the vehicle computer that runs it.
//!
//! A policy is a file that declares its role (docs/architecture.md#policy-contract),
//! and the computer refuses a file whose declared role or tensor signature does not
//! match the slot it is loaded into. Everything a policy author needs to know
//! to produce a compatible file (PyTorch, JAX or our trainer) is written here:
//! tensor names, shapes, dtypes, the metadata keys, the order of observation
//! fields and the physical bounds of every action component.

use std::f32::consts::PI;
use std::fmt;
use std::ops::RangeInclusive;
use std::str::FromStr;

use super::PolicyError;
use hhma_sim::config::Scenario;

/// Name of the single graph input: float32 `[N, obs_dim]`, physical units.
pub const INPUT_NAME: &str = "obs";
/// Name of the single graph output: float32 `[N, act_dim]`, physical units.
pub const OUTPUT_NAME: &str = "action";
/// `metadata_props` key declaring the role (`moving`, `estimating`, `planning`).
pub const META_ROLE: &str = "hhma.role";
/// `metadata_props` key declaring the contract version ([`CONTRACT_VERSION`]).
pub const META_CONTRACT: &str = "hhma.contract";
/// `metadata_props` key naming the observation fields in order, comma separated.
pub const META_OBS_LAYOUT: &str = "hhma.obs_layout";
/// The contract version this runtime implements and the exporter declares;
/// bumped on any change of names, shapes, layouts, units or frames so old
/// files are refused, not misread (unless [`COMPATIBLE_CONTRACTS`] says why
/// they read the same).
pub const CONTRACT_VERSION: &str = "3";
/// The versions a file may declare. Contract 3 moved π^E and π^P's frame
/// origin from the formation's corner to the point that centres the
/// formation's prior in its cube ([`frame_origin`]); the two coincide on
/// every formation whose part of the target region is centred in its box
/// (the paper's), so a contract 2 file reads the same numbers there.
pub const COMPATIBLE_CONTRACTS: [&str; 2] = ["2", CONTRACT_VERSION];
/// Default-domain (`ai.onnx`) opsets a policy file may import: the ones both
/// engines are verified to run (agents/tests/policy_opsets.rs). 17 is the
/// exporter's; 18–21 are what PyTorch's exporters write.
pub const OPSETS: RangeInclusive<i64> = 17..=21;
/// What to do with a file of an older contract, quoted by the load error.
pub const RETRAIN_HINT: &str = "contract 1 policies saw π^M positions in the earth frame; \
retrain with `hhma train moving` / `hhma train search` or re-export with the new layouts \
(docs/architecture.md#policy-contract)";

/// Where formation `f`'s π^E and π^P frame has its origin (x, y, earth frame):
/// the point that puts the formation's prior centre ([`Scenario::prior`]) at
/// the middle of its box, so that a policy sees its formation's part of the
/// target region where it learnt to search it, wherever that part lies in
/// the box. For the paper's single formation it is the formation's origin;
/// for formation 0 of two side by side, whose part of the region reaches its
/// box's edge, 25 m east of it.
pub fn frame_origin(sc: &Scenario, f: usize) -> [f64; 2] {
    let [x, y, ..] = sc.prior(f);
    let [bx, by, _] = sc.region.uuv_box;
    [x - bx / 2.0, y - by / 2.0]
}

/// The three policies of the paper's mission division (Sec. IV).
///
/// The UUV runs the moving policy; the USV runs estimating then planning for
/// its formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// π^M (Sec. IV-A): UUV posture, velocity and vector to its MTP →
    /// body-axis accelerations.
    Moving,
    /// π^E (Sec. IV-B): the formation's postures and sonar signals plus the
    /// previous estimate → a new target sphere and the confidence λ of Eq. 11.
    Estimating,
    /// π^P (Sec. IV-C): the formation's postures and velocities plus the
    /// current estimate → one MTP per UUV.
    Planning,
}

/// π^M: pitch, body velocities, and the MTP vector in the heading frame
/// (`ahead` along ψ, `left` of it, `up`), so nothing depends on the UUV's
/// position or heading ([`crate::control::moving_observation`]).
const MOVING_LAYOUT: &str = "theta,u,v,w,q,r,ahead,left,up";
const ESTIMATING_LAYOUT: &str = "x1,y1,z1,theta1,psi1,beta1,sx1,sy1,sz1,\
x2,y2,z2,theta2,psi2,beta2,sx2,sy2,sz2,\
x3,y3,z3,theta3,psi3,beta3,sx3,sy3,sz3,\
ox,oy,oz,r";
const PLANNING_LAYOUT: &str = "x1,y1,z1,theta1,psi1,u1,v1,w1,q1,r1,\
x2,y2,z2,theta2,psi2,u2,v2,w2,q2,r2,\
x3,y3,z3,theta3,psi3,u3,v3,w3,q3,r3,\
ox,oy,oz,r";

const MOVING_ACTIONS: &str = "au,av,aw,aq,ar";
const ESTIMATING_ACTIONS: &str = "ox,oy,oz,r,lambda";
const PLANNING_ACTIONS: &str = "x1,y1,z1,x2,y2,z2,x3,y3,z3";

/// Acceleration bounds a_b of the UUV model (paper Table I: [0.4, 0.4, 0.4, π/30, π/30];
/// docs/architecture.md#frames-and-the-uuv).
const MOVING_HIGH: [f32; 5] = [0.4, 0.4, 0.4, PI / 30.0, PI / 30.0];
const MOVING_LOW: [f32; 5] = [-0.4, -0.4, -0.4, -PI / 30.0, -PI / 30.0];
/// Sphere centre inside the UUV search cube, radius 1..200 m, λ ∈ [0, 1].
const ESTIMATING_LOW: [f32; 5] = [0.0, 0.0, -200.0, 1.0, 0.0];
const ESTIMATING_HIGH: [f32; 5] = [200.0, 200.0, 0.0, 200.0, 1.0];
/// Three MTPs, each inside the UUV search cube x, y ∈ [0, 200], z ∈ [−200, 0].
const PLANNING_LOW: [f32; 9] = [0.0, 0.0, -200.0, 0.0, 0.0, -200.0, 0.0, 0.0, -200.0];
const PLANNING_HIGH: [f32; 9] = [200.0, 200.0, 0.0, 200.0, 200.0, 0.0, 200.0, 200.0, 0.0];

impl Role {
    /// Every role, in mission order; for tests, tools and benches that cover all.
    pub const ALL: [Role; 3] = [Role::Moving, Role::Estimating, Role::Planning];

    /// The value of `hhma.role` for this role.
    pub const fn name(self) -> &'static str {
        match self {
            Role::Moving => "moving",
            Role::Estimating => "estimating",
            Role::Planning => "planning",
        }
    }

    /// "a" or "an", whichever reads right before the role's name in a message.
    pub const fn article(self) -> &'static str {
        match self {
            Role::Estimating => "an",
            Role::Moving | Role::Planning => "a",
        }
    }

    /// Parses a `hhma.role` value; `None` for anything not in the contract.
    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Width of one observation row.
    pub const fn obs_dim(self) -> usize {
        match self {
            Role::Moving => 9,
            Role::Estimating => 31,
            Role::Planning => 34,
        }
    }

    /// Width of one action row.
    pub const fn act_dim(self) -> usize {
        match self {
            Role::Moving => 5,
            Role::Estimating => 5,
            Role::Planning => 9,
        }
    }

    /// The observation fields in column order, as written to `hhma.obs_layout`
    /// (positions in m, angles in rad, velocities in m/s and rad/s; `beta` is
    /// the detection flag and `sx, sy, sz` the sonar's target fix, `ox, oy, oz, r`
    /// the estimated target sphere). Suffixes 1..3 number the formation's UUVs.
    /// The frame of every position is [`Role::frame`].
    pub const fn obs_layout(self) -> &'static str {
        match self {
            Role::Moving => MOVING_LAYOUT,
            Role::Estimating => ESTIMATING_LAYOUT,
            Role::Planning => PLANNING_LAYOUT,
        }
    }

    /// The frame the positions of this role's observation and action are in.
    pub const fn frame(self) -> &'static str {
        match self {
            Role::Moving => {
                "the MTP vector in the UUV's heading frame (ahead along the yaw ψ, left, up); \
                 no absolute position"
            }
            Role::Estimating | Role::Planning => {
                "the formation frame: x, y from the point that centres the formation's prior \
                 in its 200 m cube, z the depth (≤ 0); actions in the same frame, inside that cube"
            }
        }
    }

    /// The action fields in column order, for messages and reports.
    pub const fn action_layout(self) -> &'static str {
        match self {
            Role::Moving => MOVING_ACTIONS,
            Role::Estimating => ESTIMATING_ACTIONS,
            Role::Planning => PLANNING_ACTIONS,
        }
    }

    /// Lower physical bound of every action component.
    pub const fn action_low(self) -> &'static [f32] {
        match self {
            Role::Moving => &MOVING_LOW,
            Role::Estimating => &ESTIMATING_LOW,
            Role::Planning => &PLANNING_LOW,
        }
    }

    /// Upper physical bound of every action component.
    pub const fn action_high(self) -> &'static [f32] {
        match self {
            Role::Moving => &MOVING_HIGH,
            Role::Estimating => &ESTIMATING_HIGH,
            Role::Planning => &PLANNING_HIGH,
        }
    }

    /// Checks one action row against this role's bounds, so the deploying
    /// computer can reject a NaN or out-of-range action and fall back to a safe
    /// default (docs/architecture.md#bad-input-is-counted-never-fatal) instead of
    /// steering a vehicle with it.
    ///
    /// A float32 rounding excess of up to 1e-5 of the range is accepted: a
    /// squashed output can land one ulp past a bound.
    pub fn check_action(self, action: &[f32]) -> Result<(), PolicyError> {
        if action.len() != self.act_dim() {
            return Err(PolicyError::ActionWidth {
                role: self,
                found: action.len(),
            });
        }
        let fields = self.action_layout().split(',');
        let bounds = self.action_low().iter().zip(self.action_high());
        for (index, ((&value, (&low, &high)), field)) in
            action.iter().zip(bounds).zip(fields).enumerate()
        {
            let slack = 1e-5 * (high - low);
            if !(value >= low - slack && value <= high + slack) {
                return Err(PolicyError::ActionOutOfContract {
                    role: self,
                    index,
                    field,
                    value,
                    low,
                    high,
                });
            }
        }
        Ok(())
    }

    /// The full contract for this role, as one sentence; every load error
    /// quotes it so the author of a refused file sees what was expected.
    pub fn contract(self) -> Contract {
        Contract(self)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Parses a role name, for `--role` options.
impl FromStr for Role {
    type Err = String;

    fn from_str(s: &str) -> Result<Role, String> {
        Role::from_name(s)
            .ok_or_else(|| format!("unknown role {s:?}; expected moving, estimating or planning"))
    }
}

/// Display form of a role's contract (see [`Role::contract`]).
#[derive(Debug, Clone, Copy)]
pub struct Contract(Role);

impl fmt::Display for Contract {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = self.0;
        write!(
            f,
            "{} {r} policy (contract {CONTRACT_VERSION}) takes input `{INPUT_NAME}` float32 [N, {}] ({}) \
             and returns output `{OUTPUT_NAME}` float32 [N, {}] ({}), with metadata {META_ROLE}={r}, \
             {META_CONTRACT}={CONTRACT_VERSION}, {META_OBS_LAYOUT}; positions in {}",
            r.article(),
            r.obs_dim(),
            r.obs_layout(),
            r.act_dim(),
            r.action_layout(),
            r.frame(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's formation keeps its corner; two side by side each get
    /// the origin that puts their part of the target region's centre at
    /// (100, 100), where the policies learnt to search.
    #[test]
    fn the_frame_centres_each_formations_prior_in_its_box() {
        let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let load = |name| Scenario::from_file(&configs.join(name)).unwrap();
        assert_eq!(frame_origin(&load("paper.toml"), 0), [0.0, 0.0]);
        let two = load("two-formations.toml");
        assert_eq!(frame_origin(&two, 0), [25.0, 0.0]);
        assert_eq!(frame_origin(&two, 1), [175.0, 0.0]);
        for f in 0..2 {
            let [x, y, ..] = two.prior(f);
            let [ox, oy] = frame_origin(&two, f);
            assert_eq!([x - ox, y - oy], [100.0, 100.0]);
        }
    }

    #[test]
    fn layouts_and_bounds_match_dimensions() {
        for role in Role::ALL {
            let fields: Vec<&str> = role.obs_layout().split(',').collect();
            assert_eq!(fields.len(), role.obs_dim(), "{role} obs layout");
            let mut unique = fields.clone();
            unique.sort_unstable();
            unique.dedup();
            assert_eq!(unique.len(), fields.len(), "{role} obs fields are unique");
            assert_eq!(role.action_layout().split(',').count(), role.act_dim());
            assert_eq!(role.action_low().len(), role.act_dim());
            assert_eq!(role.action_high().len(), role.act_dim());
            assert!(role
                .action_low()
                .iter()
                .zip(role.action_high())
                .all(|(l, h)| l < h));
            assert_eq!(Role::from_name(role.name()), Some(role));
        }
        assert_eq!(Role::from_name("steering"), None);
    }

    #[test]
    fn check_action_rejects_nan_and_out_of_range() {
        let role = Role::Estimating;
        assert!(role
            .check_action(&[100.0, 100.0, -100.0, 20.0, 0.5])
            .is_ok());
        let err = role
            .check_action(&[100.0, 100.0, -100.0, 20.0, f32::NAN])
            .unwrap_err();
        assert!(
            matches!(
                err,
                PolicyError::ActionOutOfContract {
                    index: 4,
                    field: "lambda",
                    ..
                }
            ),
            "{err}"
        );
        let err = role
            .check_action(&[100.0, 100.0, 5.0, 20.0, 0.5])
            .unwrap_err();
        assert!(
            matches!(err, PolicyError::ActionOutOfContract { index: 2, .. }),
            "{err}"
        );
        assert!(matches!(
            role.check_action(&[0.0; 4]),
            Err(PolicyError::ActionWidth { found: 4, .. })
        ));
    }
}
