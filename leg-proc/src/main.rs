//! `leg-proc --leg L1..R3`: the local processor of one leg. One event loop: wait for this leg's
//! sensor frame, run the leg controller on it (with its low-level fault-tolerance network), answer
//! with a servo command and a leg status (every sensor's pain, injury state and recalibrated
//! offset), and send the potentiometer injury message every 0.1 s of simulation time. Without
//! gait commands (main-proc silent) the leg holds, its foot down, until they come again.

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_types::bus::{Wake, Woken};
use ipc_types::msg::{
    GaitCommand, InjuryMessage, LegCommand, LegStatus, SensorFrame, SensorInjury, ServoCommand, Stamp,
};
use ipc_types::process::{CommonArgs, FrameSilence, RejectLog, bad_input, exit_status, init_tracing};
use ipc_types::{Leg, StepPhase, Topic, monotonic_ns};
use leg_proc::controller::LegController;
use leg_proc::main_silence::{MainChange, MainSilence};
use leg_proc::network::pain::Injury;
use robot_model::StackConfig;
use tracing::{info, warn};

/// The local processor of one Hannibal leg.
#[derive(Debug, Parser)]
#[command(name = "leg-proc", version)]
struct Args {
    /// Which leg: L1 L2 L3 (left front, middle, rear) or R1 R2 R3.
    #[arg(long)]
    leg: Leg,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    init_tracing();
    let span = tracing::info_span!("leg-proc", leg = %args.leg, ns = %args.common.namespace);
    let _guard = span.enter();
    let config = match StackConfig::load_or_default(args.common.config.as_deref()) {
        Ok(c) => c,
        Err(e) => return bad_input("leg-proc", &e),
    };
    exit_status(run(&args, config))
}

fn run(args: &Args, config: StackConfig) -> Result<()> {
    let leg = args.leg;
    let bus = args.common.open_bus(Wake::Leg(leg))?;
    let sensor_in = bus.inbox::<SensorFrame>(Topic::Sensor(leg))?;
    let gait_in = bus.inbox::<GaitCommand>(Topic::Gait)?;
    let servo_out = bus.outbox::<ServoCommand>(Topic::Servo)?;
    let status_out = bus.outbox::<LegStatus>(Topic::LegStatus)?;
    let injury_out = bus.outbox::<InjuryMessage>(Topic::Injury)?;
    let sensor_injury_out = bus.outbox::<SensorInjury>(Topic::SensorInjury)?;
    let waker = bus
        .waker(Wake::Leg(leg))?
        .looking_first(config.timing.look_first(args.common.lockstep));
    let idle = Duration::from_millis(config.timing.idle_wake_ms);
    info!(transport = %bus.transport(), "leg processor up");

    let mut controller = LegController::new(leg, &config);
    let standing = LegCommand {
        phase: StepPhase::Stance as u8,
        ..Default::default()
    };
    let mut gait = (0u64, standing);
    let mut main_silence = MainSilence::new(config.timing.main_silent_after_s);
    let mut next_injury_s = 0.0;
    let mut rejected = RejectLog::default();
    let mut last_answer = None;
    let mut frame_silence = FrameSilence::new(Duration::from_millis(config.timing.lockstep_answer_timeout_ms));

    // Paced, woken ahead of each frame (`timing.wake_ahead_us`).
    let mut frame_wake = config.timing.frame_wake(&config.rates, args.common.lockstep);

    while !bus.stop_requested() {
        if frame_wake.wait(&waker, idle) == Woken::Interrupted {
            continue;
        }
        // The newest gait command first: in lockstep it was published before this frame.
        while let Some(g) = gait_in.receive()? {
            match g.validate() {
                Ok(()) => {
                    gait = (g.stamp.seq, g.legs[leg.index()]);
                    main_silence.heard(g.stamp.sim_seconds());
                }
                Err(e) => rejected.reject(&e),
            }
        }
        let Some(frame) = sensor_in.latest()? else {
            frame_silence.none();
            continue;
        };
        frame_silence.frame();
        match frame.validate() {
            Ok(l) if l == leg => {}
            Ok(other) => {
                rejected.reject(&format!("sensor frame for leg {other} on {}", sensor_in.service()));
                continue;
            }
            Err(e) => {
                rejected.reject(&e);
                continue;
            }
        }
        frame_wake.frame_seen(frame.stamp.mono_ns);
        let now_s = frame.stamp.sim_seconds();
        // A frame body-sim sends again (at start-up, until every process answers) is answered
        // again, but not run through the controller twice: its filters would take the same
        // sample twice, and a lockstep run would depend on how fast the processes started.
        let out = match last_answer {
            Some((seq, out)) if seq == frame.stamp.seq => out,
            _ => {
                match main_silence.frame(now_s) {
                    Some(MainChange::Silent) => {
                        warn!(
                            sim_s = now_s,
                            "no gait command: main-proc is silent; the leg holds, its foot down"
                        )
                    }
                    Some(MainChange::Back) => info!(sim_s = now_s, "gait commands again: the leg follows the gait"),
                    None => {}
                }
                controller.set_main_silent(main_silence.silent());
                let (out, injuries) = controller.step_with_events(&frame.counts, now_s, &gait.1);
                for event in injuries {
                    let pain = out.pain[event.channel.index()];
                    match event.injury {
                        Injury::Broken => warn!(sim_s = now_s, channel = %event.channel, pain, "sensor broken"),
                        Injury::Working => info!(sim_s = now_s, channel = %event.channel, pain, "sensor working again"),
                    }
                    sensor_injury_out
                        .send(SensorInjury {
                            stamp: frame.stamp,
                            leg: leg as u8,
                            channel: event.channel as u8,
                            broken: (event.injury == Injury::Broken) as u8,
                            pain,
                            ..Default::default()
                        })
                        .context("sensor injury")?;
                }
                out
            }
        };
        last_answer = Some((frame.stamp.seq, out));
        let answer = Stamp {
            seq: frame.stamp.seq,
            sim_time_ns: frame.stamp.sim_time_ns,
            mono_ns: monotonic_ns(),
        };
        servo_out
            .send(ServoCommand {
                stamp: answer,
                frame_mono_ns: frame.stamp.mono_ns,
                leg: leg as u8,
                duty: out.duty,
                ..Default::default()
            })
            .context("servo command")?;
        // Before the status: main-proc has a frame's injury message once it has its status.
        if now_s >= next_injury_s {
            next_injury_s = now_s + config.rates.injury_period_s;
            injury_out.publish(InjuryMessage {
                stamp: answer,
                leg: leg as u8,
                potentiometer_broken: out.potentiometer_broken().map(u8::from),
                potentiometer_pain: out.potentiometer_pain(),
                ..Default::default()
            })?;
        }
        status_out
            .send(LegStatus {
                stamp: answer,
                frame_mono_ns: frame.stamp.mono_ns,
                gait_seq: gait.0,
                leg: leg as u8,
                phase: out.phase as u8,
                ground_contact: out.ground_contact as u8,
                step_in_hole: out.step_in_hole as u8,
                contact_sensors_used: out.contact.sensors_used,
                broken_channels: out.broken_channels,
                pain: out.pain,
                joint_angle: out.sensed.joint_angle,
                foot_position: out.sensed.foot,
                duty: out.duty,
                offset_counts: out.offset_counts,
                foot_load_n: out.sensed.gauge[1],
                ..Default::default()
            })
            .context("leg status")?;
    }
    info!("stop requested; leg processor exits");
    Ok(())
}
