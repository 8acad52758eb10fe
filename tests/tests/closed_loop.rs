//! The whole control loop in one process, without IPC: body-sim's physics and sensors, six leg
//! controllers and the walking behaviour, stepped exactly as the processes step them (1 kHz
//! physics, 200 Hz frames). Guards the mechanics and the gait; the system tests guard the IPC.

use body_sim::hexapod::Hexapod;
use body_sim::motor::JointDrive;
use body_sim::sensors::SensorPipeline;
use body_sim::truth::TruthTracker;
use ipc_types::{LEG_COUNT, Leg};
use leg_proc::controller::LegController;
use main_proc::walking::{LegObservation, Walker};
use robot_model::calibration::InclinometerCalibration;
use robot_model::kinematics::{LegKinematics, level_height};
use robot_model::{StackConfig, World};

struct Outcome {
    truth: TruthTracker,
    walker: Walker,
}

fn walk(world: &World, seconds: f64, seed: u64) -> Outcome {
    let config = StackConfig::default();
    let mut body = Hexapod::new(world, &config);
    let mut sensors = SensorPipeline::new(&config.sensors, seed);
    let mut legs: Vec<LegController> = Leg::ALL.iter().map(|l| LegController::new(*l, &config)).collect();
    let neutral_x: Vec<f32> = Leg::ALL
        .iter()
        .map(|l| LegKinematics::new(*l, &config.body).neutral_foot(&config.gait)[0])
        .collect();
    let mut walker = Walker::new(config.gait.clone(), [true; LEG_COUNT]);
    let mut truth = TruthTracker::default();
    let steps_per_frame = config.rates.steps_per_frame();
    let frame_dt = config.rates.frame_dt();
    let mut drives = [[JointDrive::Unpowered; 3]; LEG_COUNT];
    let mut obs = [LegObservation::default(); LEG_COUNT];
    let frames = (seconds / frame_dt) as u64;
    // As over IPC: the legs answer frame N with the gait command main-proc computed from the
    // statuses of frame N-1, and main-proc's tick N sees the statuses of frame N.
    let mut commands = walker.tick(0.0, &obs);
    let inclinometer = InclinometerCalibration::new(&config.sensors);
    for frame in 0..frames {
        let t = frame as f64 * frame_dt;
        let [roll, pitch, _] = body.body_roll_pitch_yaw();
        let (roll_counts, pitch_counts) = sensors.read_inclinometer(roll.to_degrees(), pitch.to_degrees());
        let (roll, pitch) = inclinometer.to_degrees(roll_counts, pitch_counts);
        for (i, leg) in Leg::ALL.iter().enumerate() {
            let counts = sensors.read_leg(i, &body.channel_values(*leg, config.sensors.ankle_stiffness_n_m));
            let out = legs[i].step(&counts, t, &commands[i]);
            drives[i] = out.duty.map(JointDrive::Duty);
            obs[i] = LegObservation {
                alive: true,
                ground_contact: out.ground_contact,
                step_in_hole: out.step_in_hole,
                foot_dx: out.sensed.foot[0] - neutral_x[i],
                foot_z_level: level_height(out.sensed.foot, roll.to_radians(), pitch.to_radians()),
                foot: out.sensed.foot,
            };
        }
        commands = walker.tick(t, &obs);
        for _ in 0..steps_per_frame {
            body.step(&drives);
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
    Outcome { truth, walker }
}

fn flat() -> World {
    World::parse(include_str!("../../worlds/flat.toml"), "flat.toml").unwrap()
}

#[test]
fn the_tripod_walks_forward_on_flat_ground_without_falling() {
    let o = walk(&flat(), 20.0, 1);
    eprintln!(
        "20 s: {:.3} m, roll {:.1}°, pitch {:.1}°, cycles {}, pauses {}",
        o.truth.distance_m, o.truth.max_abs_roll_deg, o.truth.max_abs_pitch_deg, o.walker.step_cycles, o.walker.pauses
    );
    assert!(!o.truth.fell);
    assert!(o.truth.distance_m > 0.5, "walked {} m", o.truth.distance_m);
    assert!(o.truth.max_abs_roll_deg < 15.0 && o.truth.max_abs_pitch_deg < 15.0);
}
