//! Starting, watching and stopping one process set (DESIGN §9.1).
//!
//! The launcher spawns body-sim, six leg-procs and main-proc in their own process groups (so a
//! terminal's Ctrl-C reaches the launcher, which then stops the set in order), writes each
//! child's output to its log in the run folder, watches for deaths (and restarts with
//! `--respawn`), reads ground truth, the gait and the leg statuses for the live view, takes each
//! judged walk finding as an event, and on stop sends SIGTERM, waits, SIGKILLs what is left, and
//! removes what the namespace left behind.

use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ipc_types::bus::{Bus, Inbox, Signals, list_nodes, remove_namespace_leftovers};
use ipc_types::msg::{
    AppliedFault, FaultAction, FaultRequest, GaitCommand, GroundTruth, JudgedFinding, LegLesion, LegStatus,
    ProcessRequest, SensorInjury,
};
use ipc_types::process::RejectLog;
use ipc_types::{Channel, Finding, LEG_COUNT, Leg, LesionEvent, Namespace, Topic, Transport};
use serde::Serialize;

use crate::placement::Placement;
use crate::signal::signal_of;
use robot_model::config::RestartParams;
use robot_model::schedule::ScheduledSignal;

/// How long stopping waits for the processes to exit after SIGTERM.
pub const STOP_GRACE: Duration = Duration::from_secs(2);
/// The servo-loop latency log body-sim writes in the run folder (with `latency_logs`).
pub const SERVO_LATENCY_LOG: &str = "servo-latency.csv";
/// The upward-path latency log main-proc writes in the run folder (with `latency_logs`).
pub const UPWARD_LATENCY_LOG: &str = "upward-latency.csv";
/// The drive log body-sim writes in the run folder (`hannibal run --record-drives`).
pub const DRIVE_LOG: &str = "drives.csv";

/// What to start.
#[derive(Debug, Clone)]
pub struct StackOptions {
    pub namespace: Namespace,
    pub world: Option<PathBuf>,
    /// The fault timeline body-sim plays (`--faults`).
    pub faults: Option<PathBuf>,
    /// Its process events, in time order, which the launcher plays.
    pub process_events: Vec<ScheduledSignal>,
    pub config: Option<PathBuf>,
    pub lockstep: bool,
    pub duration: Option<f64>,
    pub seed: u64,
    pub run_dir: PathBuf,
    /// What is done when a process dies.
    pub restart: RestartParams,
    /// Lockstep: how long body-sim waits for a silent process's answer before it goes on
    /// (`timing.lockstep_answer_timeout_ms`); its clock stands meanwhile without it being hung.
    pub lockstep_answer_timeout: Duration,
    /// Which leg processors to start (all six normally).
    pub legs: Vec<Leg>,
    /// What carries the control topics.
    pub transport: Transport,
    /// body-sim and main-proc write their latency samples into the run folder at exit.
    pub latency_logs: bool,
    /// body-sim records every frame's joint drives to this file at exit (`--record-drives`).
    pub record_drives: Option<PathBuf>,
    /// The CPUs and priority of each process.
    pub placement: Placement,
}

/// True if the events record a sensor fault on `channel` of `leg` in force at `sim_s`.
pub fn fault_active(events: &[Event], leg: Leg, channel: Channel, sim_s: f64) -> bool {
    fault_in_force(events, &leg.to_string(), &channel.to_string(), sim_s)
}

/// True if the last `fault-injected` or `fault-cleared` of `target` (a channel or a joint) of
/// `leg` at or before `sim_s` was an injection.
fn fault_in_force(events: &[Event], leg: &str, target: &str, sim_s: f64) -> bool {
    events
        .iter()
        .filter(|e| e.sim_time_s <= sim_s + 1e-9)
        .filter(|e| e.leg.as_deref() == Some(leg) && e.target.as_deref() == Some(target))
        .rfind(|e| e.kind == "fault-injected" || e.kind == "fault-cleared")
        .is_some_and(|e| e.kind == "fault-injected")
}

/// True if truth has a failure on `leg` at `sim_s`: a fault on any of its channels or joints, or
/// its leg-proc dead or stopped (and not started or continued since).
pub fn leg_failure_active(events: &[Event], leg: Leg, sim_s: f64) -> bool {
    let (name, process) = (leg.to_string(), format!("leg-{leg}"));
    let before = || events.iter().filter(|e| e.sim_time_s <= sim_s + 1e-9);
    let mut targets: Vec<&str> = before()
        .filter(|e| e.leg.as_deref() == Some(name.as_str()))
        .filter_map(|e| e.target.as_deref())
        .collect();
    targets.sort_unstable();
    targets.dedup();
    let faulty = targets
        .iter()
        .any(|target| fault_in_force(events, &name, target, sim_s));
    let down = before()
        .rfind(|e| e.process == process && e.kind.starts_with("process-"))
        .is_some_and(|e| e.kind == "process-died" || e.kind == "process-stopped");
    faulty || down
}

