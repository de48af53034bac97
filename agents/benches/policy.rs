//! Policy inference latency per call and per row, batch 1 and 64, each role,
//! on ONNX Runtime and tract.
//!
//! `ort` fixes its backend once per process, so without `HHMA_BENCH_BACKEND`
//! this bench re-runs itself once per backend (with the same arguments).
//! Per call is criterion's time; per row is that time over the batch (the
//! throughput line in elements/s). Medians land in
//! `$CARGO_TARGET_DIR/criterion/policy_<backend>_<role>/batch<N>/new/estimates.json`.

use std::process::Command;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput};
use hhma_agents::policy::{export_onnx, Backend, MlpPolicy, Policy, Role};

const BACKEND_ENV: &str = "HHMA_BENCH_BACKEND";
const BATCHES: [usize; 2] = [1, 64];
/// The fixture size the trainer uses by default.
const HIDDEN: [usize; 2] = [64, 64];

fn bench_backend(c: &mut Criterion, backend: Backend) {
    let dir = tempfile::tempdir().expect("temporary directory");
    for role in Role::ALL {
        let reference = MlpPolicy::random(role, &HIDDEN, 1);
        let path = dir.path().join(format!("{role}.onnx"));
        export_onnx(&reference, &path, &[]).expect("export the fixture");
        let mut policy = Policy::load(&path, role, backend).expect("load the fixture");
        let mut group = c.benchmark_group(format!("policy_{backend}_{role}"));
        for rows in BATCHES {
            let obs = reference.sample_observations(rows, 2);
            group.throughput(Throughput::Elements(rows as u64));
            group.bench_function(BenchmarkId::new("batch", rows), |b| {
                b.iter(|| {
                    policy
                        .run(std::hint::black_box(&obs), rows)
                        .expect("inference")
                })
            });
        }
        group.finish();
    }
}

fn main() {
    let Ok(name) = std::env::var(BACKEND_ENV) else {
        let exe = std::env::current_exe().expect("own executable");
        for &backend in Backend::BUILT {
            let status = Command::new(&exe)
                .args(std::env::args_os().skip(1))
                .env(BACKEND_ENV, backend.to_string())
                .status()
                .expect("run the bench for one backend");
            assert!(status.success(), "{backend} bench failed");
        }
        return;
    };
    let backend: Backend = name
        .parse()
        .unwrap_or_else(|e| panic!("{BACKEND_ENV}: {e}"));
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30)
        .configure_from_args();
    bench_backend(&mut c, backend);
    c.final_summary();
}
