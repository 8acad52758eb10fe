//! The whole control loop in one process, without IPC: body-sim's physics and sensors, six leg
//! controllers and the walking behaviour, stepped exactly as the processes step them (1 kHz
//! physics, 200 Hz frames, the legs answering frame N with the gait command main-proc computed
//! from frame N-1). The closed-loop tests and the `walk_sweep` example use it; the system tests in
//! `tests/` guard the IPC.

use crate::fall_witness::{AtDrop, DropEvent, FallWitness};
use body_sim::faults::{self, ActuatorFaults};
use body_sim::hexapod::Hexapod;
use body_sim::motor::JointDrive;
use body_sim::sensors::SensorPipeline;
use body_sim::truth::{TruthTracker, judge_finding};
use ipc_types::msg::Stamp;
use ipc_types::{Finding, LEG_COUNT, Leg};
use leg_proc::controller::{LegController, LegOutput};
use main_proc::lesion::{LesionEvent, Lesions};
use main_proc::observer::{LegReport, Observer, believed_load};
use main_proc::odometry::LegOdometry;
use main_proc::walking::{LegObservation, Walker};
use robot_model::schedule::{FaultSchedule, ProcessAction, ScheduledFault, ScheduledSignal};
use robot_model::{StackConfig, World};

pub mod fall_witness;

/// A finding of the walking behaviour, with the true foot position when it was made and the
/// verdict body-sim would give it (`body_sim::truth::judge_finding`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FindingAt {
    pub sim_s: f64,
    pub finding: Finding,
    pub leg: Leg,
    pub foot_world: [f32; 3],
    /// Ground truth disagrees with it.
    pub false_alarm: bool,
}

/// How a closed-loop walk went.
pub struct Outcome {
    pub truth: TruthTracker,
    /// The six leg controllers as the walk left them (their networks' pains and tallies).
    pub legs: Vec<LegController>,
    pub walker: Walker,
    pub findings: Vec<FindingAt>,
    /// Final body position (m) and yaw (degrees).
    pub body_position: [f32; 3],
    pub yaw_deg: f32,
    /// Ground-contact decisions made (a foot went from no contact to contact) and how many of
    /// them had the true foot, on open ground, more than `CONTACT_TRUTH_M` above it.
    pub touch_downs: u32,
    pub early_touch_downs: u32,
    /// Every lesion, retry and reintegration, with its simulation time.
    pub lesion_events: Vec<(f64, Leg, LesionEvent)>,
    /// The heading (degrees) leg odometry would have found from the true foot places in the body
    /// frame (what perfect joint sensors would give), over the same supporting feet as the
    /// walker's. Against the walker's odometry it measures what the sensors' errors hide; against
    /// the true yaw, what the feet slipping on the ground does.
    pub true_joint_odometry_deg: f64,
    /// Every time the foot of a limp leg (its leg-proc killed or stopped) went into a hole or
    /// over the cliff, from ground truth: nothing holds such a leg up, and the walk drags its
    /// foot along the ground.
    pub limp_feet_in_drops: Vec<AtDrop>,
}

impl Outcome {
    /// The findings ground truth disagrees with.
    pub fn false_findings(&self) -> impl Iterator<Item = &FindingAt> {
        self.findings.iter().filter(|f| f.false_alarm)
    }
}

/// A contact decision with the foot this far above its support (truth) was made too early (m).
pub const CONTACT_TRUTH_M: f32 = 0.005;

/// One leg's frame of a closed-loop walk, with the truth to judge it by.
pub struct LegFrame<'a> {
    /// Simulation time of the frame (s).
    pub sim_s: f64,
    pub leg: Leg,
    /// The counts the leg controller read.
    pub counts: &'a [u8; ipc_types::CHANNELS_PER_LEG],
    /// What the leg controller made of them.
    pub out: &'a LegOutput,
    /// True physical value of each channel (`Hexapod::channel_values`).
    pub true_values: [f32; ipc_types::CHANNELS_PER_LEG],
    /// The true foot touches the ground.
    pub true_contact: bool,
    /// The true foot's centre in the world (m).
    pub true_foot_m: [f32; 3],
    /// The true foot's height above the ground under it (m; `None` over a hole).
    pub true_clearance_m: Option<f32>,
    /// Which channels of this leg have an injected fault.
    pub faulty: [bool; ipc_types::CHANNELS_PER_LEG],
    /// How far each channel reads off its nominal zero (counts; what recalibration should find).
    pub true_offset_counts: [f32; ipc_types::CHANNELS_PER_LEG],
    /// The walker's step-cycle clock (step cycles walked, with the fraction of the current one).
    pub cycle_clock: f64,
    /// The walker's pauses so far.
    pub pauses: u64,
    /// The body's true forward position (m) and the walk's state.
    pub body_x_m: f32,
    /// The body's true roll and pitch (degrees).
    pub body_roll_pitch_deg: [f32; 2],
    pub walk_state: ipc_types::WalkState,
    /// The legs the gait walks on.
    pub usable: [bool; LEG_COUNT],
}