/// How a process ended.
#[derive(Debug, Clone, Serialize)]
pub struct ExitInfo {
    /// Exit status, if it exited.
    pub code: Option<i32>,
    /// Signal number, if a signal ended it.
    pub signal: Option<i32>,
    /// True if it ended while the set was running (not because the launcher stopped it).
    pub died_during_run: bool,
}

impl ExitInfo {
    fn from_status(status: std::process::ExitStatus, died_during_run: bool) -> Self {
        ExitInfo {
            code: status.code(),
            signal: status.signal(),
            died_during_run,
        }
    }

    pub fn describe(&self) -> String {
        match (self.code, self.signal) {
            (Some(c), _) => format!("exit status {c}"),
            (None, Some(9)) => "killed (SIGKILL)".into(),
            (None, Some(s)) => format!("signal {s}"),
            _ => "unknown".into(),
        }
    }
}

/// One child process of the set.
#[derive(Debug)]
pub struct ChildProcess {
    /// `body`, `main`, `leg-L1` ... `leg-R3`.
    pub name: String,
    program: PathBuf,
    args: Vec<String>,
    log: PathBuf,
    process: Option<std::process::Child>,
    pub pid: i32,
    pub restarts: u32,
    pub exit: Option<ExitInfo>,
    /// Last recorded as stopped (SIGSTOP, `hannibal stop`): a `process-stopped` event.
    stopped: bool,
    /// Stopped, as `waitpid` last reported it.
    reported_stopped: bool,
    /// Asked to stop so that it is started again (`hannibal restart`, a timeline's restart), at
    /// this time: past [`STOP_GRACE`] it gets SIGKILL.
    restart_requested: Option<Instant>,
    /// It died and its restart policy starts it again at this time.
    respawn_at: Option<Instant>,
    /// When it was last started.
    spawned_at: Instant,
    /// Killed by the launcher because it hung: why.
    killed_hung: Option<String>,
}

impl ChildProcess {
    /// The process `name` of the set, not started yet: `program` with `args`, logging to `log`.
    fn new(name: String, program: PathBuf, args: Vec<String>, log: PathBuf) -> Self {
        ChildProcess {
            name,
            program,
            args,
            log,
            process: None,
            pid: 0,
            restarts: 0,
            exit: None,
            stopped: false,
            reported_stopped: false,
            restart_requested: None,
            respawn_at: None,
            spawned_at: Instant::now(),
            killed_hung: None,
        }
    }

    /// Starts the process and places it as `placement` says.
    fn spawn(&mut self, placement: &Placement) -> Result<()> {
        let log = File::options()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("cannot open log file {}", self.log.display()))?;
        let child = Command::new(&self.program)
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .process_group(0)
            .spawn()
            .with_context(|| format!("cannot start {}", self.program.display()))?;
        self.pid = child.id() as i32;
        self.process = Some(child);
        self.exit = None;
        self.stopped = false;
        self.reported_stopped = false;
        self.restart_requested = None;
        self.respawn_at = None;
        self.spawned_at = Instant::now();
        self.killed_hung = None;
        for warning in placement.apply(&self.name, self.pid) {
            tracing::warn!(process = %self.name, "{warning}");
        }
        Ok(())
    }

    pub fn is_running(&self) -> bool {
        self.process.is_some()
    }

    fn signal(&self, signal: i32) {
        if self.process.is_some() {
            // SAFETY: kill(2) on the pid of a child we have not reaped yet.
            unsafe { libc::kill(self.pid, signal) };
        }
    }

    /// Takes what `waitpid` reports of the child since the last look: a stop or a continue
    /// (kept in `reported_stopped`), and its exit, which reaps it. (The parent is told of each
    /// change; reading the state from /proc at every poll took the launcher 1.9 to 2.2 % of a
    /// core on a paced run, against 0.45 % now.)
    fn reap(&mut self, died_during_run: bool) -> Option<&ExitInfo> {
        self.process.as_ref()?;
        loop {
            let mut status = 0;
            // SAFETY: waitpid(2) on our own child, which nothing else reaps (its `Child` is held
            // until here, and std waits for a child only when asked).
            let r = unsafe {
                libc::waitpid(
                    self.pid,
                    &mut status,
                    libc::WNOHANG | libc::WUNTRACED | libc::WCONTINUED,
                )
            };
            if r != self.pid {
                return None;
            }
            if libc::WIFSTOPPED(status) {
                self.reported_stopped = true;
            } else if libc::WIFCONTINUED(status) {
                self.reported_stopped = false;
            } else {
                self.process = None;
                self.exit = Some(ExitInfo::from_status(
                    std::process::ExitStatus::from_raw(status),
                    died_during_run,
                ));
                return self.exit.as_ref();
            }
        }
    }
}

