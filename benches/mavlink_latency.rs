//! The MAVLink gateway's added latency (docs/mavlink.md): from a formation
//! summary put on `hcc/summary` (where the UAV agent puts it) to the
//! GLOBAL_POSITION_INT it becomes at a ground station's UDP socket, through a
//! real `hhma mavlink --every 0` process and a real Zenoh router on loopback.
//! One summary in flight at a time; prints p50 and p99.
//!
//! `cargo bench --bench mavlink_latency [-- N]` (N summaries, default 2000).

use hhma_links::msg::{FormationSummary, HccSummary, LinkMsg};
use hhma_links::wire::{self, Body, Envelope};
use hhma_links::VehicleId;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `f0/uuv1`'s system id and the message id of GLOBAL_POSITION_INT.
const UUV1: u8 = 3;
const GLOBAL_POSITION_INT: u32 = 33;

fn summary(tick: u64) -> Vec<u8> {
    let x = (tick % 100) as f32;
    let f = FormationSummary {
        formation: 0,
        tick,
        usv: [100.0, 100.0],
        estimate: [100.0, 100.0, -100.0, 50.0],
        uuvs: vec![[x, 20.0, -30.0], [50.0, 50.0, -50.0], [60.0, 60.0, -60.0]],
        detections: Vec::new(),
        overridden: false,
    };
    wire::encode(&Envelope {
        tick,
        sender: VehicleId::Uav,
        body: Body::Link(LinkMsg::Hcc(HccSummary {
            tick,
            formations: vec![f],
        })),
    })
}

/// The `time_boot_ms` of a MAVLink 2 GLOBAL_POSITION_INT frame from `f0/uuv1`
/// (header: magic, length, two flag bytes, sequence, system, component, a
/// 3-byte message id; the payload starts with `time_boot_ms`).
fn uuv1_position_time(frame: &[u8]) -> Option<u32> {
    let header = frame.get(..14)?;
    let id = u32::from_le_bytes([header[7], header[8], header[9], 0]);
    (header[0] == 0xfd && header[5] == UUV1 && id == GLOBAL_POSITION_INT)
        .then(|| u32::from_le_bytes([header[10], header[11], header[12], header[13]]))
}

fn main() {
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(2000);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("mode", "\"router\"").unwrap();
        cfg.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
            .unwrap();
        cfg.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        let session = zenoh::open(cfg).await.unwrap();
        let gcs = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let mut gateway = Command::new(env!("CARGO_BIN_EXE_hhma"))
            .args(["mavlink", "--connect", &endpoint, "--run", "bench"])
            .args(["--config", "configs/paper.toml", "--every", "0"])
            .args(["--udp", &gcs.local_addr().unwrap().to_string()])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut ready = String::new();
        BufReader::new(gateway.stdout.as_mut().unwrap())
            .read_line(&mut ready)
            .unwrap();
        assert!(ready.contains("mavlink"), "{ready}");
        let publisher = session
            .declare_publisher("hhma/bench/hcc/summary")
            .express(true)
            .await
            .unwrap();
        let mut buf = [0u8; 512];
        let mut latencies = Vec::with_capacity(n);
        // Tick 0 until the gateway's subscription is in place, then n more.
        let mut tick = 0u64;
        while latencies.len() < n {
            let sent = Instant::now();
            publisher.put(summary(tick)).await.unwrap();
            let want = (tick * 1000) as u32;
            let arrived = tokio::time::timeout(Duration::from_millis(500), async {
                loop {
                    let len = gcs.recv(&mut buf).await.unwrap();
                    if uuv1_position_time(&buf[..len]) == Some(want) {
                        return sent.elapsed();
                    }
                }
            })
            .await;
            match arrived {
                Ok(latency) if tick > 0 => latencies.push(latency),
                Ok(_) => {}
                Err(_) => assert!(tick == 0, "summary {tick}: no position within 500 ms"),
            }
            if arrived.is_ok() {
                tick += 1;
            }
        }
        unsafe {
            libc::kill(gateway.id() as libc::pid_t, libc::SIGTERM);
        }
        gateway.wait().unwrap();
        latencies.sort();
        let at = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
        println!(
            "mavlink gateway, summary put -> GLOBAL_POSITION_INT at the ground station, {n} summaries: \
             p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            at(0.5).as_secs_f64() * 1e6,
            at(0.99).as_secs_f64() * 1e6,
            latencies[n - 1].as_secs_f64() * 1e6
        );
    });
}
