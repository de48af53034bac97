//! The `bayes` planner's cost per tick on one core: one formation's USV
//! (three reports applied, the belief's window table, three MTPs), for a
//! static target and a drifting one (12 motion layers), and eight
//! formations' planners stepped one tick each. Medians land in
//! `$CARGO_TARGET_DIR/criterion/bayes_plan/<case>/new/estimates.json`.

use std::time::Duration;

use criterion::Criterion;
use hhma_agents::planner::{BayesPlanner, PlanInput, Planner, UuvView};
use hhma_links::msg::UuvReport;
use hhma_sim::config::Scenario;

/// One tick's input: the three UUVs on circles through the target region,
/// each reporting a non-detection (the common case while searching).
fn reports(tick: u64) -> [(usize, UuvReport); 3] {
    std::array::from_fn(|i| {
        let a = tick as f32 * 0.02 + i as f32 * 2.1;
        let pose = [
            100.0 + 45.0 * a.cos(),
            100.0 + 45.0 * a.sin(),
            -70.0 - 30.0 * i as f32,
            0.0,
            a + 1.57,
        ];
        (
            i,
            UuvReport {
                tick,
                pose,
                vel: [2.0, 0.0, 0.0, 0.0, 0.0],
                kappa: [0.0; 4],
            },
        )
    })
}

fn step(planner: &mut BayesPlanner, tick: u64) {
    let reports = reports(tick);
    let uuvs = reports.map(|(_, report)| Some(UuvView { report, age: 0 }));
    let input = PlanInput {
        tick,
        uuvs: &uuvs,
        reports: &reports,
        oracle_target: None,
        estimate: [0.0; 4],
    };
    std::hint::black_box(planner.plan(&input));
}

fn main() {
    let mut c = Criterion::default()
        .measurement_time(Duration::from_secs(5))
        .configure_from_args();
    let mut group = c.benchmark_group("bayes_plan");
    let mut drifting = Scenario::default();
    drifting.target.drift_speed = 1.0;
    for (name, sc, formations) in [
        ("one_formation_static", Scenario::default(), 1),
        ("one_formation_drifting", drifting, 1),
        ("eight_formations_static", Scenario::default(), 8),
    ] {
        let mut planners: Vec<BayesPlanner> =
            (0..formations).map(|_| BayesPlanner::new(&sc, 0)).collect();
        let mut tick = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                tick += 1;
                for p in &mut planners {
                    step(p, tick);
                }
            })
        });
    }
    group.finish();
    c.final_summary();
}
