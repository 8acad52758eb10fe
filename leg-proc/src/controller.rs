//! One leg's whole per-frame computation: decode the sensors, follow the commanded step phase,
//! run the virtual sensors, and close the servo.

use ipc_types::msg::LegCommand;
use ipc_types::{CHANNELS_PER_LEG, Leg, StepPhase};
use robot_model::StackConfig;
use robot_model::kinematics::{LegKinematics, Vec3};

use crate::sensing::{Decoder, SensedLeg};
use crate::servo::{JointServo, PlantedFootFilter};
use crate::trajectory::FootTrajectory;
use crate::virtual_sensors::{ContactDecision, ContactSensorsWorking, GroundContactSensor, LegContext, step_in_hole};

/// The result of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegOutput {
    pub duty: [f32; 3],
    pub phase: StepPhase,
    pub ground_contact: bool,
    pub step_in_hole: bool,
    pub contact: ContactDecision,
    pub sensed: SensedLeg,
    pub foot_target: Vec3,
}

/// A leg processor's controller, free of IPC.
#[derive(Debug, Clone)]
pub struct LegController {
    kinematics: LegKinematics,
    decoder: Decoder,
    servo: JointServo,
    trajectory: FootTrajectory,
    ground_contact: GroundContactSensor,
    working: ContactSensorsWorking,
    last_contact: bool,
    planted_foot: PlantedFootFilter,
    frame_dt: f32,
    stance_filter_s: f32,
    /// The last frame's joint targets and foot target, and its time.
    last_target: Option<([f32; 3], Vec3, f64)>,
}

impl LegController {
    pub fn new(leg: Leg, config: &StackConfig) -> Self {
        let kinematics = LegKinematics::new(leg, &config.body);
        let neutral = kinematics.neutral_foot(&config.gait);
        LegController {
            kinematics,
            decoder: Decoder::new(config, kinematics),
            servo: JointServo::new(config.servo.clone(), &config.motor),
            trajectory: FootTrajectory::new(config.gait.clone(), neutral),
            ground_contact: GroundContactSensor::new(config.contact.clone()),
            working: ContactSensorsWorking::ALL,
            last_contact: false,
            planted_foot: PlantedFootFilter::default(),
            frame_dt: config.rates.frame_dt() as f32,
            stance_filter_s: config.servo.stance_filter_s,
            last_target: None,
        }
    }

    /// Which contact sensors the virtual sensors may use (set from the injury agents).
    pub fn set_working(&mut self, working: ContactSensorsWorking) {
        self.working = working;
    }

    /// One frame: raw counts at simulation time `now_s`, under gait command `cmd`.
    pub fn step(&mut self, counts: &[u8; CHANNELS_PER_LEG], now_s: f64, cmd: &LegCommand) -> LegOutput {
        let sensed = self.decoder.decode(counts);
        let foot_target = self.trajectory.update(cmd, now_s, self.last_contact, sensed.foot);
        let previous = self.last_target.map(|(q, _, _)| q).unwrap_or(sensed.joint_angle);
        let target = self.kinematics.inverse(foot_target).unwrap_or(previous);
        let lowest_foot = [foot_target[0], foot_target[1], self.trajectory.lowest_z()];
        let lowest_shoulder = self.kinematics.inverse(lowest_foot).map(|q| q[1]).unwrap_or(target[1]);
        let ctx = LegContext {
            phase: self.trajectory.phase(),
            commanded_shoulder: target[1],
            lowest_shoulder,
            probe_at_bottom: self.trajectory.probe_at_bottom(),
        };
        let contact = self.ground_contact.update(&sensed, &ctx, self.working);
        let hole = step_in_hole(&ctx, &contact, self.working);
        self.last_contact = contact.contact;
        let rate = |now: f32, before: f32, dt: f64| (now - before) / dt as f32;
        let (target_velocity, foot_target_velocity) = match self.last_target {
            Some((q, x, t)) if now_s > t => (
                std::array::from_fn(|j| rate(target[j], q[j], now_s - t)),
                std::array::from_fn(|i| rate(foot_target[i], x[i], now_s - t)),
            ),
            _ => ([0.0; 3], [0.0; 3]),
        };
        self.last_target = Some((target, foot_target, now_s));
        let duty = if self.trajectory.phase() == StepPhase::Stance {
            let foot = self
                .planted_foot
                .update(sensed.foot, foot_target_velocity, self.frame_dt, self.stance_filter_s);
            self.servo
                .stance_duty(&self.kinematics, foot_target, foot_target_velocity, foot, &sensed)
        } else {
            self.planted_foot.reset();
            self.servo
                .duty(target, target_velocity, sensed.joint_angle, sensed.joint_velocity)
        };
        LegOutput {
            duty,
            phase: self.trajectory.phase(),
            ground_contact: contact.contact,
            step_in_hole: hole,
            contact,
            sensed,
            foot_target,
        }
    }
}
