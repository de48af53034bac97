//! `hhma bench`: lockstep throughput over Zenoh beside the in-process loop, then
//! real-time pacing (tick jitter, emulated-frame-delay error), as Markdown tables
//! of medians over the episodes.

use crate::args::planner;
use crate::launch::{self, RunPlan};
use anyhow::{Context, Result};
use hhma_links::stats::quantile;
use hhma_node::policies::PolicyArgs;
use hhma_node::sim::{ClockMode, RealtimeStats};
use hhma_node::usage;
use hhma_sim::config::Scenario;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    policies: PolicyArgs,
    /// Scenario files (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "configs/paper.toml,configs/two-formations.toml"
    )]
    configs: Vec<PathBuf>,
    #[arg(long, default_value = "parallel")]
    planner: String,
    /// Episodes per scenario (the median is over these).
    #[arg(long, default_value_t = 5)]
    episodes: u64,
    /// Episode length in simulated seconds (= ticks at dt 1 s).
    #[arg(long, default_value_t = 1000.0)]
    max_time: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Real-time runs: simulated seconds per wall second.
    #[arg(long, default_value_t = 20.0)]
    speed: f64,
    /// Real-time runs: episode length in simulated seconds.
    #[arg(long, default_value_t = 100.0)]
    realtime_time: f64,
    /// Ticks of Zenoh's own floor per scenario size (0: skip that table).
    #[arg(long, default_value_t = 3000)]
    floor_ticks: u64,
    /// Real-time episodes per scenario (0: skip the real-time table).
    #[arg(long, default_value_t = 1)]
    realtime_episodes: u64,
    /// Episodes per scenario run with and without `--record`, alternating, for
    /// the recording table (0: skip it). The files go to OUT/record-*.mcap.
    #[arg(long, default_value_t = 0)]
    record_episodes: u64,
    /// Lockstep episodes per scenario over Zenoh without and with
    /// `--foxglove`, unwatched and with a client subscribed to every channel,
    /// alternating, for the live-view table (0: skip it). In process the live
    /// view paces the loop to real time, so it is not measured there.
    #[arg(long, default_value_t = 0)]
    live_episodes: u64,
    /// Scratch directory for the processes' scenario files and logs; the
    /// lockstep table's cost per tick against the number of vehicles is drawn
    /// to OUT/scaling.png.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
}

/// One lockstep row: the scenario's vehicle count and median ticks/s.
struct Row {
    vehicles: usize,
    zenoh: f64,
    in_process: f64,
    /// Zenoh's floor for as many clients, answered from a task (NaN: not run).
    floor: f64,
}

/// The median by the nearest-rank rule (the lower middle of an even count), NaN for none.
fn median(mut v: Vec<f64>) -> f64 {
    quantile(&mut v, 0.5).unwrap_or(f64::NAN)
}