/// Something that happened during the run, with its simulation time (an entry of
/// `summary.json`'s `events`, DESIGN §9.3).
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    pub sim_time_s: f64,
    /// `process-died`, `fell`, `hole-found`, ... (DESIGN §9.3).
    pub kind: String,
    /// The process it happened to, or that reported it.
    pub process: String,
    /// The leg it is about, where one is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leg: Option<String>,
    /// The channel or joint it is about, where one is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// For a walk finding: true where ground truth disagrees with it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_alarm: Option<bool>,
    pub detail: String,
}

impl Event {
    /// An event of a process, about no leg.
    pub fn of_process(sim_time_s: f64, kind: &str, process: &str, detail: String) -> Self {
        Event {
            sim_time_s,
            kind: kind.into(),
            process: process.into(),
            leg: None,
            target: None,
            false_alarm: None,
            detail,
        }
    }

    /// The event of a fault command body-sim carried out: `fault-injected` or `fault-cleared`.
    pub fn of_fault(report: &AppliedFault, request: &FaultRequest) -> Self {
        let (kind, detail) = match request.action {
            FaultAction::Inject { mode, value: Some(v) } => ("fault-injected", format!("{mode} {v}")),
            FaultAction::Inject { mode, value: None } => ("fault-injected", mode.to_string()),
            FaultAction::Clear if report.had_fault != 0 => ("fault-cleared", "repaired".to_string()),
            FaultAction::Clear => ("fault-cleared", "it had no fault".to_string()),
        };
        Event {
            sim_time_s: report.stamp.sim_seconds(),
            kind: kind.into(),
            process: "body".into(),
            leg: Some(request.leg.to_string()),
            target: Some(request.target.to_string()),
            false_alarm: None,
            detail,
        }
    }

    /// The event of a sensor's injury agent changing its verdict (`sensor-broken`,
    /// `sensor-working`); `faulty`: truth has a fault on that channel at the verdict's time. A
    /// sensor declared broken without one is a false alarm.
    pub fn of_sensor_injury(report: &SensorInjury, leg: Leg, channel: Channel, faulty: bool) -> Self {
        let broken = report.broken != 0;
        Event {
            sim_time_s: report.stamp.sim_seconds(),
            kind: if broken { "sensor-broken" } else { "sensor-working" }.into(),
            process: format!("leg-{leg}"),
            leg: Some(leg.to_string()),
            target: Some(channel.to_string()),
            false_alarm: broken.then_some(!faulty),
            detail: format!(
                "pain {}; {}",
                report.pain,
                if faulty {
                    "a fault is on it"
                } else {
                    "no fault is on it"
                }
            ),
        }
    }

    /// The event of a leg's lesion state changing (`leg-lesioned`, `leg-retried`,
    /// `leg-reintegrated`); `failing`: truth has a failure on the leg then. A leg lesioned
    /// without one is a false alarm.
    pub fn of_lesion(report: &LegLesion, leg: Leg, event: LesionEvent, failing: bool) -> Self {
        let lesioned = event == LesionEvent::Lesioned;
        Event {
            sim_time_s: report.stamp.sim_seconds(),
            kind: event.name().into(),
            process: "main".into(),
            leg: Some(leg.to_string()),
            target: None,
            false_alarm: lesioned.then_some(!failing),
            detail: format!(
                "leg pain {}; {}",
                report.leg_pain,
                if failing {
                    "the leg has a failure"
                } else {
                    "the leg has no failure"
                }
            ),
        }
    }

    /// True for the events of sensors declared broken, or legs lesioned, without a failure on
    /// them (DESIGN §9.3 `false_alarms`).
    pub fn is_false_alarm(&self) -> bool {
        (self.kind == "sensor-broken" || self.kind == LesionEvent::Lesioned.name()) && self.false_alarm == Some(true)
    }

