//! The rehearsal protocol driven in memory ([`Loopback`]): the sim core and
//! one agent core per vehicle, scripted tick by tick, with forged, late,
//! duplicate and junk inputs in between. What must hold: the episode equals
//! the in-process loop's bit for bit, every attack is counted under its cause,
//! and nothing panics.

use hhma_agents::mission::{run_episode, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::PolicyFiles;
use hhma_links::msg::{
    Actuators, Command, LinkMsg, MtpCommand, Override, OverrideAction, UuvReport,
};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::{Key, Link, VehicleId};
use hhma_rehearsal::lines::{ClockMode, SimEpisode};
use hhma_rehearsal::loopback::{lockstep, Loopback};
use hhma_rehearsal::sim::SimConfig;
use hhma_rehearsal::tags::{
    self, ActuatorsTag, EpisodeTag, Hello, RxTag, SensorsTag, TxTag, Verdict, Welcome,
};
use hhma_rehearsal::Input;
use hhma_sim::config::Scenario;

const UUV1: VehicleId = VehicleId::Uuv { f: 0, i: 1 };
const USV: VehicleId = VehicleId::Usv { f: 0 };

fn short() -> Scenario {
    let mut sc = Scenario::default();
    sc.mission.max_time = 120.0;
    sc
}

fn in_process(sc: &Scenario, planner: PlannerKind, seed: u64) -> String {
    run_episode(&EpisodeSpec {
        scenario: sc,
        planner,
        policies: &PolicyFiles::geometric(),
        seed,
        record: false,
    })
    .unwrap()
    .digest
}

fn one(lb: &mut Loopback) -> SimEpisode {
    let mut eps = lb.run_to_end();
    assert_eq!(lb.sim.outcome(), Some(Ok(())), "{:?}", lb.sim.outcome());
    assert_eq!(eps.len(), 1);
    eps.remove(0)
}

fn sample(key: String, body: Body, tick: u64, sender: VehicleId, tag: Option<Vec<u8>>) -> Input {
    Input::Sample {
        key,
        payload: wire::encode(&Envelope { tick, sender, body }),
        attachment: tag,
    }
}

#[test]
fn lockstep_over_the_cores_equals_the_in_process_loop() {
    let sc = short();
    for planner in [
        PlannerKind::Parallel,
        PlannerKind::Oracle,
        PlannerKind::ExtendedSquare,
    ] {
        for seed in [1, 2, 3] {
            let mut lb = Loopback::new(lockstep(&sc, planner, seed, 1));
            let ep = one(&mut lb);
            assert_eq!(
                ep.result.digest,
                in_process(&sc, planner, seed),
                "{planner} seed {seed}"
            );
            assert_eq!(ep.total_misses(), 0);
            assert_eq!(ep.dropped.total(), 0, "{:?}", ep.dropped);
        }
    }
}

#[test]
fn two_formations_and_several_episodes_match_too() {
    let mut sc: Scenario = Scenario::from_file(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/two-formations.toml"
    )))
    .unwrap();
    sc.mission.max_time = 60.0;
    let mut lb = Loopback::new(lockstep(&sc, PlannerKind::Parallel, 5, 3));
    let eps = lb.run_to_end();
    assert_eq!(eps.len(), 3);
    for (k, ep) in eps.iter().enumerate() {
        assert_eq!(
            ep.result.digest,
            in_process(&sc, PlannerKind::Parallel, 5 + k as u64)
        );
    }
}

/// Runs seed 1 with `attack` injected before tick `at`, and checks the digest
/// is the clean run's; returns the episode line and the agents' drops.
fn attacked(
    at: u64,
    attack: impl Fn(&Loopback) -> Vec<(Option<VehicleId>, Input)>,
) -> (SimEpisode, Loopback) {
    let sc = short();
    let mut lb = Loopback::new(lockstep(&sc, PlannerKind::Parallel, 1, 1));
    let mut done = false;
    while lb.sim.outcome().is_none() && lb.step() {
        let started = lb.agents[&UUV1].stepped() >= at;
        if started && !done {
            for (to, input) in attack(&lb) {
                lb.inject(to, input);
            }
            done = true;
        }
    }
    assert!(done, "the attack ran");
    let ep = one(&mut lb);
    assert_eq!(
        ep.result.digest,
        in_process(&sc, PlannerKind::Parallel, 1),
        "the attack changed the episode"
    );
    (ep, lb)
}

