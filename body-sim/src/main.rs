//! `body-sim`: the robot's body and the clock. One event loop: step the physics at 1 kHz with the
//! duty cycles the leg-procs last sent, publish each leg's sensor frame, the body frame and the
//! ground truth at 200 Hz, and collect the answers. Each walk finding main-proc reports (a hole,
//! a perch, a slip, a cliff) is judged against ground truth here, with the true foot position, and
//! the verdict published for the evaluators.
//!
//! Every frame's physics steps are computed together, driven by the answers to the last frame.
//! Paced (default): body-sim blocks on its wake-up event, taking each answer in as it arrives,
//! until every process has answered or `paced_physics_margin_ms` before the next frame is due;
//! then it steps the physics and sends the new frame when it is due. So it wakes about twice a
//! frame, not at every physics step, and a paced run whose answers come in time steps exactly as a
//! lockstep one. A leg whose servo commands stop for `paced_silent_after_s` of simulated time goes
//! limp. Lockstep (`--lockstep`): the next frame is simulated only when every live leg-proc has
//! answered the last one, and sent only when main-proc has answered its body frame too (the
//! physics runs while main-proc computes its gait command); a process that has not answered
//! within the wall-clock timeout is silent (not waited for), and a silent leg goes limp
//! `paced_silent_after_s` after its last answer in simulated time, as paced, until it answers
//! again.
//! A walk finding is judged against the true feet of the last frame sent: the one it was made on,
//! unless it comes after the next frame went out (a late main-proc).
//!
//! Faults (DESIGN §5): a fault command on the `fault` service (from `hannibal fault` and `hannibal
//! clear`) is validated and applied to the sensor pipeline before the next frame is read, and
//! published as carried out (or refused) on `truth/fault` with that frame's stamp; ground truth carries every channel's fault. With
//! `--faults FILE` (a DESIGN §9.2 timeline), each event is applied the same way on the first frame
//! at or after its time.
//!
//! With `--latency-log FILE`, the servo loop of every servo command (its receipt here minus the
//! CLOCK_MONOTONIC stamp of the sensor frame it answers) is written to FILE at exit.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use body_sim::drive_log::{self, DriveLog, DriveRecorder};
use body_sim::faults::{self, ActuatorFaults};
use body_sim::hexapod::Hexapod;
use body_sim::motor::JointDrive;
use body_sim::sensors::SensorPipeline;
use body_sim::truth::{TruthTracker, finding_distance_m, judge_finding};
use clap::Parser;
use ipc_types::bus::{Bus, Inbox, Outbox, Wake, Waker, Woken};
use ipc_types::latency::LatencyLog;
use ipc_types::msg::{
    AppliedFault, BodyFrame, FaultCommand, FaultRequest, GaitCommand, GroundTruth, JudgedFinding, NO_SUCH_PLACE_M,
    SensorFrame, ServoCommand, Stamp, WalkFinding,
};
use ipc_types::process::{CommonArgs, RejectLog, bad_input, exit_status, init_tracing};
use ipc_types::{Finding, LEG_COUNT, Leg, Topic, monotonic_ns};
use robot_model::schedule::{FaultSchedule, ScheduledFault};
use robot_model::{StackConfig, World};
use tracing::{info, warn};

/// The robot's body: physics, motors, sensors, ground truth and the clock.
#[derive(Debug, Parser)]
#[command(name = "body-sim", version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// World file (TOML); the built-in default world if not given.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Seed of the sensor noise and calibration spread.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds after which the physics holds (and ground truth says `finished`).
    #[arg(long)]
    duration: Option<f64>,
    /// The leg-procs that are started, comma-separated (default: all six); the others are limp
    /// from the start, so start-up and lockstep do not wait for them.
    #[arg(long, value_delimiter = ',')]
    legs: Option<Vec<Leg>>,
    /// Write the servo-loop latency of every servo command to this CSV file at exit.
    #[arg(long)]
    latency_log: Option<std::path::PathBuf>,
    /// Record every frame's joint drives to this file at exit (for `--replay-drives`).
    #[arg(long)]
    record_drives: Option<PathBuf>,
    /// A fault timeline (DESIGN §9.2): each event is applied on the first frame at or after its
    /// simulation time.
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Talk to no other process: step the world with the drives recorded in this file, time it,
    /// print the figures as JSON and exit (the physics bound of `hannibal bench`).
    #[arg(long, conflicts_with = "record_drives")]
    replay_drives: Option<PathBuf>,
}