pub fn run(a: Args) -> Result<()> {
    let (planner, policies) = planner(&a.planner, &a.policies)?;
    let plan = |sc: &Scenario, clock, episodes, speed| -> Result<_> {
        // A closure cannot return a borrow of its argument: build and run here.
        let plan = RunPlan {
            episodes,
            clock,
            speed,
            ..lockstep_plan(&a, sc, planner, &policies, a.seed)
        };
        plan.check()?;
        let z = zenoh(&plan)?;
        let i = (clock == ClockMode::Lockstep)
            .then(|| launch::in_process(&plan))
            .transpose()?;
        Ok((z, i))
    };
    println!("| scenario | vehicles | ticks/episode | lockstep over Zenoh (median ticks/s) | in-process (median ticks/s) | ratio | µs per tick and vehicle over Zenoh |");
    println!("|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for cfg in &a.configs {
        let sc = scenario(cfg, a.max_time)?;
        let (z, i) = plan(&sc, ClockMode::Lockstep, a.episodes, 1.0)
            .with_context(|| cfg.display().to_string())?;
        let i = i.expect("lockstep runs in process too");
        let ticks = median(z.episodes.iter().map(|e| e.result.ticks as f64).collect());
        let row = Row {
            vehicles: 1 + sc.formations.len() * 4,
            zenoh: median(z.episodes.iter().map(|e| e.ticks_per_s).collect()),
            in_process: median(i.episodes.iter().map(|e| e.ticks_per_s).collect()),
            floor: f64::NAN,
        };
        println!(
            "| {} | {} | {ticks:.0} | {:.0} | {:.0} | {:.1} | {:.1} |",
            cfg.display(),
            row.vehicles,
            row.zenoh,
            row.in_process,
            row.in_process / row.zenoh,
            1e6 / row.zenoh / row.vehicles as f64,
        );
        rows.push(row);
    }
    if a.floor_ticks > 0 {
        floor_table(&mut rows, a.floor_ticks)?;
    }
    if a.record_episodes > 0 {
        record_table(&a, planner, &policies)?;
    }
    if a.live_episodes > 0 {
        live_table(&a, planner, &policies)?;
    }
    let png = a.out.join("scaling.png");
    scaling_plot(&rows, &png)?;
    println!("\nwrote {}", png.display());
    if a.realtime_episodes == 0 {
        return Ok(());
    }
    println!();
    println!("| scenario | speed | ticks | tick jitter p50 (ms) | tick jitter p99 (ms) | frame delay error p99 (ms) | frames |");
    println!("|---|---|---|---|---|---|---|");
    for cfg in &a.configs {
        let sc = scenario(cfg, a.realtime_time)?;
        let (z, _) = plan(&sc, ClockMode::Realtime, a.realtime_episodes, a.speed)
            .with_context(|| cfg.display().to_string())?;
        let rt: Vec<_> = z
            .episodes
            .iter()
            .filter_map(|e| e.realtime.as_ref())
            .collect();
        let m = |f: fn(&RealtimeStats) -> f64| median(rt.iter().map(|r| f(r)).collect());
        println!(
            "| {} | {}× | {:.0} | {:.2} | {:.2} | {:.2} | {:.0} |",
            cfg.display(),
            a.speed,
            median(z.episodes.iter().map(|e| e.result.ticks as f64).collect()),
            m(|r| r.tick_jitter_ms_p50),
            m(|r| r.tick_jitter_ms_p99),
            m(|r| r.frame_delay_error_ms_p99),
            m(|r| r.frames as f64),
        );
    }
    Ok(())
}

/// One lockstep episode of `seed` on `sc` as every table runs it: quiet, no
/// recording, no live view (a table sets what it measures).
fn lockstep_plan<'a>(
    a: &'a Args,
    sc: &'a Scenario,
    planner: hhma_agents::planner::PlannerKind,
    policies: &'a hhma_agents::policy::PolicyFiles,
    seed: u64,
) -> RunPlan<'a> {
    RunPlan {
        scenario: sc,
        planner,
        policies,
        seed,
        episodes: 1,
        clock: ClockMode::Lockstep,
        speed: 1.0,
        tick_timeout: 10.0,
        out: &a.out,
        verbose: false,
        record: None,
        foxglove: None,
        foxglove_linger: 0.0,
    }
}

/// `plan` over Zenoh, refused when a process died: a rate without all of
/// them measures nothing.
fn zenoh(plan: &RunPlan) -> Result<launch::RunSummary> {
    let z = launch::zenoh(plan)?;
    if !z.died.is_empty() {
        anyhow::bail!("{}", z.died.join("; "));
    }
    Ok(z)
}

/// Ticks/s with and without `--record`, in process and over Zenoh in
/// lockstep, episode by episode alternating (so drift in the machine's load
/// hits both alike), and the recordings' size.
fn record_table(
    a: &Args,
    planner: hhma_agents::planner::PlannerKind,
    policies: &hhma_agents::policy::PolicyFiles,
) -> Result<()> {
    println!();
    println!("| scenario | ticks/episode | in process (median ticks/s) | recording | ratio | lockstep over Zenoh (median ticks/s) | recording | ratio | recording per episode (kB) | bytes per tick | replay --check (ticks/s) | ratio to in process |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for cfg in &a.configs {
        let sc = scenario(cfg, a.max_time)?;
        let mut rates: [Vec<f64>; 4] = Default::default();
        let mut replays = Vec::new();
        let (mut ticks, mut bytes) = (Vec::new(), Vec::new());
        for k in 0..a.record_episodes {
            let file = a.out.join(format!("record-{k}.mcap"));
            for record in [None, Some(file.as_path())] {
                let plan = RunPlan {
                    record,
                    ..lockstep_plan(a, &sc, planner, policies, a.seed + k)
                };
                let i = launch::in_process(&plan).with_context(|| cfg.display().to_string())?;
                let z = zenoh(&plan).with_context(|| cfg.display().to_string())?;
                let r = usize::from(record.is_some());
                rates[r].extend(i.episodes.iter().map(|e| e.ticks_per_s));
                rates[2 + r].extend(z.episodes.iter().map(|e| e.ticks_per_s));
                if let (Some(s), Some(e), Some(f)) = (&i.recording, i.episodes.first(), record) {
                    bytes.push(s.bytes as f64);
                    ticks.push(e.result.ticks as f64);
                    replays.push(replay_rate(f)?);
                }
            }
        }
        let [i0, i1, z0, z1] = rates.map(median);
        let per_tick = median(bytes.iter().zip(&ticks).map(|(b, t)| b / t).collect());
        let replay = median(replays);
        println!(
            "| {} | {:.0} | {i0:.0} | {i1:.0} | {:.2} | {z0:.0} | {z1:.0} | {:.2} | {:.0} | {per_tick:.0} | {replay:.0} | {:.2} |",
            cfg.display(),
            median(ticks.clone()),
            i1 / i0,
            z1 / z0,
            median(bytes.clone()) / 1e3,
            replay / i0,
        );
    }
    Ok(())
}

