//! UUV motion controllers: what turns "go to this point" into actuator commands.
//!
//! [`GeometricController`] is the deterministic reference controller (the ONNX
//! moving policy π^M replaces it behind the [`MovingController`] trait).
//! [`PolicyController`] runs it. [`ideal_step`] is the paper's point-mass
//! baseline motion.

use crate::actor::{Actor, Guard};
use crate::policy::Role;
use hhma_links::msg::{Command, UuvSensors};
use hhma_sim::geom::{j1, wrap_angle, Vec3};
use hhma_sim::uuv::UuvLimits;

/// Turns the UUV's own state and its current MTP into accelerations.
pub trait MovingController: Send {
    /// Accelerations a = [u̇, v̇, ẇ, q̇, ṙ] that move the UUV towards `mtp`, where
    /// `then` is the length of path still queued after it (a controller may carry
    /// speed through an intermediate waypoint).
    fn accel(&mut self, s: &UuvSensors, mtp: &Vec3, then: f64) -> [f64; 5];
    /// Policy actions replaced by a safe default so far (policy controllers only).
    fn fallbacks(&self) -> u64 {
        0
    }
}

/// Speed that still allows stopping within `dist` at deceleration `a` (with margin).
fn braking_speed(dist: f64, a: f64, cap: f64) -> f64 {
    (0.8 * (2.0 * a * dist.max(0.0)).sqrt()).min(cap)
}

/// A deterministic geometric controller within the UUV's bounds: it points the
/// bow (and so the forward-looking sonar) along the horizontal direction of travel,
/// keeps the pitch level, and drives the body velocity towards an earth-frame
/// velocity aimed at the MTP whose magnitude is limited so the UUV can still brake.
#[derive(Clone, Debug)]
pub struct GeometricController {
    pub limits: UuvLimits,
    pub dt: f64,
}

impl GeometricController {
    /// Body accelerations that bring ν to `want` = [u, v, w, q, r] within the bounds.
    fn towards(&self, s: &UuvSensors, want: [f64; 5]) -> [f64; 5] {
        std::array::from_fn(|k| {
            let w = want[k].clamp(-self.limits.v_bound[k], self.limits.v_bound[k]);
            ((w - s.vel[k]) / self.dt).clamp(-self.limits.a_bound[k], self.limits.a_bound[k])
        })
    }

    /// Brakes to rest and levels out.
    pub fn hold(&self, s: &UuvSensors) -> [f64; 5] {
        let theta = s.pose[3];
        let q = -theta.signum()
            * braking_speed(theta.abs(), self.limits.a_bound[3], self.limits.v_bound[3]);
        self.towards(s, [0.0, 0.0, 0.0, q, 0.0])
    }
}

impl MovingController for GeometricController {
    fn accel(&mut self, s: &UuvSensors, mtp: &Vec3, then: f64) -> [f64; 5] {
        let lim = &self.limits;
        let pos = Vec3::new(s.pose[0], s.pose[1], s.pose[2]);
        let e = mtp - pos;
        let dist = e.norm();
        let (theta, psi) = (s.pose[3], s.pose[4]);
        // Heading: face the horizontal direction of the MTP unless nearly above it.
        let horiz = e.x.hypot(e.y);
        let yaw_err = if horiz > 2.0 {
            wrap_angle(e.y.atan2(e.x) - psi)
        } else {
            0.0
        };
        let r = yaw_err.signum() * braking_speed(yaw_err.abs(), lim.a_bound[4], lim.v_bound[4]);
        let q = -theta.signum() * braking_speed(theta.abs(), lim.a_bound[3], lim.v_bound[3]);
        // Translation: an earth velocity towards the MTP, slow enough to stop at the
        // end of the queued path; slower while the bow is far off the track.
        let speed = braking_speed(dist + then, lim.a_bound[0], lim.v_bound[0]);
        let align = if horiz > 2.0 {
            yaw_err.cos().max(0.3)
        } else {
            1.0
        };
        let v_earth = if dist > 1e-9 {
            e * (speed * align / dist)
        } else {
            Vec3::zeros()
        };
        let v_body = j1(theta, psi).transpose() * v_earth;
        self.towards(s, [v_body.x, v_body.y, v_body.z, q, r])
    }
}

