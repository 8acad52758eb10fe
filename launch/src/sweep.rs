//! `hannibal sweep`: the same world walked once per sensor-noise seed, each run the real stack in
//! lockstep in its own namespace, one after another, and a table of how each run ended.
//!
//! The seed draws each sensor channel's calibration error and noise, and so how the feet land:
//! one seed is one robot. A sweep shows how often the walk gets through a world, not how one run
//! went.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use ipc_types::{Leg, Namespace, Transport};

use crate::stack::StackOptions;
use crate::summary::Summary;
use crate::{BadInput, RunArgs};

/// The seeds of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Seeds(pub Vec<u64>);

/// Parses `1-8`, `3` or `1,4,9` (ranges and lists may mix: `1-3,7`).
pub fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let mut seeds = Vec::new();
    for part in s.split(',') {
        let part = part.trim();
        let number = |t: &str| {
            t.trim()
                .parse::<u64>()
                .map_err(|_| format!("`{t}` in `{s}` is not a seed number"))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b {
                    return Err(format!("seed range `{part}` runs backwards"));
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(number(part)?),
        }
    }
    Ok(Seeds(seeds))
}

#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// World file (TOML); the built-in default world if not given.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Configuration file (TOML) overriding the stack's defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Simulated seconds of each run.
    #[arg(long, default_value_t = 120.0)]
    duration: f64,
    /// The seeds: `1-8`, `3`, `1,4,9`, `1-3,7`.
    #[arg(long, default_value = "1-8", value_parser = parse_seeds)]
    seeds: Seeds,
    /// Prefix of each run's namespace (`<ns>-s<seed>`).
    #[arg(long = "ns", default_value = "sweep")]
    namespace: String,
    /// Folder of the runs (one `seed-N` folder each; default: runs/sweep-<time>).
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Where to write every run's summary as a JSON array.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// One run of the sweep, as a `run` would start it.
fn run_args(args: &SweepArgs, seed: u64, dir: &Path) -> Result<RunArgs> {
    let name = format!("{}-s{seed}", args.namespace);
    let namespace = Namespace::new(&name).map_err(|e| BadInput(format!("--ns `{}`: {e}", args.namespace)))?;
    Ok(RunArgs {
        world: args.world.clone(),
        config: args.config.clone(),
        lockstep: true,
        duration: Some(args.duration),
        namespace,
        headless: true,
        run_dir: Some(dir.join(format!("seed-{seed}"))),
        respawn: false,
        no_respawn: true,
        max_restarts: None,
        restart_delay: None,
        seed,
        legs: Some(Leg::ALL.to_vec()),
        transport: Transport::default(),
        latency_logs: false,
        record_drives: false,
        faults: None,
        cpus: String::new(),
        realtime: String::new(),
    })
}

/// The table of a sweep, and a line of totals.
pub fn report(runs: &[Summary]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| seed | body x (m) | before the edge (m) | walk ended | fell | holes | longest in a hole (s) | false findings | step cycles | pauses | heading error (°) | sim/real |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for s in runs {
        let x = s.final_body_position[0];
        let edge = s.cliff_x.map(|c| format!("{:.2}", c - x)).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            out,
            "| {} | {x:.2} | {edge} | {} | {} | {} | {:.2} | {} | {} | {} | {:+.1} | {:.1} |",
            s.seed,
            s.walk_state,
            if s.fell { "FELL" } else { "no" },
            s.hole_replacements,
            s.max_foot_in_hole_s,
            s.false_findings,
            s.step_cycles,
            s.pauses,
            s.heading_error_deg,
            s.real_time_factor
        );
    }
    let upright = runs.iter().filter(|s| !s.fell).count();
    let at_cliff = runs.iter().filter(|s| s.stopped_at_cliff).count();
    let false_findings: u32 = runs.iter().map(|s| s.false_findings).sum();
    let mean = if runs.is_empty() {
        0.0
    } else {
        false_findings as f64 / runs.len() as f64
    };
    let _ = writeln!(
        out,
        "\n{upright} of {} runs did not fall; {at_cliff} stopped at a cliff; {false_findings} false findings \
         ({mean:.1} per run).",
        runs.len()
    );
    out
}

pub fn run(args: SweepArgs, stop: Arc<AtomicBool>) -> Result<Vec<Summary>> {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(BadInput(format!(
            "--duration must be a positive number of seconds, not {}",
            args.duration
        ))
        .into());
    }
    if args.seeds.0.is_empty() {
        return Err(BadInput("--seeds names no seed".into()).into());
    }
    let dir = match &args.run_dir {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("sweep-{}", crate::now_s())),
    };
    // Every run's inputs are checked before the first one starts.
    let runs: Vec<StackOptions> = args
        .seeds
        .0
        .iter()
        .map(|seed| crate::options(&run_args(&args, *seed, &dir)?))
        .collect::<Result<_>>()?;
    let mut summaries = Vec::new();
    for options in runs {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let seed = options.seed;
        let summary = crate::run_stack(options, true, &stop)
            .with_context(|| format!("the run with seed {seed}"))?
            .summary;
        eprintln!(
            "seed {seed}: {}, x {:.2} m{}",
            summary.walk_state,
            summary.final_body_position[0],
            if summary.fell { ", FELL" } else { "" }
        );
        summaries.push(summary);
    }
    print!("{}", report(&summaries));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summaries)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(summaries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_are_ranges_and_lists_and_nonsense_is_named() {
        assert_eq!(parse_seeds("1-4").unwrap().0, vec![1, 2, 3, 4]);
        assert_eq!(parse_seeds("7").unwrap().0, vec![7]);
        assert_eq!(parse_seeds("1-2, 9").unwrap().0, vec![1, 2, 9]);
        assert!(parse_seeds("4-1").unwrap_err().contains("backwards"));
        assert!(parse_seeds("1,x").unwrap_err().contains("`x`"));
    }

    #[test]
    fn the_report_counts_false_findings_per_run_and_in_total() {
        let run = |seed: u64, false_findings: u32| Summary {
            seed,
            false_findings,
            walk_state: "stopped-at-cliff".into(),
            stopped_at_cliff: true,
            ..Default::default()
        };
        let table = report(&[run(1, 0), run(2, 3)]);
        let header = table.lines().next().unwrap();
        let column = header.split('|').position(|c| c.trim() == "false findings").unwrap();
        let cell = |line: &str| line.split('|').nth(column).unwrap().trim().to_string();
        let rows: Vec<&str> = table
            .lines()
            .filter(|l| l.starts_with("| 1 ") || l.starts_with("| 2 "))
            .collect();
        assert_eq!(rows.iter().map(|r| cell(r)).collect::<Vec<_>>(), ["0", "3"]);
        assert!(table.contains("3 false findings (1.5 per run)"), "{table}");
    }
}