/// How long body-sim waits at start-up for every process to answer its first frame.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(20);
/// How often a frame whose answers are awaited is sent again, for a process that subscribed
/// after it went out: at start-up, and in lockstep a process restarted meanwhile (a subscriber
/// does not see what was sent before it).
const RESEND_PERIOD: Duration = Duration::from_millis(50);
/// A paced run that falls this far behind its wall-clock schedule starts a new schedule.
const MAX_PACED_LAG: Duration = Duration::from_millis(100);

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing();
    let span = tracing::info_span!("body-sim", ns = %args.common.namespace);
    let _guard = span.enter();
    let world = match World::load_or_default(args.world.as_deref()) {
        Ok(w) => w,
        Err(e) => return bad_input("body-sim", &e),
    };
    let config = match StackConfig::load_or_default(args.common.config.as_deref()) {
        Ok(c) => c,
        Err(e) => return bad_input("body-sim", &e),
    };
    if let Some(path) = &args.replay_drives {
        return replay(path, &world, &config, args.seed);
    }
    let schedule = match args.faults.as_deref().map(FaultSchedule::load).transpose() {
        Ok(s) => s.unwrap_or_default(),
        Err(e) => return bad_input("body-sim", &e),
    };
    exit_status(run(&args, world, config, schedule))
}

/// `--replay-drives`: the physics bound, printed as one JSON object.
fn replay(path: &std::path::Path, world: &World, config: &StackConfig, seed: u64) -> ExitCode {
    let log = match DriveLog::read(path).and_then(|log| drive_log::check_world(&log, world, path).map(|()| log)) {
        Ok(log) => log,
        Err(e) => return bad_input("body-sim", &e),
    };
    let figures = drive_log::replay(world, config, seed, &log);
    info!(
        frames = figures.frames,
        real_time_factor = figures.real_time_factor,
        physics_step_us = figures.physics_step_us,
        "replayed"
    );
    match serde_json::to_string(&figures) {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(e) => exit_status(Err(anyhow::Error::from(e))),
    }
}

/// Whose answers to a frame body-sim waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Awaited {
    /// The leg-procs' servo commands (they drive the physics).
    Legs,
    /// main-proc's gait command (the leg-procs need it before the next frame).
    Main,
    Everyone,
}

/// What body-sim knows of one process that answers its frames.
#[derive(Debug, Clone, Copy)]
struct Peer {
    /// The newest frame it answered.
    answered_seq: u64,
    /// Simulated time of that frame (s).
    answered_s: f64,
    /// It has answered at least once.
    ever_answered: bool,
    silent: bool,
}

impl Peer {
    fn new() -> Self {
        Peer {
            answered_seq: 0,
            answered_s: 0.0,
            ever_answered: false,
            silent: false,
        }
    }

    /// True if a leg-proc's last servo command still drives its motors at simulated time
    /// `now_s`: it is not silent, or it answered within `silent_after_s` (a motor driver holds
    /// its last command). In lockstep a leg-proc is silent once it misses the wall-clock wait,
    /// at the frame it missed; its leg goes limp `silent_after_s` after its last answer, in
    /// simulated time, as in a paced run, when main-proc too counts it silent.
    fn driven(&self, now_s: f64, silent_after_s: f64) -> bool {
        !self.silent || (self.ever_answered && now_s - self.answered_s <= silent_after_s + 1e-9)
    }

    /// True if the peer is expected to answer frame `seq` and has not yet.
    fn lags(&self, seq: u64) -> bool {
        !self.silent && self.answered_seq < seq
    }

    /// Records an answer to frame `seq` at time `t`; returns true if the peer was silent.
    fn answered(&mut self, seq: u64, t: f64) -> bool {
        let revived = self.silent;
        self.ever_answered = true;
        if seq >= self.answered_seq {
            self.answered_seq = seq;
            self.answered_s = t;
        }
        self.silent = false;
        revived
    }
}

