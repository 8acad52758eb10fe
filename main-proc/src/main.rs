//! `main-proc`: the main processor. One event loop: for each body frame, gather the six leg
//! statuses of that frame (waiting a bounded time for late ones), run the walking behaviour, and
//! publish the gait command every leg-proc follows.
//!
//! With `--latency-log FILE`, the upward path of every leg status (its receipt here minus the
//! CLOCK_MONOTONIC stamp of the sensor frame it was computed from) is written to FILE at exit.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Parser;
use ipc_types::bus::Wake;
use ipc_types::latency::LatencyLog;
use ipc_types::msg::{BodyFrame, GaitCommand, InjuryMessage, LegStatus, Stamp};
use ipc_types::process::{CommonArgs, RejectLog, bad_input, exit_status, init_tracing};
use ipc_types::{LEG_COUNT, Leg, Topic, monotonic_ns};
use main_proc::walking::{LegObservation, Walker};
use robot_model::StackConfig;
use robot_model::calibration::InclinometerCalibration;
use robot_model::kinematics::{LegKinematics, level_height};
use tracing::{info, warn};

/// The main processor: gait, step-cycle coordination, holes and cliffs.
#[derive(Debug, Parser)]
#[command(name = "main-proc", version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The leg-procs that are started, comma-separated (default: all six); the others are taken
    /// as silent from the start, so the first frame does not wait for them.
    #[arg(long, value_delimiter = ',')]
    legs: Option<Vec<Leg>>,
    /// Write the upward-path latency of every leg status to this CSV file at exit.
    #[arg(long)]
    latency_log: Option<std::path::PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing();
    let span = tracing::info_span!("main-proc", ns = %args.common.namespace);
    let _guard = span.enter();
    let config = match StackConfig::load_or_default(args.common.config.as_deref()) {
        Ok(c) => c,
        Err(e) => return bad_input("main-proc", &e),
    };
    let started = args.legs.clone().unwrap_or_else(|| Leg::ALL.to_vec());
    let expected = LatencyLog::expected_samples(None, config.rates.sensor_hz, started.len());
    let mut upward = LatencyLog::new(args.latency_log.clone(), expected);
    let result = run(&args, config, &started, &mut upward);
    // Whatever ended the run, what was measured is kept.
    if let Err(e) = upward.write() {
        warn!("{e}");
    }
    exit_status(result)
}

fn run(args: &Args, config: StackConfig, started: &[Leg], upward: &mut LatencyLog) -> Result<()> {
    let bus = args.common.open_bus(Wake::MainProc)?;
    let body_in = bus.inbox::<BodyFrame>(Topic::Body)?;
    let status_in = bus.inbox::<LegStatus>(Topic::LegStatus)?;
    let injury_in = bus.inbox::<InjuryMessage>(Topic::Injury)?;
    let gait_out = bus.outbox::<GaitCommand>(Topic::Gait)?;
    let waker = bus.waker(Wake::MainProc)?;
    let idle = Duration::from_millis(config.timing.idle_wake_ms);
    let status_timeout = Duration::from_millis(if args.common.lockstep {
        config.timing.lockstep_status_timeout_ms
    } else {
        config.timing.paced_status_timeout_ms
    });
    let neutral_x: [f32; LEG_COUNT] =
        std::array::from_fn(|i| LegKinematics::new(Leg::ALL[i], &config.body).neutral_foot(&config.gait)[0]);
    let inclinometer = InclinometerCalibration::new(&config.sensors);
    info!(transport = %bus.transport(), "main processor up");

    let mut walker = Walker::new(config.gait.clone(), [true; LEG_COUNT]);
    let mut status: [Option<LegStatus>; LEG_COUNT] = [None; LEG_COUNT];
    let mut alive: [bool; LEG_COUNT] = std::array::from_fn(|i| started.contains(&Leg::ALL[i]));
    let mut pending: Option<(BodyFrame, Instant)> = None;
    let mut rejected = RejectLog::default();

    while !bus.stop_requested() {
        let wait = match &pending {
            Some((_, since)) => status_timeout.saturating_sub(since.elapsed()).min(idle),
            None => idle,
        };
        waker.wait(wait);
        while let Some(s) = status_in.receive()? {
            match s.validate() {
                Ok(leg) => {
                    upward.record_now(s.stamp.sim_time_ns, leg as u8, s.frame_mono_ns);
                    let slot = &mut status[leg.index()];
                    if slot.is_none_or(|old| s.stamp.seq >= old.stamp.seq) {
                        *slot = Some(s);
                    }
                }
                Err(e) => rejected.reject(&e),
            }
        }
        while let Some(m) = injury_in.receive()? {
            if let Err(e) = m.validate() {
                rejected.reject(&e);
            }
        }
        if let Some(b) = body_in.latest()? {
            pending = Some((b, Instant::now()));
        }
        let Some((frame, since)) = pending else { continue };
        let seq = frame.stamp.seq;
        let has = |i: usize| status[i].is_some_and(|s| s.stamp.seq >= seq);
        let ready = (0..LEG_COUNT).all(|i| !alive[i] || has(i));
        if !ready && since.elapsed() < status_timeout {
            continue;
        }
        for (i, a) in alive.iter_mut().enumerate() {
            let now_alive = has(i);
            if *a && !now_alive {
                warn!(leg = %Leg::ALL[i], frame = seq, "no leg status: the leg-proc is silent");
            } else if !*a && now_alive {
                info!(leg = %Leg::ALL[i], "leg status again: the leg-proc is back");
            }
            *a = now_alive;
        }
        let (roll, pitch) = inclinometer.to_degrees(frame.roll_counts, frame.pitch_counts);
        let observations: [LegObservation; LEG_COUNT] = std::array::from_fn(|i| match &status[i] {
            Some(s) if alive[i] => LegObservation {
                alive: true,
                ground_contact: s.ground_contact != 0,
                step_in_hole: s.step_in_hole != 0,
                foot_dx: s.foot_position[0] - neutral_x[i],
                foot_z_level: level_height(s.foot_position, roll.to_radians(), pitch.to_radians()),
                foot: s.foot_position,
            },
            _ => LegObservation::default(),
        });
        let legs = walker.tick(frame.stamp.sim_seconds(), &observations);
        gait_out.send(GaitCommand {
            stamp: Stamp {
                seq,
                sim_time_ns: frame.stamp.sim_time_ns,
                mono_ns: monotonic_ns(),
            },
            legs,
            step_cycles: walker.step_cycles,
            pauses: walker.pauses,
            hole_replacements: walker.hole_replacements,
            walk_state: walker.state() as u8,
            ..Default::default()
        })?;
        pending = None;
    }
    info!(
        step_cycles = walker.step_cycles,
        pauses = walker.pauses,
        rejected = rejected.count(),
        upward_latency_samples = upward.samples().len(),
        "stop requested; main processor exits"
    );
    Ok(())
}