/// Walks `world` for `seconds` with sensor seed `seed`.
pub fn walk(world: &World, config: &StackConfig, seconds: f64, seed: u64) -> Outcome {
    walk_with(world, config, seconds, seed, &[], &mut |_| {})
}

/// Walks as [`walk`] does, injecting and clearing the faults of `faults` (in time order) at the
/// first frame at or after their times, as body-sim does, and showing every leg's every frame to
/// `on_frame`.
pub fn walk_with(
    world: &World,
    config: &StackConfig,
    seconds: f64,
    seed: u64,
    faults: &[ScheduledFault],
    on_frame: &mut dyn FnMut(&LegFrame),
) -> Outcome {
    let schedule = FaultSchedule {
        events: faults.to_vec(),
        process_events: Vec::new(),
    };
    walk_schedule(world, config, seconds, seed, &schedule, on_frame)
}

/// A leg-proc of the closed loop, as the timeline's process events leave it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LegProc {
    Running,
    /// `stop`: it misses its frames until `cont`.
    Stopped,
    /// `kill`: gone until `restart`.
    Killed,
}

/// Which leg a timeline's process event is for: the closed loop runs the leg-procs only (main-proc
/// and body-sim are the loop itself).
pub fn leg_of_process_event(event: &ScheduledSignal) -> Result<Leg, String> {
    event
        .process
        .strip_prefix("leg-")
        .and_then(|l| l.parse().ok())
        .ok_or_else(|| {
            format!(
                "line {}: the closed loop plays process events of leg-procs only, not of {}",
                event.line, event.process
            )
        })
}

