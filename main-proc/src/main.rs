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
use ipc_types::msg::{BodyFrame, GaitCommand, InjuryMessage, LegLesion, LegStatus, Stamp, WalkFinding};
use ipc_types::process::{CommonArgs, FrameSilence, RejectLog, bad_input, exit_status, init_tracing};
use ipc_types::{Joint, LEG_COUNT, Leg, Topic, monotonic_ns};
use main_proc::gait::leg_bits;
use main_proc::lesion::{LesionEvent, LesionState, Lesions};
use main_proc::liveness::{Change, Liveness};
use main_proc::observer::{LegReport, Observer, believed_load};
use main_proc::walking::{LegObservation, Walker};
use robot_model::StackConfig;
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
    let finding_out = bus.outbox::<WalkFinding>(Topic::Finding)?;
    let lesion_out = bus.outbox::<LegLesion>(Topic::LegLesion)?;
    let waker = bus
        .waker(Wake::MainProc)?
        .looking_first(config.timing.look_first(args.common.lockstep));
    let idle = Duration::from_millis(config.timing.idle_wake_ms);
    let status_timeout = Duration::from_millis(if args.common.lockstep {
        config.timing.lockstep_status_timeout_ms
    } else {
        config.timing.paced_status_timeout_ms
    });
    let mut observer = Observer::new(&config);
    info!(transport = %bus.transport(), "main processor up");

    let mut walker = Walker::new(config.gait.clone(), &config.body);
    let started_legs: [bool; LEG_COUNT] = std::array::from_fn(|i| started.contains(&Leg::ALL[i]));
    let mut lesions = Lesions::new(&config.lesion, config.rates.injury_period_s, started_legs);
    let mut status: [Option<LegStatus>; LEG_COUNT] = [None; LEG_COUNT];
    let mut liveness = Liveness::new(
        std::array::from_fn(|i| started.contains(&Leg::ALL[i])),
        config.timing.paced_silent_after_s,
    );
    let mut pending: Option<(BodyFrame, Instant)> = None;
    let mut rejected = RejectLog::default();
    let mut last_gait: Option<GaitCommand> = None;
    let mut frame_silence = FrameSilence::new(Duration::from_millis(config.timing.lockstep_answer_timeout_ms));
    // Simulation time of the last frame walked.
    let mut walked_s: Option<f64> = None;

    // Paced, woken ahead of each body frame (`timing.wake_ahead_us`).
    let mut frame_wake = config.timing.frame_wake(&config.rates, args.common.lockstep);

    while !bus.stop_requested() {
        match &pending {
            // The statuses of a frame come right after it.
            Some((_, since)) => waker.wait(status_timeout.saturating_sub(since.elapsed()).min(idle)),
            None => frame_wake.wait(&waker, idle),
        };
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
            match m.validate() {
                Ok(leg) => {
                    let broken = m.potentiometer_broken.map(|b| b != 0);
                    for (i, event) in lesions.message(leg.index(), m.stamp.sim_seconds(), broken) {
                        announce_lesion(&lesion_out, &lesions, i, event, m.stamp)?;
                    }
                }
                Err(e) => rejected.reject(&e),
            }
        }
        match body_in.latest()? {
            Some(b) => {
                frame_silence.frame();
                frame_wake.frame_seen(b.stamp.mono_ns);
                // A frame sent again while its answers are awaited keeps its statuses' deadline.
                if pending.is_none_or(|(p, _)| p.stamp.seq != b.stamp.seq) {
                    pending = Some((b, Instant::now()));
                }
            }
            None if pending.is_none() => frame_silence.none(),
            None => {}
        }
        let Some((frame, since)) = pending else { continue };
        let seq = frame.stamp.seq;
        let newest: [Option<(u64, f64)>; LEG_COUNT] = status.map(|s| s.map(|s| (s.stamp.seq, s.stamp.sim_seconds())));
        if !liveness.ready(&newest, seq) && since.elapsed() < status_timeout {
            continue;
        }
        for (i, change) in liveness
            .frame(&newest, seq, frame.stamp.sim_seconds())
            .into_iter()
            .enumerate()
        {
            match change {
                Some(Change::Silent) => {
                    warn!(leg = %Leg::ALL[i], frame = seq, "no recent leg status: the leg-proc is silent")
                }
                Some(Change::Back) => info!(leg = %Leg::ALL[i], "leg status again: the leg-proc is back"),
                None => {}
            }
        }
        // A body frame sent again (at start-up) is answered again with the same gait, not run
        // through the walk twice.
        if let Some(mut again) = last_gait.filter(|g: &GaitCommand| g.stamp.seq == seq) {
            again.stamp.mono_ns = monotonic_ns();
            gait_out.send(again)?;
            pending = None;
            continue;
        }
        for (i, event) in lesions.frame(frame.stamp.sim_seconds()) {
            announce_lesion(&lesion_out, &lesions, i, event, frame.stamp)?;
        }
        let now_s = frame.stamp.sim_seconds();
        if let Some(gap_s) = walked_s.map(|t| now_s - t)
            && gap_s > config.timing.main_silent_after_s
        {
            // The leg-procs held their feet down meanwhile: the walk's clock, support plane and
            // re-placements are out of date. It starts again from a stand, as a restarted
            // main-proc's does, and keeps its counts.
            warn!(
                sim_s = now_s,
                gap_s,
                "main-proc did not run for a while (stopped, or starved of CPU): the walk starts again from a stand"
            );
            walker = Walker::new(config.gait.clone(), &config.body).with_counts_of(&walker);
        }
        walked_s = Some(now_s);
        walker.set_legs_in_use(lesions.walkable());
        walker.set_limp_legs(std::array::from_fn(|i| !liveness.alive(i)));
        observer.body_frame(frame.roll_counts, frame.pitch_counts, frame.rate_counts, now_s);
        walker.set_turn(observer.take_turn());
        let observations: [LegObservation; LEG_COUNT] = std::array::from_fn(|i| {
            // A leg whose potentiometer is broken cannot tell ground from hole: its outputs are
            // masked as a silent leg's are (ground contact true, no findings).
            let heard = liveness.alive(i) && !lesions.leg(i).reported_broken();
            let report = status[i].filter(|_| heard).map(|s| LegReport {
                ground_contact: s.ground_contact != 0,
                step_in_hole: s.step_in_hole != 0,
                foot: s.foot_position,
                contact_sensors: s.contact_sensors_used,
                shoulder_duty: s.duty[Joint::Shoulder.index()],
                load_n: believed_load(s.broken_channels, s.foot_load_n),
            });
            observer.observe(i, report)
        });
        let legs = walker.tick(frame.stamp.sim_seconds(), &observations);
        // What the walk found on this frame, for body-sim to judge; before the gait command, which
        // body-sim waits for in lockstep, so that it judges them at this frame's physics.
        // Each answer to this frame is stamped as it is sent.
        let stamp = || Stamp {
            seq,
            sim_time_ns: frame.stamp.sim_time_ns,
            mono_ns: monotonic_ns(),
        };
        for &(kind, leg) in walker.findings() {
            finding_out.send(WalkFinding::new(stamp(), kind, leg))?;
        }
        let gait = GaitCommand {
            stamp: stamp(),
            legs,
            step_cycles: walker.step_cycles,
            pauses: walker.pauses,
            hole_replacements: walker.hole_replacements,
            walk_state: walker.state() as u8,
            usable_legs: leg_bits(walker.gait().usable),
            lesioned_legs: leg_bits(std::array::from_fn(|i| lesions.leg(i).state() == LesionState::Lesioned)),
            retrying_legs: leg_bits(std::array::from_fn(|i| lesions.leg(i).state() == LesionState::Retrying)),
            leg_pain: std::array::from_fn(|i| lesions.leg(i).leg_pain()),
            duty_factor: walker.gait().duty_factor,
            ..Default::default()
        };
        gait_out.send(gait)?;
        last_gait = Some(gait);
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

/// Logs a change of leg `i`'s lesion state and tells the evaluators of it.
fn announce_lesion(
    out: &ipc_types::bus::Outbox<LegLesion>,
    lesions: &Lesions,
    i: usize,
    event: LesionEvent,
    stamp: Stamp,
) -> Result<()> {
    let (leg, sim_s, leg_pain) = (Leg::ALL[i], stamp.sim_seconds(), lesions.leg(i).leg_pain());
    match event {
        LesionEvent::Lesioned => warn!(%leg, sim_s, leg_pain, "leg lesioned: the gait goes on without it"),
        LesionEvent::Retried => info!(%leg, sim_s, leg_pain, "lesioned leg retried"),
        LesionEvent::Reintegrated => info!(%leg, sim_s, leg_pain, "leg reintegrated"),
    }
    out.send(LegLesion {
        stamp,
        leg: leg as u8,
        event: event as u8,
        leg_pain,
        ..Default::default()
    })?;
    Ok(())
}