#[test]
fn a_frame_to_a_vehicle_the_scenario_lacks_is_counted_not_fatal() {
    let (ep, _) = attacked(3, |lb| {
        let run = lb.run_name().clone();
        let report = LinkMsg::Report(UuvReport {
            tick: 3,
            pose: [0.0; 5],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        });
        let to = |dst| {
            sample(
                Key::LinkTx {
                    link: Link::Acoustic,
                    src: UUV1,
                }
                .to_keyexpr(&run),
                Body::Link(report.clone()),
                3,
                UUV1,
                Some(tags::encode(&TxTag {
                    agent: 0,
                    dst,
                    index: 0,
                })),
            )
        };
        vec![
            (None, to(VehicleId::Uuv { f: 0, i: 4 })),
            (None, to(VehicleId::Usv { f: 7 })),
        ]
    });
    assert_eq!(ep.dropped.not_in_scenario, 2, "{:?}", ep.dropped);
}

#[test]
fn spoofed_actuators_and_frames_from_another_process_are_unbound() {
    let (ep, _) = attacked(4, |lb| {
        let run = lb.run_name().clone();
        let act = |tick| {
            sample(
                Key::Actuators(UUV1).to_keyexpr(&run),
                Body::Actuators(Actuators {
                    tick,
                    frames_sent: 0,
                    command: Command::UuvAccel([1.0, 0.0, 0.0, 0.0, 0.0]),
                    policy_fallbacks: 0,
                }),
                tick,
                UUV1,
                Some(tags::encode(&ActuatorsTag { agent: 666 })),
            )
        };
        (3..8).map(|t| (None, act(t))).collect()
    });
    assert_eq!(ep.dropped.unbound, 5, "{:?}", ep.dropped);
}

#[test]
fn forged_waypoints_on_an_rx_key_cannot_lock_a_uuv_out() {
    let (_, lb) = attacked(3, |lb| {
        let run = lb.run_name().clone();
        let mtp = LinkMsg::Mtp(MtpCommand {
            seq: u32::MAX,
            waypoints: vec![[10.0, 10.0, -10.0]],
        });
        let tag = RxTag {
            episode: EpisodeTag {
                sim: 0x5157,
                episode: 0,
            },
            tick: 5,
            index: 9,
        };
        vec![(
            Some(UUV1),
            sample(
                Key::LinkRx {
                    link: Link::Acoustic,
                    dst: UUV1,
                }
                .to_keyexpr(&run),
                Body::Link(mtp),
                4,
                USV,
                Some(tags::encode(&tag)),
            ),
        )]
    });
    assert_eq!(
        lb.agents[&UUV1].drops().bad_value,
        1,
        "{:?}",
        lb.agents[&UUV1].drops()
    );
}

#[test]
fn sensors_from_far_episodes_and_ticks_are_dropped_without_a_stall() {
    let (ep, lb) = attacked(3, |lb| {
        let run = lb.run_name().clone();
        let body = Body::UuvSensors(hhma_links::msg::UuvSensors {
            pose: [0.0; 5],
            vel: [0.0; 5],
            kappa: [0.0; 4],
        });
        let sensors = |episode, tick| {
            let tag = SensorsTag {
                episode: EpisodeTag {
                    sim: 0x5157,
                    episode,
                },
                rx_frames: Some(0),
            };
            (
                Some(UUV1),
                sample(
                    Key::Sensors(UUV1).to_keyexpr(&run),
                    body.clone(),
                    tick,
                    UUV1,
                    Some(tags::encode(&tag)),
                ),
            )
        };
        vec![
            sensors(u32::MAX, 5),
            sensors(0, u64::MAX),
            sensors(0, 10_000),
        ]
    });
    let d = lb.agents[&UUV1].drops();
    assert_eq!(d.out_of_window, 3, "{d:?}");
    assert_eq!(ep.total_misses(), 0);
}

#[test]
fn operator_overrides_that_are_not_finite_or_not_in_the_region_are_refused() {
    let (_, lb) = attacked(2, |lb| {
        let run = lb.run_name().clone();
        let o = |e| {
            let o = Override {
                formation: 0,
                action: OverrideAction::Estimate(e),
            };
            (
                Some(VehicleId::Uav),
                sample(
                    Key::HccOverride.to_keyexpr(&run),
                    Body::Link(LinkMsg::Override(o)),
                    0,
                    VehicleId::Uav,
                    None,
                ),
            )
        };
        vec![
            o([f32::NAN, 1.0, 1.0, 1.0]),
            o([100.0, 100.0, -90.0, -1.0]),
            o([1e9, 100.0, -90.0, 5.0]),
        ]
    });
    assert_eq!(lb.agents[&VehicleId::Uav].drops().bad_value, 3);
}

