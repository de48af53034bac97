//! One world step per UUV: kinematics + sonar + Eq. 4 noise (issue target:
//! ≥ 3 million UUV-steps per second per core), and a whole-world tick.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use hhma_links::msg::Command;
use hhma_sim::config::Scenario;
use hhma_sim::geom::Vec3;
use hhma_sim::rng::stream;
use hhma_sim::sonar;
use hhma_sim::uuv::UuvState;
use hhma_sim::world::{Commands, Starts, World};
use std::hint::black_box;

fn uuv_steps(c: &mut Criterion) {
    let sc = Scenario::default();
    const N: usize = 1024;
    let mut rng = stream(1, "bench", 0);
    // UUVs around the target so most sonar reads detect it and draw noise.
    let target = Vec3::new(100.0, 100.0, -100.0);
    let mut uuvs: Vec<UuvState> = (0..N)
        .map(|k| {
            let a = k as f64 * 0.37;
            UuvState::at_rest(target + Vec3::new(-30.0 * a.cos(), -30.0 * a.sin(), 0.0), a)
        })
        .collect();
    let accel = [0.1, 0.0, -0.05, 0.0, 0.01];
    let mut g = c.benchmark_group("uuv");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("step+sonar+noise x1024", |b| {
        b.iter(|| {
            let mut detected = 0.0;
            for u in uuvs.iter_mut() {
                u.step(&accel, &sc.uuv, 1.0);
                detected += sonar::sense(&sc.sonar, u, &target, &mut rng)[0];
            }
            black_box(detected)
        })
    });
    g.finish();
}

fn world_tick(c: &mut Criterion) {
    let sc = Scenario::default();
    let mut world = World::new(&sc, 1, &Starts::Random, false);
    let cmds: Commands = world
        .vehicles()
        .into_iter()
        .map(|v| match v {
            hhma_links::VehicleId::Uuv { .. } => (v, Command::UuvAccel([0.1, 0.0, 0.0, 0.0, 0.01])),
            _ => (v, Command::Hold),
        })
        .collect();
    c.bench_function("world tick (1 UAV, 1 USV, 3 UUVs)", |b| {
        b.iter(|| {
            black_box(world.sense());
            world.advance(&cmds);
        })
    });
}

criterion_group!(benches, uuv_steps, world_tick);
criterion_main!(benches);
