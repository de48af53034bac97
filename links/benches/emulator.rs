//! Frames decided per second by the frame emulator (target ≥ 10⁶ per core).
//!
//! Each iteration decides one batch of frames from the four senders of one formation
//! at a realistic spread of distances. `decide` is the fate decision alone (range
//! gate, two draws, delay, counters); `submit+due` adds the delivery queue.
//! Run: `cargo bench -p hhma-links --bench emulator`; criterion prints the time per
//! batch of 4096 frames and the throughput in frames/s (elements/s) as a confidence
//! interval around the mean; the median per batch is in
//! `$CARGO_TARGET_DIR/criterion/emulator/<bench>/new/estimates.json` (`median`).

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use hhma_links::config::AcousticModel;
use hhma_links::{Frame, FrameEmulator, Link, LinkConfig, VehicleId};

const BATCH: usize = 4096;

fn frames() -> Vec<Frame> {
    let senders = [
        VehicleId::Uuv { f: 0, i: 1 },
        VehicleId::Uuv { f: 0, i: 2 },
        VehicleId::Uuv { f: 0, i: 3 },
        VehicleId::Usv { f: 0 },
    ];
    (0..BATCH)
        .map(|n| {
            let src = senders[n % senders.len()];
            let d = 300.0 * (n as f64 / BATCH as f64);
            Frame {
                link: if n % 8 == 7 { Link::Rf } else { Link::Acoustic },
                src,
                dst: VehicleId::Usv { f: 0 },
                send_time: n as f64 * 0.01,
                src_pos: [d, 0.0, -50.0],
                dst_pos: [0.0, 0.0, 0.0],
                payload: vec![0; 64],
            }
        })
        .collect()
}

fn config(model: AcousticModel) -> LinkConfig {
    let preset = match model {
        AcousticModel::Simple => "lossy.toml",
        AcousticModel::Physical => "physical.toml",
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs/links")
        .join(preset);
    LinkConfig::from_toml_file(path).expect("preset loads")
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let mut group = c.benchmark_group("emulator");
    group.throughput(Throughput::Elements(BATCH as u64));
    for model in [AcousticModel::Simple, AcousticModel::Physical] {
        let cfg = config(model);
        let mut emu = FrameEmulator::new(&cfg, 7);
        group.bench_function(format!("decide/{model:?}"), |b| {
            b.iter(|| {
                for f in &frames {
                    black_box(emu.decide(black_box(f)));
                }
            })
        });
        group.bench_function(format!("submit+due/{model:?}"), |b| {
            b.iter_batched(
                || (FrameEmulator::new(&cfg, 7), frames.clone()),
                |(mut emu, batch)| {
                    for f in batch {
                        black_box(emu.submit(f));
                    }
                    black_box(emu.due(f64::INFINITY))
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
