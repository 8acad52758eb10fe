//! The live view: one block per refresh, a line for the body and gait, and one per leg with its
//! broken sensors and every channel's pain.

use std::fmt::Write;

use ipc_types::{CHANNELS_PER_LEG, Channel, Leg, StepPhase};

use crate::stack::Stack;

pub fn render(stack: &Stack) -> String {
    let mut out = String::new();
    let wall = stack.started.elapsed().as_secs_f64();
    let sim = stack.sim_time_s();
    let ratio = if wall > 0.0 { sim / wall } else { 0.0 };
    let truth = stack.truth.unwrap_or_default();
    let gait = stack.gait.unwrap_or_default();
    let counts = stack.walk_counts();
    let _ = writeln!(
        out,
        "hannibal [{}]  sim {sim:7.1} s  wall {wall:7.1} s  sim/real {ratio:5.2}  {}  cycles {}  pauses {}  holes {}  distance {:.2} m  roll {:+.1}°  pitch {:+.1}°{}",
        stack.options.namespace,
        gait.walk_state(),
        counts.step_cycles,
        counts.pauses,
        counts.hole_replacements,
        truth.distance_m,
        truth.roll_deg,
        truth.pitch_deg,
        if truth.fell != 0 { "  FELL" } else { "" },
    );
    let _ = writeln!(
        out,
        "gait: {} legs, duty factor {:.2}{}",
        gait.usable_legs.count_ones(),
        gait.duty_factor,
        [("lesioned", gait.lesioned_legs), ("retrying", gait.retrying_legs)]
            .iter()
            .filter(|(_, bits)| *bits != 0)
            .map(|(what, bits)| format!(
                "  {what}: {}",
                Leg::ALL
                    .iter()
                    .filter(|l| bits >> l.index() & 1 == 1)
                    .map(|l| format!("{} (leg pain {})", l.name(), gait.leg_pain[l.index()]))
                    .collect::<Vec<_>>()
                    .join(" ")
            ))
            .collect::<String>()
    );
    let _ = writeln!(
        out,
        "leg  process             phase      contact  in-hole  drive    contact sensors  broken sensors             pain (hip-pos ... ankle)"
    );
    for leg in Leg::ALL {
        let name = format!("leg-{leg}");
        let process = match stack.child(&name) {
            Some(c) if c.is_running() => format!("up   pid {}", c.pid),
            Some(c) => format!("DEAD ({})", c.exit.as_ref().map(|e| e.describe()).unwrap_or_default()),
            None => "not started".into(),
        };
        let status = stack.status[leg.index()];
        let phase = status.map(|s| s.phase()).unwrap_or(StepPhase::Stance);
        let yes = |b: bool| if b { "yes" } else { "no" };
        let broken = status.map(|s| {
            let names: Vec<&str> = (0..CHANNELS_PER_LEG)
                .filter(|i| s.broken_channels >> i & 1 == 1)
                .map(|i| Channel::ALL[i].name())
                .collect();
            if names.is_empty() { "-".into() } else { names.join(" ") }
        });
        let pains = status.map(|s| s.pain.map(|p| format!("{p:>2}")).join(" "));
        let _ = writeln!(
            out,
            "{leg}   {process:<19} {phase:<10} {:<8} {:<8} {:<8} {:<16} {:<26} {}",
            status.map(|s| yes(s.ground_contact != 0)).unwrap_or("-"),
            yes(truth.foot_in_hole[leg.index()] != 0),
            if truth.leg_driven[leg.index()] != 0 {
                "driven"
            } else {
                "LIMP"
            },
            status
                .map(|s| format!("{} working", s.contact_sensors_used))
                .unwrap_or_else(|| "-".into()),
            broken.unwrap_or_else(|| "-".into()),
            pains.unwrap_or_default(),
        );
    }
    for c in &stack.children {
        if !c.name.starts_with("leg-") && !c.is_running() {
            let _ = writeln!(
                out,
                "{} is DEAD ({})",
                c.name,
                c.exit.as_ref().map(|e| e.describe()).unwrap_or_default()
            );
        }
    }
    out
}
