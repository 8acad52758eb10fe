//! `summary.json` (DESIGN §9.1): what a run did, from ground truth and the gait, with every
//! event and every process's fate.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use ipc_types::{Finding, WalkState};
use serde::Serialize;

use crate::stack::{Event, ExitInfo, Stack};

#[derive(Debug, Default, Serialize)]
pub struct ProcessSummary {
    pub name: String,
    pub pid: i32,
    pub restarts: u32,
    /// How it ended (`None` only if it could not be reaped).
    pub exit: Option<ExitInfo>,
    /// Exit status; null if a signal ended it.
    pub exit_status: Option<i32>,
}

#[derive(Debug, Default, Serialize)]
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
    /// The body's heading at the end against its start heading (+x), from truth (degrees,
    /// counter-clockwise, −180 to 180).
    pub heading_error_deg: f64,
    pub fell: bool,
    pub step_cycles: u64,
    pub pauses: u64,
    pub hole_replacements: u32,
    /// Why the set stopped before its duration or a stop signal: body-sim or main-proc lost
    /// (dead and not restarted, or hung); absent if it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ended_early: Option<String>,
    pub walk_state: String,
    pub stopped_at_cliff: bool,
    /// Final body centre (m, world frame).
    pub final_body_position: [f64; 3],
    /// x of the cliff edge, if the world has one.
    pub cliff_x: Option<f64>,
    /// Longest time a foot stayed inside a hole (s).
    pub max_foot_in_hole_s: f64,
    /// How many walk findings of each kind were made (`hole-found`, ... every kind, 0 if none).
    pub findings: BTreeMap<String, u32>,
    /// How many walk findings ground truth disagreed with (their events have `false_alarm`).
    pub false_findings: u32,
    /// Sensors declared broken, and legs lesioned, with no failure on them in truth (DESIGN
    /// §9.3).
    pub false_alarms: u32,
    /// The mean step-cycle period (s): simulation time over the step cycles walked.
    pub step_cycle_s: Option<f64>,
    pub processes: Vec<ProcessSummary>,
    pub events: Vec<Event>,
}

impl Summary {
    pub fn of(stack: &Stack) -> Summary {
        let truth = stack.truth.unwrap_or_default();
        let gait = stack.gait.unwrap_or_default();
        let counts = stack.walk_counts();
        let sim = truth.stamp.sim_seconds();
        let wall = stack.started.elapsed().as_secs_f64();
        let state = gait.walk_state();
        let (findings, false_findings) = finding_counts(&stack.events);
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
            heading_error_deg: truth.yaw_deg as f64,
            fell: truth.fell != 0,
            step_cycles: counts.step_cycles,
            pauses: counts.pauses,
            hole_replacements: counts.hole_replacements,
            ended_early: stack.ended().map(str::to_string),
            walk_state: state.name().to_string(),
            stopped_at_cliff: state == WalkState::StoppedAtCliff,
            final_body_position: truth.body_position.map(f64::from),
            cliff_x: truth.cliff_edge_x().map(f64::from),
            max_foot_in_hole_s: truth.max_foot_in_hole_s as f64,
            findings,
            false_findings,
            false_alarms: stack.events.iter().filter(|e| e.is_false_alarm()).count() as u32,
            step_cycle_s: (counts.step_cycles > 0).then(|| sim / counts.step_cycles as f64),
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

/// How many walk findings of each kind the events hold (every kind listed), and how many of them
/// ground truth disagreed with.
pub fn finding_counts(events: &[Event]) -> (BTreeMap<String, u32>, u32) {
    let mut counts: BTreeMap<String, u32> = Finding::ALL.iter().map(|f| (f.name().to_string(), 0)).collect();
    let mut false_findings = 0;
    for e in events.iter().filter(|e| e.is_finding()) {
        *counts.entry(e.kind.clone()).or_default() += 1;
        if e.false_alarm == Some(true) {
            false_findings += 1;
        }
    }
    (counts, false_findings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Leg;
    use ipc_types::msg::JudgedFinding;

    fn verdict(false_alarm: bool) -> JudgedFinding {
        JudgedFinding {
            false_alarm: false_alarm as u8,
            foot_world: [0.65, 0.18, -0.02],
            ..Default::default()
        }
    }

    #[test]
    fn findings_are_counted_per_kind_and_false_ones_apart() {
        let events = vec![
            Event::of_finding(Finding::Hole, Leg::L1, &verdict(false)),
            Event::of_process(3.0, "process-died", "leg-L2", "killed (SIGKILL)".into()),
            Event::of_finding(Finding::Hole, Leg::L2, &verdict(true)),
            Event::of_finding(Finding::Cliff, Leg::R1, &verdict(false)),
        ];
        let (counts, false_findings) = finding_counts(&events);
        assert_eq!(counts["hole-found"], 2);
        assert_eq!(counts["cliff-found"], 1);
        assert_eq!(counts["perch-found"], 0);
        assert_eq!(counts["slip-found"], 0);
        assert_eq!(counts.len(), Finding::ALL.len());
        assert_eq!(false_findings, 1);
    }

    #[test]
    fn a_finding_event_carries_its_leg_and_verdict_and_others_do_not() {
        let finding = serde_json::to_value(Event::of_finding(Finding::Perch, Leg::R3, &verdict(true))).unwrap();
        assert_eq!(finding["kind"], "perch-found");
        assert_eq!(finding["leg"], "R3");
        assert_eq!(finding["false_alarm"], true);
        assert_eq!(finding["process"], "main");
        let died =
            serde_json::to_value(Event::of_process(1.0, "process-died", "body", "exit status 1".into())).unwrap();
        assert_eq!(died["process"], "body");
        assert!(died.get("leg").is_none() && died.get("false_alarm").is_none(), "{died}");
    }
}