    /// The event of a walk finding (main-proc's) as body-sim judged it against ground truth.
    pub fn of_finding(kind: Finding, leg: Leg, verdict: &JudgedFinding) -> Self {
        let [x, y, z] = verdict.foot_world;
        let from = match kind {
            Finding::Cliff => "the cliff edge",
            Finding::Hole | Finding::Perch | Finding::Slip => "the nearest drop",
        };
        let distance = match verdict.distance() {
            Some(d) => format!("{d:.3} m from {from}"),
            None => "the world has no cliff".into(),
        };
        Event {
            sim_time_s: verdict.stamp.sim_seconds(),
            kind: kind.name().into(),
            process: "main".into(),
            leg: Some(leg.to_string()),
            target: None,
            false_alarm: Some(verdict.is_false_alarm()),
            detail: format!("foot at ({x:.3}, {y:.3}, {z:.3}) m, {distance}"),
        }
    }

    /// True for the events of walk findings.
    pub fn is_finding(&self) -> bool {
        self.kind.parse::<Finding>().is_ok()
    }
}

/// A running process set.
pub struct Stack {
    pub options: StackOptions,
    pub children: Vec<ChildProcess>,
    bus: Option<Bus>,
    truth_in: Option<Inbox<GroundTruth>>,
    gait_in: Option<Inbox<GaitCommand>>,
    status_in: Option<Inbox<LegStatus>>,
    verdict_in: Option<Inbox<JudgedFinding>>,
    applied_in: Option<Inbox<AppliedFault>>,
    sensor_injury_in: Option<Inbox<SensorInjury>>,
    lesion_in: Option<Inbox<LegLesion>>,
    request_in: Option<Inbox<ProcessRequest>>,
    /// Judged findings, fault reports and requests that failed validation.
    rejected: RejectLog,
    pub truth: Option<GroundTruth>,
    pub gait: Option<GaitCommand>,
    /// What the main-procs before the one now running counted (a restarted one counts from 0).
    earlier_counts: WalkCounts,
    /// When body-sim's clock last moved, and when main-proc last sent a new gait command.
    clock_moved: Instant,
    gait_came: Instant,
    /// Why the set cannot go on (body-sim or main-proc lost for good), once it cannot.
    ended: Option<String>,
    pub status: [Option<LegStatus>; LEG_COUNT],
    pub events: Vec<Event>,
    pub started: Instant,
    /// How many of the timeline's process events have been played.
    process_events_played: usize,
}

/// The walk's counts over the whole run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WalkCounts {
    pub step_cycles: u64,
    pub pauses: u64,
    pub hole_replacements: u32,
}

impl WalkCounts {
    fn of(g: &GaitCommand) -> Self {
        WalkCounts {
            step_cycles: g.step_cycles,
            pauses: g.pauses,
            hole_replacements: g.hole_replacements,
        }
    }

    fn plus(self, o: WalkCounts) -> Self {
        WalkCounts {
            step_cycles: self.step_cycles + o.step_cycles,
            pauses: self.pauses + o.pauses,
            hole_replacements: self.hole_replacements + o.hole_replacements,
        }
    }
}

/// The directory of the stack's executables: the launcher's own.
pub fn bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the launcher's own executable")?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

