//! Frames decided per second by the frame emulator (target ≥ 10⁶ per core).
//!
//! Each iteration submits one batch of frames from the four senders of one
//! formation at a realistic spread of distances and takes every one that falls
//! due: the fate decision (range gate, draws, delay, counters) and the delivery
//! queue. `Simple` and `Physical` are the `lossy` and `physical` presets (no
//! shared medium); `shared` is `physical` with everything the shared medium adds
//! on — half-duplex modems, ALOHA, collisions within 1 km with capture at 10 dB
//! and Rician fading — its frames 0.2 s apart so each sender's modem is free
//! again before its next one, as the vehicle computers ensure.
//! `submit+due` takes what is due once, after the batch; `ticked` before every
//! frame, as the mission loop does.
//! Run: `cargo bench -p hhma-links --bench emulator`; criterion prints the time per
//! batch of 4096 frames and the throughput in frames/s (elements/s) as a confidence
//! interval around the mean; the median per batch is in
//! `$CARGO_TARGET_DIR/criterion/emulator/<bench>/new/estimates.json` (`median`).

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use hhma_links::config::{Fading, Mac};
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
                send_time: n as f64 * 0.2,
                src_pos: [d, 0.0, -50.0],
                dst_pos: [0.0, 0.0, 0.0],
                payload: vec![0; 64],
            }
        })
        .collect()
}

fn preset(name: &str) -> LinkConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs/links")
        .join(name);
    LinkConfig::from_toml_file(path).expect("preset loads")
}

fn configs() -> [(&'static str, LinkConfig); 3] {
    let mut shared = preset("physical.toml");
    let a = &mut shared.acoustic;
    a.half_duplex = true;
    a.mac = Mac::Aloha;
    a.backoff = 0.1;
    a.interference_range = 1000.0;
    a.capture_db = 10.0;
    a.fading = Fading::Rician;
    a.rician_k = 3.0;
    shared.validate().expect("valid");
    [
        ("Simple", preset("lossy.toml")),
        ("Physical", preset("physical.toml")),
        ("shared", shared),
    ]
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let mut group = c.benchmark_group("emulator");
    group.throughput(Throughput::Elements(BATCH as u64));
    for (name, cfg) in configs() {
        if name != "shared" {
            group.bench_function(format!("submit+due/{name}"), |b| {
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
        // As the mission loop drives it: what is due by a frame's send time is
        // taken before the frame is submitted (so the shared medium's log stays short).
        group.bench_function(format!("ticked/{name}"), |b| {
            b.iter_batched(
                || (FrameEmulator::new(&cfg, 7), frames.clone()),
                |(mut emu, batch)| {
                    for f in batch {
                        black_box(emu.due(f.send_time));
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