struct Body {
    config: StackConfig,
    world: World,
    hexapod: Hexapod,
    sensors: SensorPipeline,
    truth: TruthTracker,
    seq: u64,
    /// Simulation time in physics steps.
    step: u64,
    finished: bool,
    legs: [Peer; LEG_COUNT],
    duty: [[f32; 3]; LEG_COUNT],
    main: Peer,
    rejected: RejectLog,
    /// The servo loop of every servo command taken in.
    servo_latency: LatencyLog,
    /// The frames last published (re-sent unchanged at start-up, so the noise stream, and with
    /// it a lockstep run, does not depend on how fast the other processes start).
    last_frames: Option<([SensorFrame; LEG_COUNT], BodyFrame)>,
    /// Walk findings judged, and how many of them truth disagreed with.
    findings: u64,
    false_findings: u64,
    /// Every frame's drives, with `--record-drives`.
    recorder: Option<DriveRecorder>,
    /// The true feet of the frame out, against which the findings made on it are judged.
    published_feet: [[f32; 3]; LEG_COUNT],
    /// The fault timeline (`--faults`), in time order, and how many of its events are applied.
    schedule: Vec<ScheduledFault>,
    scheduled_applied: usize,
    /// Fault commands taken in, applied with the next frame.
    pending_faults: Vec<FaultCommand>,
    /// The injected actuator faults.
    actuator_faults: ActuatorFaults,
}

struct Ports {
    sensor_out: Vec<Outbox<SensorFrame>>,
    body_out: Outbox<BodyFrame>,
    truth_out: Outbox<GroundTruth>,
    servo_in: Inbox<ServoCommand>,
    gait_in: Inbox<GaitCommand>,
    finding_in: Inbox<WalkFinding>,
    verdict_out: Outbox<JudgedFinding>,
    fault_in: Inbox<FaultCommand>,
    applied_out: Outbox<AppliedFault>,
}

impl Body {
    fn now_s(&self) -> f64 {
        self.step as f64 * self.config.rates.physics_dt()
    }

    fn stamp(&self) -> Stamp {
        Stamp {
            seq: self.seq,
            sim_time_ns: (self.now_s() * 1e9).round() as u64,
            mono_ns: monotonic_ns(),
        }
    }

    /// Reads every sensor and publishes the current frame: every leg's sensor frame, the body
    /// frame and the ground truth.
    fn publish(&mut self, ports: &Ports) -> Result<()> {
        self.apply_faults_due(ports)?;
        let stamp = self.stamp();
        let counts = self
            .sensors
            .read_frame(&self.hexapod, self.config.sensors.ankle_stiffness_n_m);
        let frames: [SensorFrame; LEG_COUNT] = std::array::from_fn(|i| SensorFrame {
            stamp,
            leg: i as u8,
            counts: counts.legs[i],
            ..Default::default()
        });
        let body = BodyFrame {
            stamp,
            roll_counts: counts.roll_counts,
            pitch_counts: counts.pitch_counts,
            rate_counts: counts.rate_counts,
        };
        self.last_frames = Some((frames, body));
        self.published_feet = std::array::from_fn(|i| self.hexapod.foot_world(Leg::ALL[i]));
        // Ground truth (evaluation only) first: nothing stands between the frames going out and
        // body-sim taking the answers in.
        ports.truth_out.publish(self.ground_truth())?;
        self.resend(ports)
    }

    /// Sends the last frames again, unchanged but for the CLOCK_MONOTONIC stamp, which each
    /// frame gets as it is sent (so a latency counts from the frame's own publication, not from
    /// the start of reading the sensors of every leg).
    fn resend(&self, ports: &Ports) -> Result<()> {
        let sent = |mut stamp: Stamp| {
            stamp.mono_ns = monotonic_ns();
            stamp
        };
        if let Some((frames, body)) = &self.last_frames {
            for (out, frame) in ports.sensor_out.iter().zip(frames) {
                out.send(SensorFrame {
                    stamp: sent(frame.stamp),
                    ..*frame
                })?;
            }
            ports.body_out.send(BodyFrame {
                stamp: sent(body.stamp),
                ..*body
            })?;
        }
        Ok(())
    }