impl Stack {
    /// Starts the set. Fails (starting nothing) if the namespace already has live processes.
    pub fn start(options: StackOptions) -> Result<Stack> {
        let ns = &options.namespace;
        if let Some(n) = list_nodes(ns).into_iter().find(|n| n.alive) {
            bail!(
                "namespace `{ns}` already has a running stack ({} is alive, pid {}): stop it first or choose another --ns",
                n.process,
                n.pid
            );
        }
        remove_namespace_leftovers(ns);
        std::fs::create_dir_all(&options.run_dir)
            .with_context(|| format!("cannot create run folder {}", options.run_dir.display()))?;
        let run_dir = std::fs::canonicalize(&options.run_dir).unwrap_or_else(|_| options.run_dir.clone());
        let bins = bin_dir()?;
        let mut common = vec![
            "--ns".to_string(),
            ns.to_string(),
            "--transport".to_string(),
            options.transport.to_string(),
        ];
        if let Some(c) = &options.config {
            common.extend(["--config".into(), c.display().to_string()]);
        }
        if options.lockstep {
            common.push("--lockstep".into());
        }
        let mut body_args = common.clone();
        body_args.extend(["--seed".into(), options.seed.to_string()]);
        if let Some(w) = &options.world {
            body_args.extend(["--world".into(), w.display().to_string()]);
        }
        if let Some(d) = options.duration {
            body_args.extend(["--duration".into(), d.to_string()]);
        }
        if let Some(f) = &options.faults {
            body_args.extend(["--faults".into(), f.display().to_string()]);
        }
        let mut main_args = common.clone();
        if options.legs.len() < LEG_COUNT {
            let legs: Vec<String> = options.legs.iter().map(Leg::to_string).collect();
            for a in [&mut body_args, &mut main_args] {
                a.extend(["--legs".into(), legs.join(",")]);
            }
        }
        if options.latency_logs {
            let log = |name: &str| run_dir.join(name).display().to_string();
            body_args.extend(["--latency-log".into(), log(SERVO_LATENCY_LOG)]);
            main_args.extend(["--latency-log".into(), log(UPWARD_LATENCY_LOG)]);
        }
        if let Some(path) = &options.record_drives {
            let path = std::path::absolute(path).unwrap_or_else(|_| path.clone());
            body_args.extend(["--record-drives".into(), path.display().to_string()]);
        }
        let mut specs = vec![("body".to_string(), "body-sim", body_args)];
        for leg in &options.legs {
            let mut a = common.clone();
            a.extend(["--leg".into(), leg.to_string()]);
            specs.push((format!("leg-{leg}"), "leg-proc", a));
        }
        specs.push(("main".to_string(), "main-proc", main_args));

        // The launcher's own node first, so that the observers exist before the first frame.
        let bus = Bus::open(ns, "launcher", Signals::Ignore)?;
        let truth_in = bus.inbox(Topic::Truth)?;
        let gait_in = bus.inbox(Topic::Gait)?;
        let status_in = bus.inbox(Topic::LegStatus)?;
        let verdict_in = bus.inbox(Topic::FindingVerdict)?;
        let applied_in = bus.inbox(Topic::AppliedFault)?;
        let sensor_injury_in = bus.inbox(Topic::SensorInjury)?;
        let lesion_in = bus.inbox(Topic::LegLesion)?;
        let request_in = bus.inbox(Topic::ProcessRequest)?;
        let mut stack = Stack {
            children: Vec::new(),
            bus: Some(bus),
            truth_in: Some(truth_in),
            gait_in: Some(gait_in),
            status_in: Some(status_in),
            verdict_in: Some(verdict_in),
            applied_in: Some(applied_in),
            sensor_injury_in: Some(sensor_injury_in),
            lesion_in: Some(lesion_in),
            request_in: Some(request_in),
            rejected: RejectLog::default(),
            truth: None,
            gait: None,
            earlier_counts: WalkCounts::default(),
            clock_moved: Instant::now(),
            gait_came: Instant::now(),
            ended: None,
            status: [None; LEG_COUNT],
            events: Vec::new(),
            started: Instant::now(),
            process_events_played: 0,
            options,
        };
        for (name, program, args) in specs {
            let log = stack.options.run_dir.join(format!("{name}.log"));
            let mut child = ChildProcess::new(name, bins.join(program), args, log);
            if let Err(e) = child.spawn(&stack.options.placement) {
                stack.children.push(child);
                stack.stop_processes();
                return Err(e);
            }
            stack.children.push(child);
        }
        Ok(stack)
    }

    pub fn sim_time_s(&self) -> f64 {
        self.truth.map(|t| t.stamp.sim_seconds()).unwrap_or(0.0)
    }