/// Ticks/s of `hhma replay --check` on `file`: reading the recording and
/// running its episode again (policy loading included, as in the rates it
/// is compared with), refusing a check that fails.
fn replay_rate(file: &Path) -> Result<f64> {
    let start = std::time::Instant::now();
    let rec = hhma_record::Recording::open(file)?;
    let r = crate::replay::check::rerun(&rec)?;
    anyhow::ensure!(
        r.same,
        "{}: replay --check ran another episode",
        file.display()
    );
    Ok(r.again.ticks as f64 / start.elapsed().as_secs_f64())
}

/// Lockstep ticks/s over Zenoh without `--foxglove`, with it and no client,
/// and with a client subscribed to every channel, episode by episode
/// alternating; and the share of the messages logged that client received
/// (the server drops a slow client's oldest).
fn live_table(
    a: &Args,
    planner: hhma_agents::planner::PlannerKind,
    policies: &hhma_agents::policy::PolicyFiles,
) -> Result<()> {
    println!();
    println!("| scenario | ticks/episode | lockstep over Zenoh (median ticks/s) | --foxglove, no client | ratio | client subscribed to all | ratio | messages the client received |");
    println!("|---|---|---|---|---|---|---|---|");
    for cfg in &a.configs {
        let sc = scenario(cfg, a.max_time)?;
        let mut rates: [Vec<f64>; 3] = Default::default();
        let (mut ticks, mut received) = (Vec::new(), Vec::new());
        for k in 0..a.live_episodes {
            for (variant, rate) in rates.iter_mut().enumerate() {
                let addr = format!("127.0.0.1:{}", hhma_node::session::free_port()?);
                let plan = RunPlan {
                    foxglove: (variant > 0).then_some(addr.as_str()),
                    ..lockstep_plan(a, &sc, planner, policies, a.seed + k)
                };
                let client = (variant == 2).then(|| watch(addr.clone()));
                let z = zenoh(&plan).with_context(|| cfg.display().to_string())?;
                rate.extend(z.episodes.iter().map(|e| e.ticks_per_s));
                if let (Some(c), Some(e)) = (client, z.episodes.first()) {
                    let n = c
                        .join()
                        .map_err(|_| anyhow::anyhow!("the client panicked"))??;
                    received.push(n as f64);
                    ticks.push(e.result.ticks as f64);
                }
            }
        }
        let [z0, z1, z2] = rates.map(median);
        println!(
            "| {} | {:.0} | {z0:.0} | {z1:.0} | {:.2} | {z2:.0} | {:.2} | {:.0} per tick |",
            cfg.display(),
            median(ticks.clone()),
            z1 / z0,
            z2 / z0,
            median(received.iter().zip(&ticks).map(|(n, t)| n / t).collect()),
        );
    }
    Ok(())
}