    fn ground_truth(&mut self) -> GroundTruth {
        let (position, orientation) = self.hexapod.body_pose();
        let [roll, pitch, yaw] = self.hexapod.body_roll_pitch_yaw().map(f32::to_degrees);
        let feet: [[f32; 3]; LEG_COUNT] = std::array::from_fn(|i| self.hexapod.foot_world(Leg::ALL[i]));
        let now = self.now_s();
        let on_ground = self.hexapod.body_touches_ground();
        let had_fallen = self.truth.fell;
        self.truth
            .observe(&self.world, now, position[0], roll, pitch, on_ground, &feet);
        if self.truth.fell && !had_fallen {
            warn!(sim_s = now, ?position, roll, pitch, ?feet, "the robot fell");
        }
        let t = &self.truth;
        GroundTruth {
            stamp: self.stamp(),
            body_position: position,
            body_orientation: orientation,
            roll_deg: roll,
            pitch_deg: pitch,
            yaw_deg: yaw,
            distance_m: t.distance_m,
            max_abs_roll_deg: t.max_abs_roll_deg,
            max_abs_pitch_deg: t.max_abs_pitch_deg,
            max_foot_in_hole_s: t.max_foot_in_hole_s,
            cliff_x: self.world.cliff_x().unwrap_or(NO_SUCH_PLACE_M),
            foot_position: feet,
            joint_angle: std::array::from_fn(|i| self.hexapod.joint_state(Leg::ALL[i]).0),
            foot_contact: std::array::from_fn(|i| self.hexapod.foot_contact(Leg::ALL[i]) as u8),
            foot_in_hole: t.foot_in_hole.map(u8::from),
            leg_driven: self
                .legs
                .map(|p| p.driven(now, self.config.timing.paced_silent_after_s) as u8),
            fell: t.fell as u8,
            finished: self.finished as u8,
            sensor_fault: self.sensors.faults.mode_codes(),
            actuator_fault: self.actuator_faults.mode_codes(),
            ..Default::default()
        }
    }

    /// Before a frame is read: carries out the fault commands taken in since the last frame and
    /// the timeline's events now due, so each acts from this frame on and is reported with it.
    fn apply_faults_due(&mut self, ports: &Ports) -> Result<()> {
        for command in std::mem::take(&mut self.pending_faults) {
            self.apply_fault(ports, &command)?;
        }
        while let Some(event) = self.schedule.get(self.scheduled_applied)
            && event.at_s <= self.now_s() + 1e-9
        {
            let command = FaultCommand::new(self.stamp(), &event.request);
            self.scheduled_applied += 1;
            self.apply_fault(ports, &command)?;
        }
        Ok(())
    }

    /// Carries out a fault command, and reports what was done with the frame's stamp.
    fn apply_fault(&mut self, ports: &Ports, command: &FaultCommand) -> Result<()> {
        let (applied, had_fault) = match command.validate() {
            Ok(request) => match self.carry_out(&request) {
                Ok(had_fault) => {
                    info!(sim_s = self.now_s(), "fault command carried out: {request}");
                    (true, had_fault)
                }
                Err(why) => {
                    warn!(sim_s = self.now_s(), "fault command refused: {request}: {why}");
                    (false, false)
                }
            },
            Err(e) => {
                self.rejected.reject(&e);
                (false, false)
            }
        };
        ports.applied_out.send(AppliedFault {
            stamp: self.stamp(),
            command: *command,
            applied: applied as u8,
            had_fault: had_fault as u8,
            ..Default::default()
        })?;
        Ok(())
    }

    /// Injects or clears a fault (from the next physics step for an actuator); for a clear, true
    /// if the target had a fault.
    fn carry_out(&mut self, request: &FaultRequest) -> Result<bool, String> {
        faults::carry_out(&mut self.sensors.faults, &mut self.actuator_faults, request)
    }

    /// Takes in every answer that has arrived.
    fn drain(&mut self, ports: &Ports) -> Result<()> {
        while let Some(cmd) = ports.servo_in.receive()? {
            match cmd.validate() {
                Ok(leg) => {
                    self.servo_latency
                        .record_now(cmd.stamp.sim_time_ns, leg as u8, cmd.frame_mono_ns);
                    let peer = &mut self.legs[leg.index()];
                    let newest = cmd.stamp.seq >= peer.answered_seq;
                    if peer.answered(cmd.stamp.seq, cmd.stamp.sim_seconds()) {
                        info!(leg = %leg, "leg-proc answers again: its motors get drive");
                    }
                    if newest {
                        self.duty[leg.index()] = cmd.duty;
                    }
                }
                Err(e) => self.rejected.reject(&e),
            }
        }
        while let Some(gait) = ports.gait_in.receive()? {
            if self.main.answered(gait.stamp.seq, gait.stamp.sim_seconds()) {
                info!("main-proc answers again");
            }
        }
        while let Some(finding) = ports.finding_in.receive()? {
            match finding.validate() {
                Ok((kind, leg)) => self.judge(ports, &finding, kind, leg)?,
                Err(e) => self.rejected.reject(&e),
            }
        }
        while let Some(command) = ports.fault_in.receive()? {
            self.pending_faults.push(command);
        }
        Ok(())
    }