    /// Reads what arrived and watches the children. Call every few tens of milliseconds.
    pub fn poll(&mut self) -> Result<()> {
        if let Some(t) = self.truth_in.as_ref().map(|i| i.latest()).transpose()?.flatten() {
            if t.fell != 0 && self.truth.is_none_or(|old| old.fell == 0) {
                self.events.push(Event::of_process(
                    t.stamp.sim_seconds(),
                    "fall",
                    "body",
                    format!(
                        "body at {:?}, roll {:.1}°, pitch {:.1}°",
                        t.body_position, t.roll_deg, t.pitch_deg
                    ),
                ));
            }
            if self
                .truth
                .is_none_or(|old| old.stamp.sim_time_ns != t.stamp.sim_time_ns)
            {
                self.clock_moved = Instant::now();
            }
            self.truth = Some(t);
        }
        if let Some(g) = self.gait_in.as_ref().map(|i| i.latest()).transpose()?.flatten() {
            if let Some(old) = self.gait {
                // A restarted main-proc counts from 0: what the one before counted is kept.
                let (before, now) = (WalkCounts::of(&old), WalkCounts::of(&g));
                if now.step_cycles < before.step_cycles
                    || now.pauses < before.pauses
                    || now.hole_replacements < before.hole_replacements
                {
                    self.earlier_counts = self.earlier_counts.plus(before);
                }
            }
            if self.gait.is_none_or(|old| old.stamp.seq != g.stamp.seq) {
                self.gait_came = Instant::now();
            }
            self.gait = Some(g);
        }
        if let Some(inbox) = &self.status_in {
            while let Some(s) = inbox.receive()? {
                if let Ok(leg) = s.validate() {
                    self.status[leg.index()] = Some(s);
                }
            }
        }
        if let Some(inbox) = &self.verdict_in {
            while let Some(v) = inbox.receive()? {
                match v.validate() {
                    Ok((kind, leg)) => self.events.push(Event::of_finding(kind, leg, &v)),
                    Err(e) => self.rejected.reject(&e),
                }
            }
        }
        if let Some(inbox) = &self.applied_in {
            while let Some(report) = inbox.receive()? {
                // A refused command changed nothing (body-sim's log says why).
                if report.applied == 0 {
                    continue;
                }
                match report.command.validate() {
                    Ok(request) => self.events.push(Event::of_fault(&report, &request)),
                    Err(e) => self.rejected.reject(&e),
                }
            }
        }
        // After the faults: a verdict is judged against the faults applied up to its frame.
        if let Some(inbox) = &self.sensor_injury_in {
            while let Some(report) = inbox.receive()? {
                match report.validate() {
                    Ok((leg, channel)) => {
                        let faulty = fault_active(&self.events, leg, channel, report.stamp.sim_seconds());
                        self.events.push(Event::of_sensor_injury(&report, leg, channel, faulty));
                    }
                    Err(e) => self.rejected.reject(&e),
                }
            }
        }
        if let Some(inbox) = &self.lesion_in {
            while let Some(report) = inbox.receive()? {
                match report.validate() {
                    Ok((leg, event)) => {
                        let failing = leg_failure_active(&self.events, leg, report.stamp.sim_seconds());
                        self.events.push(Event::of_lesion(&report, leg, event, failing));
                    }
                    Err(e) => self.rejected.reject(&e),
                }
            }
        }
        let now = self.sim_time_s();
        self.play_process_events(now)?;
        let mut requested = Vec::new();
        if let Some(inbox) = &self.request_in {
            while let Some(r) = inbox.receive()? {
                match r.validate() {
                    Ok(wake) => requested.push(wake.process_name()),
                    Err(e) => self.rejected.reject(&e),
                }
            }
        }
        for name in requested {
            self.restart(&name, now, "on request")?;
        }
        for i in 0..self.children.len() {
            let Some(exit) = self.children[i].reap(true).cloned() else {
                continue;
            };
            let name = self.children[i].name.clone();
            if self.children[i].restart_requested.is_some() {
                let child = &mut self.children[i];
                child.restarts += 1;
                child.spawn(&self.options.placement)?;
                tracing::info!(process = %name, "restarted ({})", exit.describe());
                self.events.push(Event::of_process(
                    now,
                    "process-restarted",
                    &name,
                    format!("restart {}, asked for (it {})", child.restarts, exit.describe()),
                ));
                continue;
            }
            let policy = self.options.restart.of(&name);
            let child = &mut self.children[i];
            let how = match child.killed_hung.take() {
                Some(why) => format!("{why}: killed"),
                None => exit.describe(),
            };
            let after = if name == "body" {
                "not restarted (a new body-sim would be a new run)".to_string()
            } else if !policy.respawn {
                "not restarted (respawn is off)".to_string()
            } else if child.restarts >= policy.max_restarts {
                format!("not restarted: it was restarted {} times already", child.restarts)
            } else {
                child.respawn_at = Some(Instant::now() + Duration::from_secs_f64(policy.restart_delay_s));
                format!("restarted in {} s", policy.restart_delay_s)
            };
            tracing::warn!(process = %name, "process died: {how}; {after}");
            self.events
                .push(Event::of_process(now, "process-died", &name, format!("{how}; {after}")));
            if child.respawn_at.is_none() && self.ended.is_none() && (name == "body" || name == "main") {
                self.ended = Some(if name == "body" {
                    format!("body died ({how}): the robot's body and world are gone")
                } else {
                    format!("main died ({how}), {after}: nothing walks the robot")
                });
            }
        }
        for child in &mut self.children {
            // Asked to restart, but it does not stop: killed.
            if child.is_running() && child.restart_requested.is_some_and(|t| t.elapsed() > STOP_GRACE) {
                tracing::warn!(process = %child.name, "did not stop within {STOP_GRACE:?} for its restart: SIGKILL");
                child.signal(libc::SIGKILL);
            }
            if child.respawn_at.is_some_and(|t| Instant::now() >= t) {
                child.restarts += 1;
                child.spawn(&self.options.placement)?;
                self.events.push(Event::of_process(
                    now,
                    "process-restarted",
                    &child.name,
                    format!("restart {}", child.restarts),
                ));
            }
        }
        self.watch_hung();
        // A process stopped (SIGSTOP) or continued since the last look.
        // (One killed for hanging is neither: it is dying.)
        for child in self
            .children
            .iter_mut()
            .filter(|c| c.is_running() && c.killed_hung.is_none())
        {
            let stopped = child.reported_stopped;
            if stopped != child.stopped {
                child.stopped = stopped;
                let (kind, detail) = if stopped {
                    ("process-stopped", "stopped: it runs no more until continued")
                } else {
                    ("process-continued", "running again")
                };
                tracing::warn!(process = %child.name, "{detail}");
                self.events
                    .push(Event::of_process(now, kind, &child.name, detail.into()));
            }
        }
        Ok(())
    }