/// Walks as [`walk_with`] does, playing a whole timeline (DESIGN §9.2): its faults as body-sim
/// does, and its leg-proc events as the launcher would, at the first frame at or after their
/// times. A killed or stopped leg-proc runs no more (its joints unpowered, its leg status and
/// injury messages silent, so main-proc's lesion mechanism finds it); `cont` runs a stopped one on
/// with the state it had, `restart` starts a fresh one. Panics on an event for main-proc or
/// body-sim ([`leg_of_process_event`] says so first).
pub fn walk_schedule(
    world: &World,
    config: &StackConfig,
    seconds: f64,
    seed: u64,
    schedule: &FaultSchedule,
    on_frame: &mut dyn FnMut(&LegFrame),
) -> Outcome {
    let faults = &schedule.events;
    let signals: Vec<(Leg, ProcessAction, f64)> = schedule
        .process_events
        .iter()
        .map(|e| {
            (
                leg_of_process_event(e).unwrap_or_else(|m| panic!("{m}")),
                e.action,
                e.at_s,
            )
        })
        .collect();
    let mut next_signal = 0;
    let mut leg_procs = [LegProc::Running; LEG_COUNT];
    let mut body = Hexapod::new(world, config);
    let mut sensors = SensorPipeline::new(&config.sensors, &config.rates, seed);
    let mut legs: Vec<LegController> = Leg::ALL.iter().map(|l| LegController::new(*l, config)).collect();
    let mut walker = Walker::new(config.gait.clone(), &config.body);
    let mut lesions = Lesions::new(&config.lesion, config.rates.injury_period_s, [true; LEG_COUNT]);
    let mut lesion_events = Vec::new();
    let mut next_injury_s = [0.0f64; LEG_COUNT];
    let mut observer = Observer::new(config);
    let mut truth = TruthTracker::default();
    let mut findings = Vec::new();
    let steps_per_frame = config.rates.steps_per_frame();
    let frame_dt = config.rates.frame_dt();
    let mut drives = [[JointDrive::Unpowered; 3]; LEG_COUNT];
    let mut obs = [LegObservation::default(); LEG_COUNT];
    let mut contact = [false; LEG_COUNT];
    let (mut touch_downs, mut early_touch_downs) = (0, 0);
    let frames = (seconds / frame_dt) as u64;
    let mut commands = walker.tick(0.0, &obs);
    let mut true_joint_odometry = LegOdometry::default();
    let mut actuator_faults = ActuatorFaults::default();
    let mut next_fault = 0;
    let mut limp_feet = FallWitness::new(world, config.body.foot_radius_m);
    for frame in 0..frames {
        // The time as a frame's stamp carries it (whole nanoseconds of the physics steps).
        let step = frame * steps_per_frame as u64;
        let t = Stamp {
            sim_time_ns: (step as f64 * config.rates.physics_dt() * 1e9).round() as u64,
            ..Default::default()
        }
        .sim_seconds();
        while let Some(event) = faults.get(next_fault)
            && event.at_s <= t + 1e-9
        {
            faults::carry_out(&mut sensors.faults, &mut actuator_faults, &event.request)
                .unwrap_or_else(|e| panic!("fault at {} s: {e}", event.at_s));
            next_fault += 1;
        }
        while let Some(&(leg, action, at_s)) = signals.get(next_signal)
            && at_s <= t + 1e-9
        {
            let i = leg.index();
            leg_procs[i] = match (action, leg_procs[i]) {
                (ProcessAction::Kill, _) => LegProc::Killed,
                (ProcessAction::Stop, LegProc::Running) => LegProc::Stopped,
                (ProcessAction::Cont, LegProc::Stopped) => LegProc::Running,
                (ProcessAction::Restart, _) => {
                    legs[i] = LegController::new(leg, config);
                    LegProc::Running
                }
                (_, state) => state,
            };
            next_signal += 1;
        }
        // As body-sim reads them.
        let frame = sensors.read_frame(&body, config.sensors.ankle_stiffness_n_m);
        let counts = frame.legs;
        observer.body_frame(frame.roll_counts, frame.pitch_counts, frame.rate_counts, t);
        for (i, leg) in Leg::ALL.iter().enumerate() {
            if leg_procs[i] != LegProc::Running {
                // Silent, and its leg limp.
                drives[i] = std::array::from_fn(|j| actuator_faults.drive(i, j, None));
                contact[i] = false;
                obs[i] = observer.observe(i, None);
                limp_feet.observe(t, *leg, body.foot_world(*leg), body.foot_contact(*leg));
                continue;
            }
            let out = legs[i].step(&counts[i], t, &commands[i]);
            drives[i] = std::array::from_fn(|j| actuator_faults.drive(i, j, Some(out.duty[j])));
            let foot = body.foot_world(*leg);
            let radius = config.body.foot_radius_m;
            on_frame(&LegFrame {
                sim_s: t,
                leg: *leg,
                counts: &counts[i],
                out: &out,
                true_values: body.channel_values(*leg, config.sensors.ankle_stiffness_n_m),
                true_contact: body.foot_contact(*leg),
                true_clearance_m: (!world.is_hole(foot[0], foot[1])).then(|| foot[2] - radius),
                true_foot_m: foot,
                faulty: std::array::from_fn(|c| sensors.faults.get(*leg, ipc_types::Channel::ALL[c]).is_some()),
                true_offset_counts: std::array::from_fn(|c| sensors.true_offset_counts(i, ipc_types::Channel::ALL[c])),
                cycle_clock: walker.cycle_clock(),
                pauses: walker.pauses,
                body_x_m: body.body_pose().0[0],
                body_roll_pitch_deg: {
                    let [roll, pitch, _] = body.body_roll_pitch_yaw();
                    [roll.to_degrees(), pitch.to_degrees()]
                },
                walk_state: walker.state(),
                usable: walker.gait().usable,
            });
            if out.ground_contact && !contact[i] {
                touch_downs += 1;
                // Judged on open ground only (over a hole the foot may rest on its rim).
                let foot = body.foot_world(*leg);
                if !world.is_hole(foot[0], foot[1]) && foot[2] - config.body.foot_radius_m > CONTACT_TRUTH_M {
                    early_touch_downs += 1;
                }
            }
            contact[i] = out.ground_contact;
            // The potentiometer injury message, every injury period, as leg-proc sends it.
            if t >= next_injury_s[i] {
                next_injury_s[i] = t + config.rates.injury_period_s;
                let events = lesions.message(i, t, out.potentiometer_broken());
                lesion_events.extend(events.into_iter().map(|(l, e)| (t, Leg::ALL[l], e)));
            }
            obs[i] = observer.observe(
                i,
                (!lesions.leg(i).reported_broken()).then_some(LegReport {
                    ground_contact: out.ground_contact,
                    step_in_hole: out.step_in_hole,
                    foot: out.sensed.foot,
                    contact_sensors: out.contact.sensors_used,
                    shoulder_duty: out.duty[ipc_types::Joint::Shoulder.index()],
                    load_n: believed_load(out.broken_channels, out.sensed.gauge[1]),
                }),
            );
        }
        // The feet the walker's odometry uses: in stance and with ground contact.
        let supporting: [Option<[f32; 3]>; LEG_COUNT] = std::array::from_fn(|i| {
            let stance = commands[i].phase == ipc_types::StepPhase::Stance as u8;
            (stance && obs[i].ground_contact).then(|| body.foot_in_body_frame(Leg::ALL[i]))
        });
        true_joint_odometry.update(&supporting, None);
        lesion_events.extend(lesions.frame(t).into_iter().map(|(l, e)| (t, Leg::ALL[l], e)));
        walker.set_legs_in_use(lesions.walkable());
        walker.set_limp_legs(std::array::from_fn(|i| leg_procs[i] != LegProc::Running));
        walker.set_turn(observer.take_turn());
        commands = walker.tick(t, &obs);
        for &(finding, leg) in walker.findings() {
            let foot_world = body.foot_world(leg);
            findings.push(FindingAt {
                sim_s: t,
                finding,
                leg,
                foot_world,
                false_alarm: !judge_finding(world, finding, foot_world, config.body.foot_radius_m),
            });
        }
        for _ in 0..steps_per_frame {
            body.step(&drives);
            sensors.sense_analog(&body);
        }
        let ([x, _, _], _) = body.body_pose();
        let [roll, pitch, _] = body.body_roll_pitch_yaw();
        let feet = std::array::from_fn(|i| body.foot_world(Leg::ALL[i]));
        truth.observe(
            world,
            t,
            x,
            roll.to_degrees(),
            pitch.to_degrees(),
            body.body_touches_ground(),
            &feet,
        );
    }
    let (body_position, _) = body.body_pose();
    Outcome {
        truth,
        legs,
        walker,
        findings,
        body_position,
        yaw_deg: body.body_roll_pitch_yaw()[2].to_degrees(),
        touch_downs,
        early_touch_downs,
        lesion_events,
        true_joint_odometry_deg: true_joint_odometry.pose().heading.to_degrees(),
        limp_feet_in_drops: limp_feet
            .events()
            .iter()
            .filter(|e| e.event == DropEvent::Into)
            .copied()
            .collect(),
    }
}