/// The moving policy's observation (contract 2, [`Role::Moving`]): pitch θ,
/// body velocities ν = [u, v, w, q, r], and the vector to the MTP in the
/// UUV's heading frame — ahead along ψ, to the left, and up. Nothing in it
/// depends on where the UUV is or which way it faces, so one policy serves
/// every formation and every part of a box; the trainer and every computer
/// that runs π^M build it here.
pub fn moving_observation(pose: &[f64; 5], vel: &[f64; 5], mtp: &Vec3) -> [f32; MOVING_OBS] {
    let (dx, dy, dz) = (mtp.x - pose[0], mtp.y - pose[1], mtp.z - pose[2]);
    let (sin, cos) = pose[4].sin_cos();
    let ahead = cos * dx + sin * dy;
    let left = -sin * dx + cos * dy;
    let [u, v, w, q, r] = *vel;
    [pose[3], u, v, w, q, r, ahead, left, dz].map(|x| x as f32)
}

/// Width of [`moving_observation`].
pub const MOVING_OBS: usize = Role::Moving.obs_dim();

/// The moving policy π^M as a controller on [`moving_observation`]; the action
/// is the body accelerations. A refused action brakes to rest instead (the
/// geometric controller's hold).
pub struct PolicyController {
    actor: Box<dyn Actor>,
    guard: Guard,
    brake: GeometricController,
}

impl PolicyController {
    pub fn new(actor: Box<dyn Actor>, brake: GeometricController) -> Self {
        PolicyController {
            actor,
            guard: Guard::new(Role::Moving),
            brake,
        }
    }
}

impl MovingController for PolicyController {
    fn accel(&mut self, s: &UuvSensors, mtp: &Vec3, _then: f64) -> [f64; 5] {
        let obs = moving_observation(&s.pose, &s.vel, mtp);
        match self.guard.check(&mut *self.actor, &obs) {
            Some(a) => std::array::from_fn(|k| a[k] as f64),
            None => self.brake.hold(s),
        }
    }

    fn fallbacks(&self) -> u64 {
        self.guard.fallbacks()
    }
}