    /// body-sim or main-proc hung: no output for `restart.hung_after_s` of wall time (body-sim:
    /// its clock stands still, in lockstep that long beyond the answer timeout it may wait for a
    /// silent process; main-proc: no new gait command while the clock moves). main-proc
    /// is killed, and restarted if its policy says so; otherwise the set cannot go on. A hung
    /// leg-proc is left to the robot, which lesions its leg.
    fn watch_hung(&mut self) {
        let limit = Duration::from_secs_f64(self.options.restart.hung_after_s);
        let clock_started = self.sim_time_s() > 0.0;
        if self.ended.is_some() || self.finished() || !clock_started {
            return;
        }
        let silent_for = |c: &ChildProcess, since: Instant| since.max(c.spawned_at).elapsed();
        // In lockstep the clock also stands while body-sim waits for a silent process.
        let body_limit = if self.options.lockstep {
            limit + self.options.lockstep_answer_timeout
        } else {
            limit
        };
        let clock_stands = self
            .child("body")
            .filter(|c| c.is_running())
            .map(|c| silent_for(c, self.clock_moved))
            .filter(|&d| d > body_limit);
        if let Some(d) = clock_stands {
            let why = format!("body hung: its clock has not moved for {:.1} s", d.as_secs_f64());
            tracing::error!("{why}; the set stops");
            self.ended = Some(why);
            return;
        }
        let policy = self.options.restart.of("main");
        let gait_came = self.gait_came;
        let Some(main) = self
            .children
            .iter_mut()
            .find(|c| c.name == "main" && c.is_running() && c.killed_hung.is_none() && c.restart_requested.is_none())
        else {
            return;
        };
        // Only while the clock moves: a body-sim that stopped stops main-proc's gait commands
        // too (and is the one hung).
        let silent = silent_for(main, gait_came);
        if silent <= limit || self.clock_moved.elapsed() > limit / 2 {
            return;
        }
        let why = format!("hung (no gait command for {:.1} s)", silent.as_secs_f64());
        if policy.respawn && main.restarts < policy.max_restarts {
            tracing::warn!(process = "main", "{why}: SIGKILL, then a restart");
            main.killed_hung = Some(why);
            main.signal(libc::SIGKILL);
        } else {
            let after = if policy.respawn {
                format!("not restarted: it was restarted {} times already", main.restarts)
            } else {
                "not restarted (respawn is off)".into()
            };
            tracing::error!(process = "main", "{why}, {after}; the set stops");
            self.ended = Some(format!("main {why}, {after}: nothing walks the robot"));
        }
    }

    /// Sends the signals of the timeline's process events whose time has come (`now`, simulated);
    /// what they do is recorded as it is seen (`process-died`, `process-stopped` ...).
    fn play_process_events(&mut self, now: f64) -> Result<()> {
        while let Some(event) = self.options.process_events.get(self.process_events_played)
            && event.at_s <= now
        {
            self.process_events_played += 1;
            let Some((signal, name)) = signal_of(event.action) else {
                let process = event.process.clone();
                self.restart(&process, now, "by the timeline")?;
                continue;
            };
            match self.children.iter().find(|c| c.name == event.process && c.is_running()) {
                Some(child) => {
                    tracing::info!(process = %child.name, at_s = event.at_s, sim_s = now, "timeline: {name}");
                    child.signal(signal);
                }
                None => tracing::warn!(
                    process = %event.process,
                    at_s = event.at_s,
                    "timeline: {name} not sent, the process does not run"
                ),
            }
        }
        Ok(())
    }