/// Runs `runs` two at a time (the machine's two cores), each on its own thread.
pub fn in_parallel<T: Send, R: Send>(runs: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let f = &f;
    let mut results = Vec::new();
    let mut runs = runs.into_iter();
    loop {
        let batch: Vec<T> = runs.by_ref().take(2).collect();
        if batch.is_empty() {
            return results;
        }
        results.extend(std::thread::scope(|scope| {
            let handles: Vec<_> = batch.into_iter().map(|r| scope.spawn(move || f(r))).collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect::<Vec<_>>()
        }));
    }
}

/// A sensor fault on `channel` of `leg` (`None`: its clear) at `at_s`, as a timeline holds it.
pub fn sensor_fault_at(
    at_s: f64,
    leg: Leg,
    channel: ipc_types::Channel,
    fault: Option<(ipc_types::FaultMode, Option<f32>)>,
) -> ScheduledFault {
    fault_at(at_s, leg, ipc_types::msg::FaultTarget::Channel(channel), fault)
}

/// A fault on `target` (a channel or a joint) of `leg` (`None`: its clear) at `at_s`, as a
/// timeline holds it.
pub fn fault_at(
    at_s: f64,
    leg: Leg,
    target: ipc_types::msg::FaultTarget,
    fault: Option<(ipc_types::FaultMode, Option<f32>)>,
) -> ScheduledFault {
    use ipc_types::msg::{FaultAction, FaultRequest};
    let action = match fault {
        Some((mode, value)) => FaultAction::Inject { mode, value },
        None => FaultAction::Clear,
    };
    ScheduledFault {
        at_s,
        request: FaultRequest::new(leg, target, action).unwrap_or_else(|e| panic!("a fault on {leg} {target}: {e}")),
        line: 0,
    }
}

/// A process event `action` of `leg`'s leg-proc at `at_s`, as a timeline holds it (the inverse
/// of [`leg_of_process_event`]).
pub fn leg_proc_event_at(at_s: f64, leg: Leg, action: ProcessAction) -> ScheduledSignal {
    ScheduledSignal {
        at_s,
        action,
        process: format!("leg-{leg}"),
        line: 0,
    }
}

