//! The physics bound of `hannibal bench`: how fast body-sim steps the walk with no other process.
//!
//! A lockstep run of the whole stack records every frame's joint drives (`body-sim
//! --record-drives`); body-sim then replays them alone (`body-sim --replay-drives`), which steps
//! the same physics with the same drives, so the replay ends where the run ended. Its speed is the
//! bound a lockstep run could reach if talking to the other processes cost nothing. The replay is
//! repeated with other solver iteration counts (the profile: what a physics step costs, and what
//! would make it cheaper); those replays drive a different physics with the recorded drives, so
//! they walk a little differently, and each says how far from the run it ended.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};
use robot_model::StackConfig;
use serde::{Deserialize, Serialize};

use crate::stack::bin_dir;

/// Solver iterations per physics step the profile replays with (the default is among them).
pub const PROFILE_SOLVER_ITERATIONS: [usize; 4] = [1, 2, 4, 8];

/// What one replay measured (the fields of body-sim's `--replay-drives` JSON the bench reports).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Replay {
    pub solver_iterations: usize,
    pub physics_steps: u64,
    pub sim_seconds: f64,
    /// body-sim's whole work but talking (physics, sensor pipeline, ground truth), wall s.
    pub wall_seconds: f64,
    pub real_time_factor: f64,
    pub physics_real_time_factor: f64,
    pub physics_step_us: f64,
    pub contact_pairs: f64,
    pub distance_from_recorded_m: Option<f32>,
}

/// The bound and the profile.
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsBound {
    /// The recorded lockstep run of the whole stack (after its warm-up).
    pub recorded_sim_seconds: f64,
    pub recorded_real_time_factor: f64,
    /// Solver iterations of the stack's configuration.
    pub solver_iterations: usize,
    /// The replay with the run's own configuration: the bound.
    pub bound: Replay,
    /// The recorded run's speed over the bound's.
    pub recorded_fraction_of_bound: f64,
    /// Every replay of the profile, by solver iterations.
    pub profile: Vec<Replay>,
}

/// Replays `log` (recorded on the default world with the default configuration by a lockstep run
/// that made `recorded_real_time_factor` over `recorded_sim_seconds`) with the default
/// configuration and with every solver iteration count of the profile. `scratch` is a folder for
/// the profile's configuration files.
pub fn measure(
    log: &Path,
    recorded_sim_seconds: f64,
    recorded_real_time_factor: f64,
    scratch: &Path,
) -> Result<PhysicsBound> {
    let solver_iterations = StackConfig::default().body.solver_iterations;
    let bound = replay(log, None)?;
    if bound.distance_from_recorded_m != Some(0.0) {
        bail!(
            "the replay of {} did not step the recorded physics: it ended {:?} m from the run",
            log.display(),
            bound.distance_from_recorded_m
        );
    }
    let mut profile = Vec::new();
    for n in PROFILE_SOLVER_ITERATIONS {
        if n == solver_iterations {
            profile.push(bound.clone());
            continue;
        }
        let config = scratch.join(format!("solver-{n}.toml"));
        std::fs::write(&config, format!("[body]\nsolver_iterations = {n}\n"))
            .with_context(|| format!("cannot write {}", config.display()))?;
        profile.push(replay(log, Some(&config))?);
    }
    Ok(PhysicsBound {
        recorded_sim_seconds,
        recorded_real_time_factor,
        solver_iterations,
        recorded_fraction_of_bound: recorded_real_time_factor / bound.real_time_factor.max(1e-9),
        bound,
        profile,
    })
}