    /// Judges a walk finding against ground truth with the foot where it truly was in the frame
    /// out (the one the finding was made on unless it comes late, even if the physics has gone
    /// on since), and publishes the verdict for the evaluators.
    fn judge(&mut self, ports: &Ports, finding: &WalkFinding, kind: Finding, leg: Leg) -> Result<()> {
        let foot = self.published_feet[leg.index()];
        let real = judge_finding(&self.world, kind, foot, self.config.body.foot_radius_m);
        let distance = finding_distance_m(&self.world, kind, foot);
        let sim_s = finding.stamp.sim_seconds();
        self.findings += 1;
        if real {
            info!(leg = %leg, sim_s, ?foot, distance_m = distance, "{kind}: truth agrees");
        } else {
            self.false_findings += 1;
            warn!(
                leg = %leg,
                sim_s,
                ?foot,
                distance_m = distance,
                "{kind}: false alarm, truth has no such ground under the foot"
            );
        }
        ports.verdict_out.send(JudgedFinding {
            stamp: finding.stamp,
            kind: kind as u8,
            leg: leg as u8,
            false_alarm: (!real) as u8,
            foot_world: foot,
            distance_m: distance.unwrap_or(NO_SUCH_PLACE_M),
            ..Default::default()
        })?;
        Ok(())
    }

    /// True if every live process of `who` has answered the frame out.
    fn answered(&self, who: Awaited) -> bool {
        let seq = self.seq;
        let legs = who != Awaited::Main && self.legs.iter().any(|p| p.lags(seq));
        let main = who != Awaited::Legs && self.main.lags(seq);
        !legs && !main
    }

    /// Declares silent every peer of `who` that has not answered the frame out.
    fn silence_laggards(&mut self, who: Awaited, why: &str) {
        let seq = self.seq;
        if who != Awaited::Main {
            for (i, p) in self.legs.iter_mut().enumerate() {
                if p.lags(seq) {
                    p.silent = true;
                    warn!(leg = %Leg::ALL[i], frame = seq, "leg-proc silent ({why}): its motors lose drive");
                }
            }
        }
        if who != Awaited::Legs && self.main.lags(seq) {
            self.main.silent = true;
            warn!(frame = seq, "main-proc silent ({why})");
        }
    }

    /// Takes the answers to the frame out in as they arrive (so each latency is stamped on
    /// arrival) until every live process of `who` has answered, `until`, or a stop; true if
    /// they all answered.
    fn await_answers(&mut self, ports: &Ports, waker: &Waker, bus: &Bus, who: Awaited, until: Instant) -> Result<bool> {
        self.drain(ports)?;
        let mut resend_at = Instant::now() + RESEND_PERIOD;
        while !self.answered(who) {
            let now = Instant::now();
            let left = until.saturating_duration_since(now);
            if left.is_zero() || bus.stop_requested() {
                return Ok(self.answered(who));
            }
            if now >= resend_at {
                self.resend(ports)?;
                resend_at = now + RESEND_PERIOD;
            }
            // A signal that is not a stop request interrupts the wait, not the frame.
            waker.wait(left.min(resend_at.saturating_duration_since(now)));
            self.drain(ports)?;
        }
        Ok(true)
    }

    /// The frame's physics steps together, driven by the answers to the last frame (paced as in
    /// lockstep, so a paced run whose answers all come in time steps as a lockstep one).
    fn step_frame(&mut self, steps: u32) {
        let drives = self.drives();
        if let Some(recorder) = &mut self.recorder {
            recorder.record(&drives);
        }
        for _ in 0..steps {
            self.hexapod.step(&drives);
            self.sensors.sense_analog(&self.hexapod);
            self.step += 1;
        }
    }

