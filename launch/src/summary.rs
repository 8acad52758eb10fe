//! `summary.json` (DESIGN §9.1): what a run did, from ground truth and the gait, with every
//! event and every process's fate.

use std::path::Path;

use anyhow::{Context, Result};
use ipc_types::WalkState;
use serde::Serialize;

use crate::stack::{Event, ExitInfo, Stack};

#[derive(Debug, Serialize)]
pub struct ProcessSummary {
    pub name: String,
    pub pid: i32,
    pub restarts: u32,
    /// How it ended (`None` only if it could not be reaped).
    pub exit: Option<ExitInfo>,
    /// Exit status; null if a signal ended it.
    pub exit_status: Option<i32>,
}

#[derive(Debug, Serialize)]
pub struct Summary {
    pub namespace: String,
    pub world: String,
    pub lockstep: bool,
    /// What carried the control topics (`iceoryx2`, `udp`, `unix`).
    pub transport: String,
    pub seed: u64,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    pub distance_m: f64,
    pub max_abs_roll_deg: f64,
    pub max_abs_pitch_deg: f64,
    pub fell: bool,
    pub step_cycles: u64,
    pub pauses: u64,
    pub hole_replacements: u32,
    pub walk_state: String,
    pub stopped_at_cliff: bool,
    /// Final body centre (m, world frame).
    pub final_body_position: [f64; 3],
    /// x of the cliff edge, if the world has one.
    pub cliff_x: Option<f64>,
    /// Longest time a foot stayed inside a hole (s).
    pub max_foot_in_hole_s: f64,
    pub processes: Vec<ProcessSummary>,
    pub events: Vec<Event>,
}

impl Summary {
    pub fn of(stack: &Stack) -> Summary {
        let truth = stack.truth.unwrap_or_default();
        let gait = stack.gait.unwrap_or_default();
        let sim = truth.stamp.sim_seconds();
        let wall = stack.started.elapsed().as_secs_f64();
        let state = gait.walk_state();
        Summary {
            namespace: stack.options.namespace.to_string(),
            world: stack
                .options
                .world
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "default".into()),
            lockstep: stack.options.lockstep,
            transport: stack.options.transport.to_string(),
            seed: stack.options.seed,
            sim_seconds: sim,
            wall_seconds: wall,
            real_time_factor: if wall > 0.0 { sim / wall } else { 0.0 },
            distance_m: truth.distance_m as f64,
            max_abs_roll_deg: truth.max_abs_roll_deg as f64,
            max_abs_pitch_deg: truth.max_abs_pitch_deg as f64,
            fell: truth.fell != 0,
            step_cycles: gait.step_cycles,
            pauses: gait.pauses,
            hole_replacements: gait.hole_replacements,
            walk_state: state.name().to_string(),
            stopped_at_cliff: state == WalkState::StoppedAtCliff,
            final_body_position: truth.body_position.map(f64::from),
            cliff_x: (truth.cliff_x < 1.0e8).then_some(truth.cliff_x as f64),
            max_foot_in_hole_s: truth.max_foot_in_hole_s as f64,
            processes: stack
                .children
                .iter()
                .map(|c| ProcessSummary {
                    name: c.name.clone(),
                    pid: c.pid,
                    restarts: c.restarts,
                    exit_status: c.exit.as_ref().and_then(|e| e.code),
                    exit: c.exit.clone(),
                })
                .collect(),
            events: stack.events.clone(),
        }
    }

    pub fn write(&self, run_dir: &Path) -> Result<()> {
        let path = run_dir.join("summary.json");
        let text = serde_json::to_string_pretty(self)?;
        std::fs::write(&path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
    }
}