#[test]
fn junk_oversize_and_undecodable_inputs_are_counted() {
    let (ep, _) = attacked(2, |lb| {
        let run = lb.run_name().clone();
        let key = Key::LinkTx {
            link: Link::Acoustic,
            src: UUV1,
        }
        .to_keyexpr(&run);
        vec![
            (
                None,
                Input::Sample {
                    key: key.clone(),
                    payload: vec![0; 10 << 20],
                    attachment: None,
                },
            ),
            (
                None,
                Input::Sample {
                    key: key.clone(),
                    // A valid header, then junk.
                    payload: [
                        &hhma_links::wire::MAGIC[..],
                        &[hhma_links::wire::VERSION],
                        b"junk",
                    ]
                    .concat(),
                    attachment: None,
                },
            ),
            (
                None,
                Input::Sample {
                    key: "hhma/loop/nonsense".into(),
                    payload: vec![],
                    attachment: None,
                },
            ),
        ]
    });
    assert_eq!(ep.dropped.oversize, 1, "{:?}", ep.dropped);
    assert_eq!(ep.dropped.undecodable, 1);
    assert_eq!(ep.dropped.unknown_key, 1);
}

#[test]
fn a_second_process_cannot_take_a_bound_vehicle() {
    let (ep, _) = attacked(2, |lb| {
        let run = lb.run_name().clone();
        let hello = Hello {
            agent: 4242,
            scenario: lb.sim.scenario_hash().to_string(),
            planner: None,
        };
        vec![(
            None,
            Input::Sample {
                key: Key::Hello(UUV1).to_keyexpr(&run),
                payload: tags::encode(&hello),
                attachment: None,
            },
        )]
    });
    assert_eq!(ep.dropped.unbound, 1, "{:?}", ep.dropped);
}

#[test]
fn an_agent_with_another_scenario_is_refused_with_both_hashes() {
    let sc = short();
    let mut lb = Loopback::new(lockstep(&sc, PlannerKind::Parallel, 1, 1));
    let run = lb.run_name().clone();
    let hello = Hello {
        agent: 77,
        scenario: "0123456789abcdef".into(),
        planner: None,
    };
    lb.inject(
        None,
        Input::Sample {
            key: Key::Hello(UUV1).to_keyexpr(&run),
            payload: tags::encode(&hello),
            attachment: None,
        },
    );
    let ep = one(&mut lb);
    assert_eq!(ep.dropped.mismatch, 1);
}

#[test]
fn a_silent_vehicle_misses_its_ticks_then_holds() {
    let sc = short();
    let mut lb = Loopback::new(lockstep(&sc, PlannerKind::Parallel, 1, 1));
    // The agent exists but never hears anything after tick 10: the sim waits
    // out each tick's timeout for it.
    while lb.agents[&UUV1].stepped() < 10 {
        assert!(lb.step());
    }
    lb.agents.remove(&UUV1);
    let ep = one(&mut lb);
    let misses = ep.misses["f0/uuv1"];
    // Its tick-9 actuators may still have been in its outbox.
    let lost = ep.result.ticks - 10;
    assert!(misses == lost || misses == lost + 1, "{:?}", ep.misses);
    assert_eq!(
        ep.held["f0/uuv1"],
        misses - 4,
        "held from the fifth miss on"
    );
    assert_eq!(ep.total_misses(), misses);
}

#[test]
fn a_standing_binding_is_undone_by_no_hello_or_welcome_anyone_could_send() {
    let (ep, lb) = attacked(3, |lb| {
        let run = lb.run_name().clone();
        let real = lb.agents[&UUV1].instance();
        // uuv1's own instance, sniffed from its tags, with another scenario.
        let hello = Hello {
            agent: real,
            scenario: "0123456789abcdef".into(),
            planner: None,
        };
        let welcome = |sim, verdict| Welcome {
            agent: real,
            sim,
            episode: 0,
            tick: 3,
            verdict,
        };
        let refusal = Verdict::Mismatch("forged".into());
        let to_uuv1 = |w: &Welcome| {
            (
                Some(UUV1),
                Input::Sample {
                    key: Key::Welcome(UUV1).to_keyexpr(&run),
                    payload: tags::encode(w),
                    attachment: None,
                },
            )
        };
        vec![
            (
                None,
                Input::Sample {
                    key: Key::Hello(UUV1).to_keyexpr(&run),
                    payload: tags::encode(&hello),
                    attachment: None,
                },
            ),
            // Welcomes it never asked for: the sim's refusal, another sim's.
            to_uuv1(&welcome(0x5157, refusal.clone())),
            to_uuv1(&welcome(0x5157, Verdict::Taken("forged".into()))),
            to_uuv1(&welcome(0xbad, refusal)),
            to_uuv1(&welcome(0xbad, Verdict::Accepted)),
        ]
    });
    assert_eq!(ep.dropped.mismatch, 1, "{:?}", ep.dropped);
    let uuv1 = &lb.agents[&UUV1];
    assert_eq!(uuv1.fatal(), None);
    assert_eq!(uuv1.drops().unbound, 4, "{:?}", uuv1.drops());
    assert_eq!(ep.total_misses(), 0);
}