    fn drives(&self) -> [[JointDrive; 3]; LEG_COUNT] {
        let (now_s, silent_after_s) = (self.now_s(), self.config.timing.paced_silent_after_s);
        std::array::from_fn(|i| {
            let duty = self.legs[i].driven(now_s, silent_after_s).then_some(self.duty[i]);
            std::array::from_fn(|j| self.actuator_faults.drive(i, j, duty.map(|d| d[j])))
        })
    }
}

fn run(args: &Args, world: World, config: StackConfig, schedule: FaultSchedule) -> Result<()> {
    let bus = args.common.open_bus(Wake::BodySim)?;
    let ports = Ports {
        sensor_out: Leg::ALL
            .iter()
            .map(|l| bus.outbox(Topic::Sensor(*l)))
            .collect::<Result<_, _>>()?,
        body_out: bus.outbox(Topic::Body)?,
        truth_out: bus.outbox(Topic::Truth)?,
        servo_in: bus.inbox(Topic::Servo)?,
        gait_in: bus.inbox(Topic::Gait)?,
        finding_in: bus.inbox(Topic::Finding)?,
        verdict_out: bus.outbox(Topic::FindingVerdict)?,
        fault_in: bus.inbox(Topic::Fault)?,
        applied_out: bus.outbox(Topic::AppliedFault)?,
    };
    let waker = bus
        .waker(Wake::BodySim)?
        .looking_first(config.timing.look_first(args.common.lockstep));
    let lockstep = args.common.lockstep;
    info!(world = %world.name, lockstep, seed = args.seed, transport = %bus.transport(), "body-sim up");

    let started = args.legs.clone().unwrap_or_else(|| Leg::ALL.to_vec());
    let mut legs = [Peer::new(); LEG_COUNT];
    for (i, p) in legs.iter_mut().enumerate() {
        if !started.contains(&Leg::ALL[i]) {
            p.silent = true;
            info!(leg = %Leg::ALL[i], "leg-proc not started: its leg is limp until it answers");
        }
    }
    let expected_samples = LatencyLog::expected_samples(args.duration, config.rates.sensor_hz, started.len());
    let recorder = args.record_drives.clone().map(|path| DriveRecorder::new(path, &world));
    let mut body = Body {
        schedule: schedule.events,
        scheduled_applied: 0,
        pending_faults: Vec::new(),
        actuator_faults: ActuatorFaults::default(),
        recorder,
        published_feet: [[0.0; 3]; LEG_COUNT],
        hexapod: Hexapod::new(&world, &config),
        sensors: SensorPipeline::new(&config.sensors, &config.rates, args.seed),
        truth: TruthTracker::default(),
        world,
        seq: 1,
        step: 0,
        finished: false,
        legs,
        duty: [[0.0; 3]; LEG_COUNT],
        main: Peer::new(),
        rejected: RejectLog::default(),
        servo_latency: LatencyLog::new(args.latency_log.clone(), expected_samples),
        last_frames: None,
        findings: 0,
        false_findings: 0,
        config,
    };
    let result = simulate(args, &bus, &ports, &waker, &mut body);
    // Whatever ended the run, what was measured is kept.
    if let Err(e) = body.servo_latency.write() {
        warn!("{e}");
    }
    if let Some(recorder) = body.recorder.take()
        && let Err(e) = recorder.finish(body.hexapod.body_pose().0)
    {
        warn!("{e}");
    }
    result
}