/// A row of the paper's Fig 8 for L1: which of its ground-contact sensors work.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fig8Sensors {
    /// Potentiometer + force + ankle + velocity.
    All,
    /// Potentiometer + force + velocity (the ankle disconnected).
    NoAnkle,
    /// Potentiometer + ankle + velocity (the force strain gauge disconnected).
    NoForce,
    /// Potentiometer + velocity (force and ankle disconnected).
    PositionOnly,
}

impl Fig8Sensors {
    pub const ROWS: [Fig8Sensors; 4] = [
        Fig8Sensors::All,
        Fig8Sensors::NoAnkle,
        Fig8Sensors::NoForce,
        Fig8Sensors::PositionOnly,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Fig8Sensors::All => "potentiometer + force + ankle + velocity",
            Fig8Sensors::NoAnkle => "potentiometer + force + velocity",
            Fig8Sensors::NoForce => "potentiometer + ankle + velocity",
            Fig8Sensors::PositionOnly => "potentiometer + velocity",
        }
    }

    /// The paper's pauses in 200 trials for this row.
    pub fn paper_pauses(self) -> u32 {
        match self {
            Fig8Sensors::All => 3,
            Fig8Sensors::NoAnkle => 8,
            Fig8Sensors::NoForce => 9,
            Fig8Sensors::PositionOnly => 120,
        }
    }

    /// The channels disconnected for this row.
    pub fn disconnected(self) -> &'static [ipc_types::Channel] {
        use ipc_types::Channel::{Ankle, ShoulderForce};
        match self {
            Fig8Sensors::All => &[],
            Fig8Sensors::NoAnkle => &[Ankle],
            Fig8Sensors::NoForce => &[ShoulderForce],
            Fig8Sensors::PositionOnly => &[ShoulderForce, Ankle],
        }
    }
}

/// What L1's touch-downs came to in one row of Fig 8.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fig8Row {
    pub sensors: Fig8Sensors,
    /// L1's touch-downs counted (ground contact decided in a step-down).
    pub touch_downs: u32,
    /// Those with the true foot on open ground within `CONTACT_TRUTH_M` of it.
    pub successes: u32,
    /// The walk's pauses while they were counted (with every other leg's sensors working, a
    /// pause is L1's: the other legs walk without any, DESIGN §7).
    pub pauses: u64,
    /// How many sensors L1's ground-contact decision used at the last touch-down.
    pub sensors_used: u8,
    /// Walk findings truth disagrees with while they were counted.
    pub false_findings: usize,
}

/// Flat ground; L1's sensors of the row disconnected 0.5 s into the walk; L1's touch-downs counted
/// from 4 s on (once the network has declared them broken) until `touch_downs` of them.
pub fn fig8_row(config: &StackConfig, sensors: Fig8Sensors, touch_downs: u32, seed: u64) -> Fig8Row {
    let world = World::parse(include_str!("../../worlds/flat.toml"), "flat.toml").expect("the flat world");
    let count_from_s = 4.0;
    let faults: Vec<ScheduledFault> = sensors
        .disconnected()
        .iter()
        .map(|c| sensor_fault_at(0.5, Leg::L1, *c, Some((ipc_types::FaultMode::Disconnect, None))))
        .collect();
    let mut row = Fig8Row {
        sensors,
        touch_downs: 0,
        successes: 0,
        pauses: 0,
        sensors_used: 3,
        false_findings: 0,
    };
    let mut contact = false;
    let mut done_at_s = f64::INFINITY;
    let mut pauses_from = None;
    // A step cycle is about a second: room for every touch-down and for pauses.
    let seconds = count_from_s + 3.0 * touch_downs as f64 + 5.0;
    let outcome = walk_with(&world, config, seconds, seed, &faults, &mut |f| {
        if f.leg != Leg::L1 {
            return;
        }
        let touch_down = f.out.ground_contact && !contact;
        contact = f.out.ground_contact;
        if f.sim_s < count_from_s || row.touch_downs >= touch_downs {
            return;
        }
        let from = *pauses_from.get_or_insert(f.pauses);
        row.pauses = f.pauses - from;
        if touch_down && f.out.phase == ipc_types::StepPhase::StepDown {
            row.touch_downs += 1;
            row.sensors_used = f.out.contact.sensors_used;
            if f.true_clearance_m.is_some_and(|h| h <= CONTACT_TRUTH_M) {
                row.successes += 1;
            }
            if row.touch_downs == touch_downs {
                done_at_s = f.sim_s;
            }
        }
    });
    row.false_findings = outcome
        .findings
        .iter()
        .filter(|f| f.false_alarm && f.sim_s >= count_from_s && f.sim_s <= done_at_s)
        .count();
    row
}