/// The ideal point-mass motion: move up to `speed·dt` along `path` (passing through
/// waypoints within the tick), face the direction of travel. Returns the command
/// and how many waypoints of `path` were reached.
pub fn ideal_step(s: &UuvSensors, path: &[Vec3], speed: f64, dt: f64) -> (Command, usize) {
    let start = Vec3::new(s.pose[0], s.pose[1], s.pose[2]);
    let mut p = start;
    let mut budget = speed * dt;
    let mut reached = 0;
    for wp in path {
        let d = (wp - p).norm();
        if d <= budget {
            p = *wp;
            budget -= d;
            reached += 1;
        } else {
            p += (wp - p) * (budget / d);
            break;
        }
    }
    let step = p - start;
    let heading = if step.x.hypot(step.y) > 1e-9 {
        step.y.atan2(step.x)
    } else {
        s.pose[4]
    };
    (
        Command::UuvVelocity {
            vel: (step / dt).into(),
            heading,
        },
        reached,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use hhma_sim::uuv::UuvState;

    fn sensors(s: &UuvState) -> UuvSensors {
        UuvSensors {
            pose: s.pose,
            vel: s.vel,
            kappa: [0.0; 4],
        }
    }

    #[test]
    fn geometric_controller_reaches_points_within_one_metre() {
        let lim = UuvLimits::default();
        let mut c = GeometricController {
            limits: lim.clone(),
            dt: 1.0,
        };
        for (start, psi, goal) in [
            (
                Vec3::new(10.0, 10.0, -10.0),
                0.0,
                Vec3::new(150.0, 170.0, -120.0),
            ),
            (
                Vec3::new(100.0, 100.0, -100.0),
                2.0,
                Vec3::new(90.0, 95.0, -101.0),
            ),
            (
                Vec3::new(0.0, 200.0, -200.0),
                -1.0,
                Vec3::new(0.0, 200.0, 0.0),
            ),
        ] {
            let mut s = UuvState::at_rest(start, psi);
            let mut t = 0;
            while (s.position() - goal).norm() >= 1.0 {
                let a = c.accel(&sensors(&s), &goal, 0.0);
                s.step(&a, &lim, 1.0);
                t += 1;
                assert!(
                    t < 600,
                    "did not reach {goal:?} from {start:?}: at {:?}",
                    s.position()
                );
            }
        }
    }

    #[test]
    fn the_moving_observation_ignores_position_and_heading() {
        let pose = [40.0, 70.0, -60.0, 0.2, 0.7];
        let vel = [1.0, -0.3, 0.2, 0.05, -0.1];
        let mtp = Vec3::new(90.0, 20.0, -30.0);
        let obs = moving_observation(&pose, &vel, &mtp);
        // The MTP is 50 m east, 50 m south, 30 m up; the bow points 0.7 rad left of east.
        let (s, c) = 0.7f64.sin_cos();
        let want = [
            0.2,
            1.0,
            -0.3,
            0.2,
            0.05,
            -0.1,
            50.0 * c - 50.0 * s,
            -50.0 * s - 50.0 * c,
            30.0,
        ];
        assert!(
            obs.iter()
                .zip(want)
                .all(|(o, w)| (*o as f64 - w).abs() < 1e-5),
            "{obs:?}"
        );
        // Move both 300 m east and 40 m down, and turn both by 2 rad about the vertical.
        let turn = |x: f64, y: f64| {
            let (s, c) = 2.0f64.sin_cos();
            (c * x - s * y + 300.0, s * x + c * y)
        };
        let (px, py) = turn(pose[0], pose[1]);
        let (mx, my) = turn(mtp.x, mtp.y);
        let moved = [px, py, pose[2] - 40.0, pose[3], pose[4] + 2.0];
        let again = moving_observation(&moved, &vel, &Vec3::new(mx, my, mtp.z - 40.0));
        assert!(
            obs.iter().zip(again).all(|(a, b)| (a - b).abs() < 1e-4),
            "{obs:?} vs {again:?}"
        );
    }

    #[test]
    fn a_refused_policy_action_brakes_instead() {
        use crate::actor::testing::Fixed;
        let lim = UuvLimits::default();
        let brake = GeometricController {
            limits: lim.clone(),
            dt: 1.0,
        };
        let mut s = UuvState::at_rest(Vec3::new(10.0, 10.0, -10.0), 0.0);
        s.vel = [1.0, 0.0, 0.0, 0.0, 0.0];
        let goal = Vec3::new(50.0, 10.0, -10.0);
        let obs = moving_observation(&s.pose, &s.vel, &goal);
        assert_eq!(&obs[6..], &[40.0, 0.0, 0.0]);
        let good = vec![0.1, 0.0, 0.0, 0.0, 0.0];
        let mut c = PolicyController::new(Box::new(Fixed(Ok(good))), brake.clone());
        assert_eq!(
            c.accel(&sensors(&s), &goal, 0.0),
            [0.1f32 as f64, 0.0, 0.0, 0.0, 0.0]
        );
        let mut c = PolicyController::new(Box::new(Fixed(Ok(vec![f32::NAN; 5]))), brake.clone());
        assert_eq!(c.accel(&sensors(&s), &goal, 0.0), brake.hold(&sensors(&s)));
        assert_eq!(c.fallbacks(), 1);
    }

    #[test]
    fn ideal_step_walks_through_waypoints() {
        let s = UuvState::at_rest(Vec3::new(0.0, 0.0, -20.0), 0.0);
        let path = [Vec3::new(1.0, 0.0, -20.0), Vec3::new(1.0, 3.0, -20.0)];
        let (cmd, reached) = ideal_step(&sensors(&s), &path, 2.0, 1.0);
        assert_eq!(reached, 1);
        match cmd {
            Command::UuvVelocity { vel, heading } => {
                assert!((Vec3::from(vel) - Vec3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
                assert!((heading - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }
}