/// The event loop, from start-up until a stop is requested.
fn simulate(args: &Args, bus: &Bus, ports: &Ports, waker: &Waker, body: &mut Body) -> Result<()> {
    let lockstep = args.common.lockstep;
    let steps_per_frame = body.config.rates.steps_per_frame();
    let frame_dt = Duration::from_secs_f64(body.config.rates.frame_dt());
    let answer_timeout = Duration::from_millis(body.config.timing.lockstep_answer_timeout_ms);
    let idle = Duration::from_millis(body.config.timing.idle_wake_ms);

    // Start-up: hold the physics until every process has answered the first frame.
    let startup = Instant::now();
    body.publish(ports)?;
    let all_in = body.await_answers(ports, waker, bus, Awaited::Everyone, startup + STARTUP_TIMEOUT)?;
    if !all_in && !bus.stop_requested() {
        body.silence_laggards(Awaited::Everyone, "no answer at start-up");
    }
    info!(
        after_ms = startup.elapsed().as_millis() as u64,
        "every process answered; the clock starts"
    );

    // Paced: when the frame now out was due (its answers drive the next frame's steps).
    let mut frame_due = Instant::now();
    let physics_margin = Duration::from_secs_f64(body.config.timing.paced_physics_margin_ms * 1e-3);
    let mut late_frames = 0u64;
    while !bus.stop_requested() {
        if body.finished {
            // Hold the physics; keep the final truth visible (faults still come and go).
            waker.wait(idle);
            body.drain(ports)?;
            body.apply_faults_due(ports)?;
            ports.truth_out.publish(body.ground_truth())?;
            continue;
        }
        // Lockstep: the frame's physics needs only the servo commands, so it runs while
        // main-proc computes its gait command, which must be in before the next frame goes out
        // (the leg-procs act on it with that frame). Laggards are silent after the timeout.
        // Paced: everyone's answers are taken in until all are in or the next frame's physics
        // must start to be ready when that frame is due.
        if lockstep {
            let until = Instant::now() + answer_timeout;
            let legs_in = body.await_answers(ports, waker, bus, Awaited::Legs, until)?;
            if bus.stop_requested() {
                break;
            }
            if !legs_in {
                body.silence_laggards(Awaited::Legs, "no answer within the lockstep timeout");
            }
            body.step_frame(steps_per_frame);
            let main_in = body.await_answers(ports, waker, bus, Awaited::Main, until)?;
            if bus.stop_requested() {
                break;
            }
            if !main_in {
                body.silence_laggards(Awaited::Main, "no answer within the lockstep timeout");
            }
        } else {
            let until = frame_due + frame_dt.saturating_sub(physics_margin);
            let all_in = body.await_answers(ports, waker, bus, Awaited::Everyone, until)?;
            if bus.stop_requested() {
                break;
            }
            if !all_in {
                late_frames += 1;
            }
            let now_s = body.now_s();
            let silent_after = body.config.timing.paced_silent_after_s;
            for (i, p) in body.legs.iter_mut().enumerate() {
                if !p.silent && now_s - p.answered_s > silent_after {
                    p.silent = true;
                    warn!(leg = %Leg::ALL[i], "leg-proc silent (no servo command): its motors lose drive");
                }
            }
            body.step_frame(steps_per_frame);
        }
        body.seq += 1;
        if let Some(d) = args.duration
            && body.now_s() >= d - 1e-9
        {
            body.finished = true;
            info!(sim_s = body.now_s(), "duration reached: the physics holds");
        }
        if !lockstep {
            // Paced: the new frame goes out when it is due; a late answer to the last one is
            // still taken in meanwhile (it drives the next steps).
            frame_due += frame_dt;
            let now = Instant::now();
            if now > frame_due + MAX_PACED_LAG {
                frame_due = now;
            }
            loop {
                body.drain(ports)?;
                let left = frame_due.saturating_duration_since(Instant::now());
                if left.is_zero() || waker.wait(left) == Woken::Interrupted {
                    break;
                }
            }
        }
        body.publish(ports).context("publishing a frame")?;
    }
    info!(
        sim_s = body.now_s(),
        frames = body.seq,
        late_frames,
        rejected = body.rejected.count(),
        findings = body.findings,
        false_findings = body.false_findings,
        servo_latency_samples = body.servo_latency.samples().len(),
        "stop requested; body-sim exits"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leg_proc_silent_in_lockstep_drives_its_leg_until_the_silence_threshold_as_paced() {
        let silent_after_s = 0.05;
        let mut p = Peer::new();
        p.answered(100, 1.0);
        // It missed the wall-clock wait for the next frame: not waited for any more.
        p.silent = true;
        assert!(!p.lags(101));
        assert!(
            p.driven(1.005, silent_after_s),
            "its last command still drives the motors"
        );
        assert!(p.driven(1.05, silent_after_s));
        assert!(!p.driven(1.055, silent_after_s), "limp once the threshold has passed");
        assert!(p.answered(112, 1.06), "answering again revives it");
        assert!(p.driven(1.2, silent_after_s));
        // One that never answered (not started) is limp from the start.
        let mut never = Peer::new();
        never.silent = true;
        assert!(!never.driven(0.0, silent_after_s));
    }
}