    /// Restarts a process: one that runs is asked to stop (SIGTERM, and SIGCONT should it be
    /// stopped) and started again once it has exited; one that does not run (killed, without
    /// respawn) is started at once.
    fn restart(&mut self, name: &str, now: f64, why: &str) -> Result<()> {
        let Some(child) = self.children.iter_mut().find(|c| c.name == name) else {
            tracing::warn!(process = %name, "restart {why}: no such process in this set");
            return Ok(());
        };
        if let Err(e) = robot_model::schedule::restartable(name) {
            tracing::warn!(process = %name, "restart {why} refused: {e}");
            return Ok(());
        }
        if child.is_running() {
            tracing::info!(process = %name, "restart {why}: stopping it");
            child.restart_requested = Some(Instant::now());
            child.signal(libc::SIGTERM);
            child.signal(libc::SIGCONT);
            return Ok(());
        }
        child.restarts += 1;
        child.spawn(&self.options.placement)?;
        self.events.push(Event::of_process(
            now,
            "process-restarted",
            name,
            format!("restart {}, asked for {why}", child.restarts),
        ));
        Ok(())
    }

    /// True once the run's duration is reached.
    pub fn finished(&self) -> bool {
        self.truth.is_some_and(|t| t.finished != 0)
    }

    /// Why the set cannot go on, once it cannot: body-sim gone or hung, or main-proc gone or
    /// hung and not restarted.
    pub fn ended(&self) -> Option<&str> {
        self.ended.as_deref()
    }

    /// The walk's counts over the run, across main-proc restarts.
    pub fn walk_counts(&self) -> WalkCounts {
        let now = self.gait.as_ref().map(WalkCounts::of).unwrap_or_default();
        self.earlier_counts.plus(now)
    }

    /// The child process called `name` (`body`, `main`, `leg-L1` ...).
    pub fn child(&self, name: &str) -> Option<&ChildProcess> {
        self.children.iter().find(|c| c.name == name)
    }

    /// SIGTERM to every child, a grace period, then SIGKILL for what is left.
    fn stop_processes(&mut self) {
        for c in &self.children {
            c.signal(libc::SIGTERM);
            // A stopped process takes the SIGTERM in once it runs again.
            c.signal(libc::SIGCONT);
        }
        let deadline = Instant::now() + STOP_GRACE;
        while Instant::now() < deadline && self.children.iter().any(ChildProcess::is_running) {
            for c in &mut self.children {
                c.reap(false);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        for c in &mut self.children {
            if c.is_running() {
                tracing::warn!(process = %c.name, "did not stop within {STOP_GRACE:?}: SIGKILL");
                c.signal(libc::SIGKILL);
                if let Some(mut p) = c.process.take() {
                    let status = p.wait().ok();
                    c.exit = status.map(|s| ExitInfo::from_status(s, false));
                }
            }
        }
    }

    /// Stops the set and cleans the namespace: nothing of it is left in /dev/shm, the iceoryx2
    /// root folder or the socket folder.
    pub fn stop(&mut self) {
        self.stop_processes();
        self.truth_in = None;
        self.gait_in = None;
        self.status_in = None;
        self.verdict_in = None;
        self.applied_in = None;
        self.sensor_injury_in = None;
        self.lesion_in = None;
        self.request_in = None;
        if let Some(bus) = self.bus.take() {
            bus.cleanup_dead_nodes();
        }
        remove_namespace_leftovers(&self.options.namespace);
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        if self.bus.is_some() {
            self.stop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reaps `child` until `done` says what it reported is in, or panics after 10 s.
    fn reap_until(child: &mut ChildProcess, done: impl Fn(&ChildProcess) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while !done(child) {
            assert!(Instant::now() < deadline, "waitpid never reported it");
            child.reap(true);
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_child_stopped_continued_and_killed_is_seen_to_be_each_without_reading_proc() {
        let dir = std::env::temp_dir().join(format!("hannibal-reap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut child = ChildProcess::new(
            "sleeper".into(),
            "sleep".into(),
            vec!["30".into()],
            dir.join("sleeper.log"),
        );
        child.spawn(&Placement::default()).unwrap();
        assert!(child.reap(true).is_none());
        child.signal(libc::SIGSTOP);
        reap_until(&mut child, |c| c.reported_stopped);
        child.signal(libc::SIGCONT);
        reap_until(&mut child, |c| !c.reported_stopped);
        assert!(child.is_running());
        child.signal(libc::SIGKILL);
        reap_until(&mut child, |c| !c.is_running());
        let exit = child.exit.as_ref().unwrap();
        assert_eq!((exit.code, exit.signal), (None, Some(libc::SIGKILL)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