/// Where uuv1 ends the episode when a forged waypoint command reaches it at
/// tick 31 (`forge`), or `None` for the clean run.
fn uuv1_end(forge: Option<[f32; 3]>) -> [f64; 3] {
    let mut cfg = lockstep(&short(), PlannerKind::Parallel, 1, 1);
    cfg.trace = true;
    let mut lb = Loopback::new(cfg);
    let mut done = forge.is_none();
    while lb.sim.outcome().is_none() && lb.step() {
        let Some(point) = forge.filter(|_| !done && lb.agents[&UUV1].stepped() >= 30) else {
            continue;
        };
        // The legal sequence number for tick 31 (at most tick + 1), with the
        // sim's instance read off any sensors: obeyed, as a real one would be.
        let mtp = LinkMsg::Mtp(MtpCommand {
            seq: 32,
            waypoints: vec![point],
        });
        let tag = RxTag {
            episode: EpisodeTag {
                sim: 0x5157,
                episode: 0,
            },
            tick: 31,
            index: 200,
        };
        let key = Key::LinkRx {
            link: Link::Acoustic,
            dst: UUV1,
        }
        .to_keyexpr(lb.run_name());
        let input = sample(key, Body::Link(mtp), 31, USV, Some(tags::encode(&tag)));
        lb.inject(Some(UUV1), input);
        done = true;
    }
    let ep = one(&mut lb);
    let last = ep.trace.expect("a trace").pop().expect("some ticks");
    let p = last.uuvs[0].pose;
    [p[0], p[1], p[2]]
}

#[test]
fn one_forged_waypoint_command_lasts_until_the_usvs_next() {
    let point = [200.0f32, 200.0, -190.0];
    let away = |p: [f64; 3]| {
        (0..3)
            .map(|k| (p[k] - point[k] as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (clean, forged) = (away(uuv1_end(None)), away(uuv1_end(Some(point))));
    // Obeyed for the few ticks until the USV's next command (at most its
    // resend period), not parked there for the 89 ticks left.
    assert!(
        forged > clean - 20.0,
        "uuv1 ends {forged:.0} m from the forged point, {clean:.0} m in the clean run"
    );
}

fn realtime(seed: u64) -> SimConfig {
    let mut cfg = lockstep(&short(), PlannerKind::Parallel, seed, 1);
    cfg.clock = ClockMode::Realtime;
    cfg
}

fn is_link_frame(input: &Input) -> bool {
    matches!(input, Input::Sample { key, .. } if key.contains("/link/"))
}

#[test]
fn realtime_replays_of_link_frames_are_counted_and_change_nothing() {
    // Real time on the loopback's simulated clock is reproducible.
    let mut reference = Loopback::new(realtime(1));
    let clean = one(&mut reference);
    let mut lb = Loopback::new(realtime(1));
    let (mut early, mut later, mut replayed) = (Vec::new(), Vec::new(), 0);
    let mut old_sent = false;
    while lb.sim.outcome().is_none() && lb.step() {
        let stepped = lb.agents[&UUV1].stepped();
        let fresh: Vec<_> = lb
            .in_flight()
            .filter(|(_, i)| is_link_frame(i))
            .cloned()
            .collect();
        if stepped < 10 {
            for m in fresh {
                if !early.contains(&m) {
                    early.push(m);
                }
            }
        } else if (60..70).contains(&stepped) {
            // Every frame again, once its first copy was taken.
            for m in fresh {
                if !later.contains(&m) {
                    later.push(m.clone());
                    lb.inject(m.0, m.1);
                    replayed += 1;
                }
            }
        }
        if stepped >= 60 && !old_sent {
            // Frames of the first ten ticks, 50 ticks later.
            for (to, input) in early.clone() {
                lb.inject(to, input);
            }
            old_sent = true;
        }
    }
    assert!(replayed > 0 && !early.is_empty());
    let ep = one(&mut lb);
    assert_eq!(
        ep.result.links, clean.result.links,
        "a replay was submitted again"
    );
    assert_eq!(ep.result.digest, clean.result.digest);
    let drops = |lb: &Loopback, ep: &SimEpisode| {
        lb.agents.values().map(|a| a.drops().total()).sum::<u64>() + ep.dropped.total()
    };
    let counted = drops(&lb, &ep) - drops(&reference, &clean);
    assert_eq!(
        counted,
        (early.len() + replayed) as u64,
        "every replay counted once: sim {:?}",
        ep.dropped
    );
}
