//! `hannibal status [--ns] [--json]` (DESIGN §9.1, §9.3): a snapshot of every leg's health in a
//! running stack: its leg-proc, whether it is lesioned, and every sensor's pain, injury state and
//! recalibrated offset, from the newest leg status of each leg-proc; the gait from main-proc's
//! newest gait command.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use ipc_types::bus::{Bus, NodeInfo, Signals, list_nodes};
use ipc_types::msg::{GaitCommand, GroundTruth, LegStatus};
use ipc_types::process::parse_namespace;
use ipc_types::service::DEFAULT_NAMESPACE;
use ipc_types::{CHANNELS_PER_LEG, Channel, LEG_COUNT, Leg, Namespace, Topic};
use serde::Serialize;

use crate::procfs;

/// How long the command waits for a leg status of every running leg-proc.
const STATUS_WAIT: Duration = Duration::from_secs(2);
/// How often it looks.
const STATUS_POLL: Duration = Duration::from_millis(5);

#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// The stack's namespace.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    namespace: Namespace,
    /// Print one JSON object (DESIGN §9.3) instead of a table.
    #[arg(long)]
    json: bool,
}

/// The snapshot `hannibal status --json` prints.
#[derive(Debug, Serialize)]
pub struct Snapshot {
    /// Simulation time of the newest ground truth (s).
    pub sim_time_s: Option<f64>,
    pub gait: Option<GaitSnapshot>,
    pub legs: Vec<LegHealth>,
}

#[derive(Debug, Serialize)]
pub struct GaitSnapshot {
    /// The legs that take part in the gait.
    pub usable_legs: Vec<String>,
    pub duty_factor: f32,
    pub walk_state: String,
}

#[derive(Debug, Serialize)]
pub struct ProcessState {
    /// `running`, `sleeping`, `stopped`, `dead` (its node is left by a killed process), or
    /// `absent`.
    pub state: String,
    pub pid: Option<i32>,
}

#[derive(Debug, Serialize)]
pub struct LegHealth {
    pub leg: String,
    pub process: ProcessState,
    pub lesioned: bool,
    /// main-proc's leg pain for this leg (0..=15); `null` before main-proc's first gait command.
    pub leg_pain: Option<u8>,
    /// Every channel's health, from the leg's newest status (empty without one).
    pub sensors: Vec<SensorHealth>,
}

#[derive(Debug, Serialize)]
pub struct SensorHealth {
    pub channel: String,
    /// 0..=15.
    pub pain: u8,
    /// `working` or `broken`.
    pub state: &'static str,
    /// The DC offset recalibration found (counts).
    pub offset_counts: f32,
}

/// `hannibal status`.
pub fn run(args: StatusArgs) -> Result<ExitCode> {
    let ns = &args.namespace;
    let nodes = list_nodes(ns);
    if !nodes.iter().any(|n| n.alive) {
        bail!("no processes in namespace `{ns}` (start them with `hannibal run --ns {ns}`)");
    }
    let bus = Bus::open(ns, "status-command", Signals::Ignore)?;
    let status_in = bus.inbox::<LegStatus>(Topic::LegStatus)?;
    let gait_in = bus.inbox::<GaitCommand>(Topic::Gait)?;
    let truth_in = bus.inbox::<GroundTruth>(Topic::Truth)?;
    let leg_node = |leg: Leg| nodes.iter().find(|n| n.process == format!("leg-{leg}"));
    let expected: Vec<Leg> = Leg::ALL
        .iter()
        .copied()
        .filter(|l| leg_node(*l).is_some_and(|n| n.alive && procfs::state(n.pid) != "stopped"))
        .collect();
    let mut status: [Option<LegStatus>; LEG_COUNT] = [None; LEG_COUNT];
    let (mut gait, mut truth) = (None, None);
    let deadline = Instant::now() + STATUS_WAIT;
    loop {
        while let Some(s) = status_in.receive()? {
            if let Ok(leg) = s.validate() {
                status[leg.index()] = Some(s);
            }
        }
        if let Some(g) = gait_in.latest()?.filter(|g| g.validate().is_ok()) {
            gait = Some(g);
        }
        if let Some(t) = truth_in.latest()? {
            truth = Some(t);
        }
        let complete = expected.iter().all(|l| status[l.index()].is_some());
        if (complete && gait.is_some() && truth.is_some()) || Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(STATUS_POLL);
    }
    let snapshot = Snapshot::new(truth, gait, &status, leg_node);
    let text = if args.json {
        serde_json::to_string_pretty(&snapshot)? + "\n"
    } else {
        snapshot.table()
    };
    // A reader that stops early (`hannibal status | head -3`) is not an error.
    match std::io::Write::write_all(&mut std::io::stdout().lock(), text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(ExitCode::SUCCESS),
    }
}

