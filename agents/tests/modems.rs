//! The vehicle computers on a shared acoustic medium, in the real mission loop
//! (paper scenario, the nanomodem preset: 640 bit/s, half-duplex, interference
//! over 4 km): under TDMA with the automatic slot nothing collides and no frame
//! arrives at a transmitting modem; without a MAC the formation's modems, all
//! sending at tick instants, collide.

use hhma_agents::mission::{run_episode, EpisodeResult, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_links::config::Mac;
use hhma_links::emulator::LinkReport;
use hhma_links::mac::{Schedule, SLOTS_PER_FORMATION};
use hhma_links::LinkConfig;
use hhma_sim::config::Scenario;
use std::path::Path;

fn acoustic(mac: Mac, planner: PlannerKind, seed: u64) -> (LinkReport, Scenario) {
    let (r, sc) = episode(mac, planner, seed);
    (r.links["acoustic"].clone(), sc)
}

fn episode(mac: Mac, planner: PlannerKind, seed: u64) -> (EpisodeResult, Scenario) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut sc = Scenario::from_file(&root.join("configs/paper.toml")).unwrap();
    sc.links = LinkConfig::from_toml_file(root.join("configs/links/nanomodem.toml")).unwrap();
    sc.links.acoustic.mac = mac;
    sc.links.acoustic.slot = 0.0;
    sc.links.validate().unwrap();
    sc.mission.max_time = 300.0;
    let r = run_episode(&EpisodeSpec {
        scenario: &sc,
        planner,
        policies: &PolicyFiles::geometric(),
        seed,
        record: false,
    })
    .unwrap();
    (r, sc)
}

#[test]
fn tdma_keeps_the_formation_collision_free() {
    for (planner, seed) in [(PlannerKind::Parallel, 3), (PlannerKind::Oracle, 4)] {
        let (a, sc) = acoustic(Mac::Tdma, planner, seed);
        assert_eq!(
            (
                a.dropped_collision,
                a.dropped_half_duplex,
                a.dropped_range,
                a.dropped_loss
            ),
            (0, 0, 0, 0),
            "{planner:?}: {a:?}"
        );
        assert_eq!(a.sent, a.delivered + a.in_flight);
        // One frame per vehicle per cycle at most: 4 vehicles, 4 slots.
        let cycle = Schedule::new(&sc.links.acoustic).slot() * SLOTS_PER_FORMATION as f64;
        let ticks = (a.sent as f64) / 4.0;
        assert!(
            ticks * cycle <= 300.0 + cycle,
            "{} frames in 300 s, cycle {cycle} s",
            a.sent
        );
        assert!(a.delivered > 0);
    }
}

#[test]
fn without_a_mac_the_formation_collides() {
    let (a, _) = acoustic(Mac::None, PlannerKind::Parallel, 3);
    assert!(a.dropped_collision > a.delivered, "{a:?}");
}

/// The oracle re-plans every UUV's waypoints every tick, but the USV's modem
/// sends one MTP per TDMA cycle: the UUV served longest ago goes first, so
/// all three move and the target is found (seed 14 once left two UUVs
/// waiting for good while the first took every slot).
#[test]
fn one_modem_serves_all_three_uuvs() {
    for seed in [14, 15, 16] {
        let (r, _) = episode(Mac::Tdma, PlannerKind::Oracle, seed);
        assert!(
            r.uuv_distances.iter().all(|&d| d > 10.0),
            "seed {seed}: {:?}",
            r.uuv_distances
        );
        assert!(r.success, "seed {seed}");
    }
}
