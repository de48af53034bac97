//! A sim core and one agent core per vehicle wired together in memory, on a
//! simulated clock: the whole rehearsal protocol with no session and no
//! sockets. Tests script episodes with it, and the fuzzer injects whatever it
//! likes between the real messages; what it yields must match the Zenoh
//! rehearsal, which runs the same cores.

use crate::agent::{AgentConfig, AgentCore};
use crate::lines::{ClockMode, SimEpisode, SimLine};
use crate::sim::{SimConfig, SimCore, Transmit};
use crate::Input;
use hhma_agents::computer::VehicleComputer;
use hhma_agents::mission::uuv_controller;
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{PolicyError, PolicyFiles};
use hhma_agents::uav::UavComputer;
use hhma_agents::usv::UsvComputer;
use hhma_agents::uuv::UuvComputer;
use hhma_links::{Key, Run, VehicleId};
use hhma_sim::config::Scenario;
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// The deployed computer of `id`, as the agent binaries build it.
pub fn computer(
    id: VehicleId,
    sc: &Scenario,
    planner: PlannerKind,
    files: &PolicyFiles,
) -> Result<Box<dyn VehicleComputer>, PolicyError> {
    Ok(match id {
        VehicleId::Uav => Box::new(UavComputer::new(sc)),
        VehicleId::Usv { f } => Box::new(UsvComputer::new(
            f,
            sc,
            planner.build(sc, f as usize, files)?,
        )),
        VehicleId::Uuv { .. } => Box::new(UuvComputer::new(id, sc, uuv_controller(sc, files)?)),
    })
}

/// A sim and its agents exchanging messages through queues.
pub struct Loopback {
    pub sim: SimCore,
    pub agents: BTreeMap<VehicleId, AgentCore>,
    run: Run,
    /// Messages in flight: to the sim (`None`) or to an agent.
    queue: VecDeque<(Option<VehicleId>, Input)>,
    pub now: Instant,
    /// The sim's stdout lines so far.
    pub lines: Vec<SimLine>,
}

/// The sim's configuration for `episodes` lockstep episodes of `sc` from `seed`.
pub fn lockstep(sc: &Scenario, planner: PlannerKind, seed: u64, episodes: u32) -> SimConfig {
    SimConfig {
        scenario: sc.clone(),
        planner,
        first_seed: seed,
        episodes,
        clock: ClockMode::Lockstep,
        speed: 1.0,
        tick_timeout: Duration::from_secs(2),
        wait_agents: Duration::from_secs(60),
        status_every: Duration::ZERO,
        hold_after: 5,
        trace: false,
        run: Run::new("loop").expect("a valid run name"),
        instance: 0x5157,
    }
}

fn transmit_input(t: Transmit, run: &Run) -> Input {
    Input::Sample {
        key: t.key.to_keyexpr(run),
        payload: t.payload,
        attachment: (!t.attachment.is_empty()).then_some(t.attachment),
    }
}

impl Loopback {
    /// The sim of `cfg` and every vehicle's agent (geometric controllers),
    /// all live.
    pub fn new(cfg: SimConfig) -> Self {
        let now = Instant::now();
        let run = cfg.run.clone();
        let sc = cfg.scenario.clone();
        let planner = cfg.planner;
        let sim = SimCore::new(cfg, now);
        let mut agents = BTreeMap::new();
        let mut queue = VecDeque::new();
        for (n, &id) in sim.vehicles().iter().enumerate() {
            let acfg = AgentConfig {
                id,
                run: run.clone(),
                scenario: sc.clone(),
                planner: matches!(id, VehicleId::Usv { .. }).then(|| planner.name().to_string()),
                agent: 1000 + n as u64,
            };
            let sc = sc.clone();
            let build = Box::new(move || computer(id, &sc, planner, &PolicyFiles::geometric()));
            let agent = AgentCore::new(acfg, build, now).expect("geometric computers build");
            agents.insert(id, agent);
            queue.push_back((
                None,
                Input::Liveliness {
                    key: Key::Alive(id).to_keyexpr(&run),
                    alive: true,
                },
            ));
        }
        Loopback {
            sim,
            agents,
            run,
            queue,
            now,
            lines: Vec::new(),
        }
    }

    pub fn run_name(&self) -> &Run {
        &self.run
    }

    /// The messages in flight, oldest first, with their receiver (`None`: the
    /// sim): what an eavesdropper on the network sees, to replay.
    pub fn in_flight(&self) -> impl Iterator<Item = &(Option<VehicleId>, Input)> {
        self.queue.iter()
    }

    /// Queues `input` for the sim (`None`) or an agent.
    pub fn inject(&mut self, to: Option<VehicleId>, input: Input) {
        self.queue.push_back((to, input));
    }

    /// Collects what every core wants to send into the queue.
    fn collect(&mut self) {
        while let Some(t) = self.sim.poll_transmit() {
            let to = match t.key {
                Key::Sensors(v) | Key::Welcome(v) | Key::LinkRx { dst: v, .. } => v,
                _ => continue,
            };
            self.queue
                .push_back((Some(to), transmit_input(t, &self.run)));
        }
        while let Some(line) = self.sim.poll_line() {
            self.lines.push(line);
        }
        for agent in self.agents.values_mut() {
            while let Some(t) = agent.poll_transmit() {
                if matches!(t.key, Key::HccSummary) {
                    continue;
                }
                self.queue.push_back((None, transmit_input(t, &self.run)));
            }
        }
    }

    /// Delivers one queued message, or, with none queued, moves the clock to
    /// the earliest timeout and fires it. False once nothing can happen.
    pub fn step(&mut self) -> bool {
        self.collect();
        if let Some((to, input)) = self.queue.pop_front() {
            match to {
                None => self.sim.handle(input, self.now),
                Some(v) => {
                    if let Some(a) = self.agents.get_mut(&v) {
                        a.handle(input, self.now);
                    }
                }
            }
            return true;
        }
        let next = std::iter::once(self.sim.poll_timeout())
            .chain(self.agents.values().map(AgentCore::poll_timeout))
            .flatten()
            .min();
        let Some(next) = next else { return false };
        if self.sim.outcome().is_some() {
            return false;
        }
        self.now = self.now.max(next);
        self.sim.handle_timeout(self.now);
        for a in self.agents.values_mut() {
            a.handle_timeout(self.now);
        }
        true
    }

    /// Runs until the sim is done; its episode lines.
    pub fn run_to_end(&mut self) -> Vec<SimEpisode> {
        while self.sim.outcome().is_none() && self.step() {}
        self.collect();
        self.lines
            .iter()
            .filter_map(|l| match l {
                SimLine::Episode(e) => Some((**e).clone()),
                _ => None,
            })
            .collect()
    }
}