impl Snapshot {
    fn new<'a>(
        truth: Option<GroundTruth>,
        gait: Option<GaitCommand>,
        status: &[Option<LegStatus>; LEG_COUNT],
        node: impl Fn(Leg) -> Option<&'a NodeInfo>,
    ) -> Snapshot {
        let legs = Leg::ALL
            .iter()
            .map(|&leg| {
                let process = match node(leg) {
                    Some(n) if n.alive => ProcessState {
                        state: procfs::state(n.pid).into(),
                        pid: Some(n.pid),
                    },
                    Some(n) => ProcessState {
                        state: "dead".into(),
                        pid: Some(n.pid),
                    },
                    None => ProcessState {
                        state: "absent".into(),
                        pid: None,
                    },
                };
                let sensors = status[leg.index()]
                    .map(|s| {
                        (0..CHANNELS_PER_LEG)
                            .map(|i| SensorHealth {
                                channel: Channel::ALL[i].to_string(),
                                pain: s.pain[i],
                                state: if s.broken_channels >> i & 1 == 1 {
                                    "broken"
                                } else {
                                    "working"
                                },
                                offset_counts: s.offset_counts[i],
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                LegHealth {
                    leg: leg.to_string(),
                    process,
                    lesioned: gait.is_some_and(|g| g.lesioned_legs >> leg.index() & 1 == 1),
                    leg_pain: gait.map(|g| g.leg_pain[leg.index()]),
                    sensors,
                }
            })
            .collect();
        Snapshot {
            sim_time_s: truth.map(|t| t.stamp.sim_seconds()),
            gait: gait.map(|g| GaitSnapshot {
                usable_legs: Leg::ALL
                    .iter()
                    .filter(|l| g.usable_legs >> l.index() & 1 == 1)
                    .map(|l| l.to_string())
                    .collect(),
                duty_factor: g.duty_factor,
                walk_state: g.walk_state().name().into(),
            }),
            legs,
        }
    }

    /// The snapshot as a table: a line for the stack, one per leg.
    fn table(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::new();
        let time = self.sim_time_s.map_or("-".into(), |t| format!("{t:.3} s"));
        let gait = self.gait.as_ref().map_or("no gait command seen".into(), |g| {
            format!(
                "{}, {} legs ({}), duty factor {:.2}",
                g.walk_state,
                g.usable_legs.len(),
                g.usable_legs.join(" "),
                g.duty_factor
            )
        });
        let _ = writeln!(out, "simulated {time}: {gait}");
        let names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
        let _ = writeln!(
            out,
            "{:<4} {:<18} {:<9} {:<9} {:<34} PAIN ({})",
            "LEG",
            "PROCESS",
            "LESIONED",
            "LEG PAIN",
            "BROKEN SENSORS",
            names.join(" ")
        );
        for leg in &self.legs {
            let process = match leg.process.pid {
                Some(pid) => format!("{} {pid}", leg.process.state),
                None => leg.process.state.clone(),
            };
            let broken: Vec<&str> = leg
                .sensors
                .iter()
                .filter(|s| s.state == "broken")
                .map(|s| s.channel.as_str())
                .collect();
            let (broken, pains) = if leg.sensors.is_empty() {
                ("no status".to_string(), String::new())
            } else {
                let broken = if broken.is_empty() {
                    "-".into()
                } else {
                    broken.join(" ")
                };
                let pains: Vec<String> = leg.sensors.iter().map(|s| s.pain.to_string()).collect();
                (broken, pains.join(" "))
            };
            let _ = writeln!(
                out,
                "{:<4} {:<18} {:<9} {:<9} {:<34} {pains}",
                leg.leg,
                process,
                if leg.lesioned { "yes" } else { "no" },
                leg.leg_pain.map_or("-".into(), |p| p.to_string()),
                broken
            );
        }
        out
    }
}
