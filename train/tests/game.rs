//! The search task played turn by turn is the deployed mission: answered by
//! the shipped π^E and π^P it runs `run_episode`'s very episode, on one
//! formation and on two.

use hhma_agents::actor::Actor;
use hhma_agents::mission::{run_episode, EpisodeSpec};
use hhma_agents::planner::PlannerKind;
use hhma_agents::policy::{Backend, Policy, PolicyFiles, Role};
use hhma_sim::config::Scenario;
use hhma_train::moving::Preset;
use hhma_train::search::{SearchGame, SearchRewards, SearchTrainConfig, CRITIC_DIM};
use std::path::Path;

fn repo(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

fn scenario(file: &str, max_time: f64) -> Scenario {
    let mut sc = Scenario::from_file(&repo(file)).unwrap();
    sc.mission.max_time = max_time;
    sc
}

/// Every tick's rewards (r^E, r^P) per formation.
type Rewards = Vec<Vec<(f64, f64)>>;

/// Plays episode `seed` answering every turn with the shipped policies;
/// returns its outcome, every tick's rewards, the turns seen.
fn play(
    sc: &Scenario,
    seed: u64,
    rewards: &SearchRewards,
) -> (hhma_agents::mission::EpisodeResult, Rewards, usize) {
    let files = PolicyFiles::in_dir(repo("models"));
    let mut est = Policy::load(&files.estimating, Role::Estimating, Backend::Auto).unwrap();
    let mut plan = Policy::load(&files.planning, Role::Planning, Backend::Auto).unwrap();
    let mut game = SearchGame::start(sc, &files, rewards, seed).unwrap();
    let mut ticks = Vec::new();
    let mut order = Vec::new();
    let mut turns = 0;
    loop {
        let turn = game.turn().expect("a turn until the end").clone();
        assert_eq!(turn.obs.len(), turn.role.obs_dim());
        assert_eq!(turn.state.len(), CRITIC_DIM);
        order.push((turn.role, turn.formation));
        let action = match turn.role {
            Role::Estimating => est.act(&turn.obs),
            _ => plan.act(&turn.obs),
        }
        .unwrap();
        turns += 1;
        let step = game.answer(action).unwrap();
        if let Some(r) = step.rewards {
            assert_eq!(r.len(), sc.formations.len());
            ticks.push(r);
        }
        if let Some(end) = step.end {
            assert!(game.turn().is_none());
            assert!(game.answer(vec![0.0; 5]).is_err(), "no turn after the end");
            // Every tick asks π^E then π^P of each formation in turn.
            let tick: Vec<_> = (0..sc.formations.len())
                .flat_map(|f| [(Role::Estimating, f), (Role::Planning, f)])
                .collect();
            for (k, got) in order.iter().enumerate() {
                assert_eq!(*got, tick[k % tick.len()], "turn {k}");
            }
            return (end, ticks, turns);
        }
    }
}

#[test]
fn answered_by_the_shipped_policies_it_is_run_episodes_episode() {
    for (file, seeds) in [
        ("configs/paper.toml", 3..6),
        ("configs/two-formations.toml", 3..4),
    ] {
        let sc = scenario(file, 400.0);
        let default = SearchTrainConfig::preset(Preset::Default).rewards;
        let unpaid = SearchRewards {
            found_bonus: 0.0,
            ..default.clone()
        };
        for seed in seeds {
            let (got, ticks, turns) = play(&sc, seed, &default);
            let want = run_episode(&EpisodeSpec {
                scenario: &sc,
                planner: PlannerKind::Rl,
                policies: &PolicyFiles::in_dir(repo("models")),
                seed,
                record: false,
            })
            .unwrap();
            assert_eq!(got.digest, want.digest, "{file} seed {seed}");
            assert_eq!((got.success, got.ticks), (want.success, want.ticks));
            assert_eq!(turns as u64, 2 * sc.formations.len() as u64 * got.ticks);
            assert_eq!(ticks.len() as u64, got.ticks, "one score per tick");
            // The same episode scored without the success bonus differs by
            // exactly that bonus on the winning tick, and nowhere else.
            let (_, plain, _) = play(&sc, seed, &unpaid);
            let last = ticks.len() - 1;
            for (k, (a, b)) in ticks.iter().zip(&plain).enumerate() {
                let bonus = if k == last && got.success {
                    default.found_bonus
                } else {
                    0.0
                };
                for (&(ea, pa), &(eb, pb)) in a.iter().zip(b) {
                    assert_eq!((ea - eb, pa - pb), (bonus, bonus), "tick {k}");
                }
            }
        }
    }
}

#[test]
fn a_refused_answer_falls_back_and_is_counted_and_a_dropped_game_stops() {
    let sc = scenario("configs/paper.toml", 30.0);
    let files = PolicyFiles::in_dir(repo("models"));
    let rewards = SearchTrainConfig::preset(Preset::Default).rewards;
    let mut game = SearchGame::start(&sc, &files, &rewards, 1).unwrap();
    let mut refused = 0;
    let end = loop {
        let turn = game.turn().unwrap().clone();
        let width = turn.role.act_dim();
        // Every other decision is NaN, the rest out of the contract's bounds.
        let bad = if refused % 2 == 0 { f32::NAN } else { 1e9 };
        refused += 1;
        if let Some(end) = game.answer(vec![bad; width]).unwrap().end {
            break end;
        }
    };
    assert_eq!(end.ticks, 30);
    assert_eq!(end.policy_fallbacks, refused);
    // Dropped while a decision waits: the drop returns (the thread ends).
    let game = SearchGame::start(&sc, &files, &rewards, 2).unwrap();
    drop(game);
}