/// A Foxglove WebSocket client on its own thread: connects to `addr` as soon
/// as it accepts (within 60 s), subscribes to every channel advertised, and
/// counts the messages it receives until the server closes.
fn watch(addr: String) -> std::thread::JoinHandle<Result<u64>> {
    use tungstenite::client::IntoClientRequest;
    use tungstenite::Message;
    std::thread::spawn(move || {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        let stream = loop {
            match std::net::TcpStream::connect(&addr) {
                Ok(s) => break s,
                Err(_) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(e) => anyhow::bail!("no live view on {addr}: {e}"),
            }
        };
        let mut req = format!("ws://{addr}").into_client_request()?;
        req.headers_mut()
            .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse()?);
        let (mut ws, _) = tungstenite::client(req, stream)?;
        let (mut received, mut subs) = (0u64, 0u32);
        while let Ok(msg) = ws.read() {
            match msg {
                Message::Text(t) => {
                    let v: serde_json::Value = serde_json::from_str(t.as_str())?;
                    if v["op"] != "advertise" {
                        continue;
                    }
                    let mut list = Vec::new();
                    for c in v["channels"].as_array().into_iter().flatten() {
                        subs += 1;
                        list.push(serde_json::json!({"id": subs, "channelId": c["id"]}));
                    }
                    let sub = serde_json::json!({"op": "subscribe", "subscriptions": list});
                    ws.send(Message::text(sub.to_string()))?;
                }
                Message::Binary(b) if b.first() == Some(&1) => received += 1,
                Message::Close(_) => break,
                _ => {}
            }
        }
        Ok(received)
    })
}

/// Zenoh's floor for each lockstep row's vehicle count ([`hhma_node::floor`]), and the
/// share of it the rehearsal reaches.
fn floor_table(rows: &mut [Row], ticks: u64) -> Result<()> {
    println!();
    println!("| vehicles | Zenoh floor, answered in the callback (ticks/s) | answered from a task, as the agents do (ticks/s) | lockstep / task floor |");
    println!("|---|---|---|---|");
    for r in rows {
        let callback = hhma_node::floor::rate(r.vehicles, ticks, false)?;
        r.floor = hhma_node::floor::rate(r.vehicles, ticks, true)?;
        println!(
            "| {} | {callback:.0} | {:.0} | {:.2} |",
            r.vehicles,
            r.floor,
            r.zenoh / r.floor
        );
    }
    Ok(())
}

/// A scenario file with its episode length set.
fn scenario(cfg: &Path, max_time: f64) -> Result<Scenario> {
    Scenario::from_file(cfg)
        .and_then(|sc| sc.with_number("mission.max_time", max_time, Path::new("--max-time")))
        .map_err(usage)
}

/// Wall time per tick against the number of vehicles, over Zenoh and in
/// process, with the line a cost proportional to the vehicle count would
/// follow from the smallest scenario: whether the per-vehicle cost grows
/// faster than linearly is read off it.
fn scaling_plot(rows: &[Row], file: &Path) -> Result<()> {
    use plotters::prelude::*;
    crate::plot::fonts();
    let Some(first) = rows.iter().min_by_key(|r| r.vehicles) else {
        return Ok(());
    };
    let us = |ticks_per_s: f64| 1e6 / ticks_per_s;
    let x_max = rows.iter().map(|r| r.vehicles).max().unwrap_or(1) as f64 * 1.05;
    let y_max = rows.iter().map(|r| us(r.zenoh)).fold(0.0, f64::max) * 1.15;
    let root = BitMapBackend::new(file, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .caption("lockstep: wall time per tick", ("sans-serif", 22))
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("vehicles (1 UAV + 4 per formation)")
        .y_desc("µs per tick (median)")
        .draw()?;
    let legend = |colour: RGBColor| {
        move |(x, y): (i32, i32)| {
            PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
        }
    };
    let grey = RGBColor(150, 150, 150);
    let linear = us(first.zenoh) / first.vehicles as f64;
    chart
        .draw_series(LineSeries::new(
            [(0.0, 0.0), (x_max, linear * x_max)],
            grey.stroke_width(2),
        ))?
        .label("linear from the smallest (Zenoh)")
        .legend(legend(grey));
    let zenoh: Vec<f64> = rows.iter().map(|r| r.zenoh).collect();
    let in_process: Vec<f64> = rows.iter().map(|r| r.in_process).collect();
    let floor: Vec<f64> = rows.iter().map(|r| r.floor).collect();
    let mut measured = vec![
        ("over Zenoh", RGBColor(31, 119, 180), zenoh),
        ("in process", RGBColor(44, 160, 44), in_process),
    ];
    if floor.iter().all(|f| f.is_finite()) {
        measured.push((
            "Zenoh's floor (echo from a task)",
            RGBColor(214, 39, 40),
            floor,
        ));
    }
    for (label, colour, rates) in measured {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .zip(rates)
            .map(|(r, rate)| (r.vehicles as f64, us(rate)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
            .label(label)
            .legend(legend(colour));
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}