fn replay(log: &Path, config: Option<&Path>) -> Result<Replay> {
    let body_sim = bin_dir()?.join("body-sim");
    let mut command = Command::new(&body_sim);
    command.arg("--replay-drives").arg(log);
    if let Some(c) = config {
        command.arg("--config").arg(c);
    }
    eprintln!(
        "physics bound: body-sim replays {} alone{} ...",
        log.display(),
        config.map_or(String::new(), |c| format!(" with {}", c.display()))
    );
    let out = command
        .output()
        .with_context(|| format!("cannot run {}", body_sim.display()))?;
    if !out.status.success() {
        bail!(
            "body-sim --replay-drives failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).with_context(|| format!("body-sim's replay figures are not JSON: {text}"))
}

/// The report's section: the bound, the lockstep runs against it, the profile.
pub fn render(out: &mut String, bound: &PhysicsBound, lockstep_real_time_factor: Option<f64>) {
    use std::fmt::Write;
    let b = &bound.bound;
    let _ = writeln!(
        out,
        "Physics bound: body-sim alone replaying the drives of a lockstep run ({:.1} simulated s measured \
         after its warm-up), the same physics with no other process ({} physics steps, start-up included; \
         the replay ends where the run ended):",
        bound.recorded_sim_seconds, b.physics_steps
    );
    let _ = writeln!(out);
    let _ = writeln!(out, "| | x real time | over the bound |");
    let _ = writeln!(out, "|---|---|---|");
    let _ = writeln!(
        out,
        "| the physics steps alone | {:.2} | {:.2} |",
        b.physics_real_time_factor,
        b.physics_real_time_factor / b.real_time_factor.max(1e-9)
    );
    let _ = writeln!(
        out,
        "| **bound**: body-sim's work without talking (physics, sensors, truth) | {:.2} | 1.00 |",
        b.real_time_factor
    );
    let _ = writeln!(
        out,
        "| the recorded lockstep run | {:.2} | {:.2} |",
        bound.recorded_real_time_factor, bound.recorded_fraction_of_bound
    );
    if let Some(rtf) = lockstep_real_time_factor {
        let _ = writeln!(
            out,
            "| lockstep, {}, six leg-procs (above) | {:.2} | {:.2} |",
            ipc_types::Transport::default(),
            rtf,
            rtf / b.real_time_factor.max(1e-9)
        );
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Physics profile (the same drives replayed with other solver iteration counts; the default is {}):",
        bound.solver_iterations
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "| solver iterations | µs per physics step | physics x real time | body-sim alone x real time | contact pairs per step | ended from the run (m) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for r in &bound.profile {
        let _ = writeln!(
            out,
            "| {} | {:.1} | {:.2} | {:.2} | {:.1} | {} |",
            r.solver_iterations,
            r.physics_step_us,
            r.physics_real_time_factor,
            r.real_time_factor,
            r.contact_pairs,
            r.distance_from_recorded_m.map_or("-".into(), |d| format!("{d:.3}"))
        );
    }
    let _ = writeln!(out);
}

/// A bound of `rtf` × real time with its profile, for tests of the report.
#[cfg(test)]
pub fn example(rtf: f64) -> PhysicsBound {
    PhysicsBound {
        recorded_sim_seconds: 5.0,
        recorded_real_time_factor: rtf / 2.0,
        solver_iterations: 2,
        bound: tests::replay_of(2, rtf),
        recorded_fraction_of_bound: 0.5,
        profile: vec![tests::replay_of(1, rtf * 1.5), tests::replay_of(2, rtf)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub fn replay_of(n: usize, rtf: f64) -> Replay {
        Replay {
            solver_iterations: n,
            physics_steps: 5000,
            sim_seconds: 5.0,
            wall_seconds: 5.0 / rtf,
            real_time_factor: rtf,
            physics_real_time_factor: rtf * 1.2,
            physics_step_us: 1000.0 / (rtf * 1.2),
            contact_pairs: 3.5,
            distance_from_recorded_m: Some(if n == 2 { 0.0 } else { 0.01 }),
        }
    }

    #[test]
    fn the_section_sets_the_runs_against_the_bound() {
        let bound = example(20.0);
        let mut out = String::new();
        render(&mut out, &bound, Some(16.0));
        assert!(out.contains("| the recorded lockstep run | 10.00 | 0.50 |"), "{out}");
        assert!(
            out.contains("| lockstep, iceoryx2-sem, six leg-procs (above) | 16.00 | 0.80 |"),
            "{out}"
        );
        assert!(out.contains("| 1 | 27.8 | 36.00 | 30.00 | 3.5 | 0.010 |"), "{out}");
    }
}
