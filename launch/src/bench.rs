//! `hannibal bench`: lockstep speed with the whole set, and the CPU and peak memory of every
//! process over a run paced to real time. Prints a table and writes `bench.json`.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use ipc_types::{Leg, Namespace};
use serde::Serialize;

use crate::procfs;
use crate::stack::{Stack, StackOptions};

/// Simulated seconds at the start of a run that the measurements skip (start-up).
const WARM_UP_S: f64 = 1.0;

#[derive(Debug, Serialize)]
struct ProcessCost {
    name: String,
    cpu_percent: f64,
    peak_rss_mb: f64,
}

#[derive(Debug, Serialize)]
struct BenchReport {
    machine: String,
    lockstep_sim_seconds: f64,
    lockstep_wall_seconds: f64,
    lockstep_real_time_factor: f64,
    paced_sim_seconds: f64,
    paced_wall_seconds: f64,
    processes: Vec<ProcessCost>,
    total_cpu_percent: f64,
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    format!("{cores} cores, {cpu}")
}

fn options(tag: &str, lockstep: bool, duration: f64) -> Result<StackOptions> {
    let namespace = Namespace::new(&format!("bench-{}-{tag}", std::process::id()))?;
    Ok(StackOptions {
        run_dir: std::env::temp_dir().join(format!("hannibal-{namespace}")),
        namespace,
        world: None,
        config: None,
        lockstep,
        duration: Some(duration),
        seed: 1,
        respawn: false,
        legs: Leg::ALL.to_vec(),
        transport: ipc_types::Transport::Iceoryx2,
        latency_logs: false,
    })
}

/// What one measured run gives.
struct Measured {
    sim_s: f64,
    wall_s: f64,
    processes: Vec<ProcessCost>,
}

/// Runs a stack until its duration and measures it from the end of the warm-up to the end:
/// simulated and wall time, and each process's CPU share and peak memory.
fn measure(options: StackOptions) -> Result<Measured> {
    let run_dir = options.run_dir.clone();
    let mut stack = Stack::start(options)?;
    let mut start: Option<(f64, Instant, Vec<f64>)> = None;
    let limit = Instant::now() + Duration::from_secs(600);
    while !stack.finished() {
        stack.poll()?;
        if stack.body_lost() || Instant::now() > limit {
            stack.stop();
            bail!(
                "the benchmark stack did not finish; see the logs in {}",
                run_dir.display()
            );
        }
        if start.is_none() && stack.sim_time_s() >= WARM_UP_S {
            let cpu = stack
                .children
                .iter()
                .map(|c| procfs::cpu_seconds(c.pid).unwrap_or(0.0))
                .collect();
            start = Some((stack.sim_time_s(), Instant::now(), cpu));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let (sim1, wall1) = (stack.sim_time_s(), Instant::now());
    let (sim0, wall0, cpu0) = start.unwrap_or((0.0, wall1, vec![0.0; stack.children.len()]));
    let wall_s = (wall1 - wall0).as_secs_f64();
    let processes = stack
        .children
        .iter()
        .zip(cpu0)
        .map(|(c, c0)| ProcessCost {
            name: c.name.clone(),
            cpu_percent: (procfs::cpu_seconds(c.pid).unwrap_or(c0) - c0) / wall_s.max(1e-9) * 100.0,
            peak_rss_mb: procfs::peak_rss_mb(c.pid).unwrap_or(0.0),
        })
        .collect();
    stack.stop();
    let _ = std::fs::remove_dir_all(&run_dir);
    Ok(Measured {
        sim_s: sim1 - sim0,
        wall_s,
        processes,
    })
}

pub fn run(quick: bool) -> Result<ExitCode> {
    let (lockstep_s, paced_s) = if quick { (10.0, 8.0) } else { (60.0, 31.0) };
    eprintln!("lockstep run: {lockstep_s} simulated s ...");
    let lockstep = measure(options("lockstep", true, lockstep_s)?)?;
    let (ls_sim, ls_wall) = (lockstep.sim_s, lockstep.wall_s);
    eprintln!("paced run: {paced_s} simulated s (real time) ...");
    let paced = measure(options("paced", false, paced_s)?)?;
    let (p_sim, p_wall, costs) = (paced.sim_s, paced.wall_s, paced.processes);
    let total: f64 = costs.iter().map(|c| c.cpu_percent).sum();
    let report = BenchReport {
        machine: machine(),
        lockstep_sim_seconds: ls_sim,
        lockstep_wall_seconds: ls_wall,
        lockstep_real_time_factor: ls_sim / ls_wall,
        paced_sim_seconds: p_sim,
        paced_wall_seconds: p_wall,
        processes: costs,
        total_cpu_percent: total,
    };
    println!("Hannibal stack benchmark on {}", report.machine);
    println!();
    println!("| measure | value | target |");
    println!("|---|---|---|");
    println!(
        "| lockstep speed, all 8 processes | {:.1} x real time ({:.1} simulated s in {:.2} wall s) | >= 5 x |",
        report.lockstep_real_time_factor, ls_sim, ls_wall
    );
    println!("| CPU, all 8 processes paced | {total:.1} % of one core | <= 25 % |");
    let max_rss = report.processes.iter().map(|p| p.peak_rss_mb).fold(0.0, f64::max);
    println!("| largest peak RSS | {max_rss:.1} MB | <= 40 MB per process |");
    println!();
    println!("Paced to real time for {p_sim:.1} simulated s ({p_wall:.1} wall s):");
    println!();
    println!("| process | CPU % of one core | peak RSS (MB) |");
    println!("|---|---|---|");
    for p in &report.processes {
        println!("| {} | {:.2} | {:.1} |", p.name, p.cpu_percent, p.peak_rss_mb);
    }
    println!("| total | {total:.2} | |");
    let path = std::path::PathBuf::from("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")?;
    eprintln!("figures written to {}", path.display());
    Ok(ExitCode::SUCCESS)
}
