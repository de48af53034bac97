//! Contract 2's frames, through the shipped policy files on ONNX Runtime:
//! moving a formation (its origin and every vehicle with it) changes none of
//! the three policies' actions, so a policy trained in the paper's cube
//! serves any formation of any scenario.

use std::path::PathBuf;

use hhma_agents::actor::Actor;
use hhma_agents::control::GeometricController;
use hhma_agents::control::{moving_observation, MovingController, PolicyController};
use hhma_agents::planner::{PlanInput, Planner, RlPlanner, UuvView};
use hhma_agents::policy::{PolicyFiles, Role};
use hhma_links::msg::{UuvReport, UuvSensors};
use hhma_sim::geom::Vec3;
use hhma_sim::uuv::UuvLimits;

fn shipped() -> PolicyFiles {
    PolicyFiles::in_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"))
}

fn load(role: Role) -> Box<dyn Actor> {
    Box::new(shipped().load(role).unwrap())
}

/// Three UUV reports, one with a sonar fix, in the frame of a formation at `origin`.
fn views(origin: [f32; 2]) -> [Option<UuvView>; 3] {
    let [ox, oy] = origin;
    let report = |x: f32, y: f32, z: f32, kappa: [f32; 4]| {
        Some(UuvView {
            report: UuvReport {
                tick: 7,
                pose: [x + ox, y + oy, z, 0.05, 1.2],
                vel: [1.5, 0.1, -0.2, 0.0, 0.1],
                kappa,
            },
            age: 1,
        })
    };
    [
        report(60.0, 80.0, -40.0, [1.0, 90.0 + ox, 95.0 + oy, -70.0]),
        report(120.0, 60.0, -100.0, [0.0; 4]),
        report(100.0, 150.0, -150.0, [0.0; 4]),
    ]
}

#[test]
fn shifting_a_formation_leaves_the_search_policies_actions_unchanged() {
    let shift = [200.0f32, 400.0];
    let mut at_home = RlPlanner::new(load(Role::Estimating), load(Role::Planning), [0.0, 0.0]);
    let mut moved = RlPlanner::new(
        load(Role::Estimating),
        load(Role::Planning),
        shift.map(f64::from),
    );
    let (uuvs, uuvs_moved) = (views([0.0, 0.0]), views(shift));
    let estimate = [100.0, 100.0, -100.0, 86.6];
    let plan = at_home.plan(&PlanInput {
        tick: 7,
        uuvs: &uuvs,
        reports: &[],
        oracle_target: None,
        estimate,
    });
    let plan_moved = moved.plan(&PlanInput {
        tick: 7,
        uuvs: &uuvs_moved,
        reports: &[],
        oracle_target: None,
        estimate: [
            estimate[0] + 200.0,
            estimate[1] + 400.0,
            estimate[2],
            estimate[3],
        ],
    });
    let (e, m) = (plan.estimate.unwrap(), plan_moved.estimate.unwrap());
    let back = [m[0] - 200.0, m[1] - 400.0, m[2], m[3]];
    assert!(
        (0..4).all(|k| (e[k] - back[k]).abs() < 1e-3),
        "estimate {e:?} vs moved {m:?}"
    );
    assert!(e[0] != estimate[0], "π^E moved the estimate: {e:?}");
    for (a, b) in plan.waypoints.iter().zip(&plan_moved.waypoints) {
        let (a, b) = (a[0], b[0]);
        let back = [b[0] - 200.0, b[1] - 400.0, b[2]];
        assert!(
            (0..3).all(|k| (a[k] - back[k]).abs() < 1e-3),
            "MTP {a:?} vs moved {b:?}"
        );
    }
    assert_eq!(at_home.fallbacks() + moved.fallbacks(), 0);
}

#[test]
fn moving_and_turning_a_uuv_leaves_the_moving_policys_action_unchanged() {
    let brake = GeometricController {
        limits: UuvLimits::default(),
        dt: 1.0,
    };
    let mut here = PolicyController::new(load(Role::Moving), brake.clone());
    let mut there = PolicyController::new(load(Role::Moving), brake);
    let s = UuvSensors {
        pose: [60.0, 80.0, -40.0, 0.1, 0.3],
        vel: [1.2, 0.2, -0.1, 0.02, -0.05],
        kappa: [0.0; 4],
    };
    let mtp = Vec3::new(110.0, 40.0, -90.0);
    // The same UUV and MTP 300 m east and turned 1.5 rad about the vertical
    // through the UUV.
    let (sin, cos) = 1.5f64.sin_cos();
    let (dx, dy) = (mtp.x - s.pose[0], mtp.y - s.pose[1]);
    let moved = UuvSensors {
        pose: [360.0, 80.0, -40.0, 0.1, 0.3 + 1.5],
        ..s
    };
    let mtp_moved = Vec3::new(
        360.0 + cos * dx - sin * dy,
        80.0 + sin * dx + cos * dy,
        -90.0,
    );
    let (a, b) = (
        moving_observation(&s.pose, &s.vel, &mtp),
        moving_observation(&moved.pose, &moved.vel, &mtp_moved),
    );
    assert!(
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-4),
        "{a:?} vs {b:?}"
    );
    let (u, v) = (
        here.accel(&s, &mtp, 0.0),
        there.accel(&moved, &mtp_moved, 0.0),
    );
    assert!(
        u.iter().zip(v).all(|(x, y)| (x - y).abs() < 1e-5),
        "{u:?} vs {v:?}"
    );
    assert!(u.iter().any(|x| x.abs() > 1e-3), "π^M acts: {u:?}");
    assert_eq!(here.fallbacks() + there.fallbacks(), 0);
}
