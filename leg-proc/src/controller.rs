//! One leg's whole per-frame computation: decode the sensors, follow the commanded step phase,
//! run the low-level fault-tolerance network, run the virtual sensors on the sensors it declares
//! working, and close the servo.

use ipc_types::msg::LegCommand;
use ipc_types::{CHANNELS_PER_LEG, Channel, JOINTS_PER_LEG, Joint, Leg, StepPhase};
use robot_model::StackConfig;
use robot_model::kinematics::{LegKinematics, Vec3};

use crate::network::{InjuryEvent, LowLevelNetwork, NetworkInput};
use crate::sensing::{Decoder, SensedLeg};
use crate::servo::{JointServo, PlantedFootFilter};
use crate::trajectory::FootTrajectory;
use crate::virtual_sensors::{ContactDecision, ContactSensorsWorking, GroundContactSensor, LegContext, step_in_hole};

/// The distance between two points (m).
fn distance(a: Vec3, b: Vec3) -> f32 {
    a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

/// Reconfiguration: with a ground-contact sensor broken (and the position sensor left to see
/// the ground stop the leg), the step-down probes compliantly, so that the ground stops the leg
/// (and the position sensor sees it) instead of the leg lifting the body on a planted foot.
fn probes_compliantly(working: ContactSensorsWorking) -> bool {
    working.count() < 3 && working.position
}

/// The result of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegOutput {
    pub duty: [f32; 3],
    pub phase: StepPhase,
    pub ground_contact: bool,
    pub step_in_hole: bool,
    pub contact: ContactDecision,
    /// What the leg was doing, as the virtual sensors saw it.
    pub context: LegContext,
    pub sensed: SensedLeg,
    pub foot_target: Vec3,
    /// Bit i set: channel i is declared broken by its injury agent.
    pub broken_channels: u16,
    /// Every channel's pain, 0..=15.
    pub pain: [u8; CHANNELS_PER_LEG],
    /// Every channel's recalibrated DC offset (counts).
    pub offset_counts: [f32; CHANNELS_PER_LEG],
}

impl LegOutput {
    /// Per joint: its potentiometer's injury agent declares it broken (the injury message).
    pub fn potentiometer_broken(&self) -> [bool; JOINTS_PER_LEG] {
        std::array::from_fn(|j| self.broken_channels >> Channel::position_of(Joint::ALL[j]).index() & 1 == 1)
    }

    /// Per joint: its potentiometer's pain.
    pub fn potentiometer_pain(&self) -> [u8; JOINTS_PER_LEG] {
        std::array::from_fn(|j| self.pain[Channel::position_of(Joint::ALL[j]).index()])
    }
}

/// A leg processor's controller, free of IPC.
#[derive(Debug, Clone)]
pub struct LegController {
    kinematics: LegKinematics,
    decoder: Decoder,
    servo: JointServo,
    trajectory: FootTrajectory,
    ground_contact: GroundContactSensor,
    network: LowLevelNetwork,
    last_contact: bool,
    last_hole: bool,
    /// Frames the step-down command has been taking the foot down.
    descending_frames: u32,
    position_follow_frames: u32,
    planted_foot: PlantedFootFilter,
    frame_dt: f32,
    /// The last frame's joint targets and foot target, and its time.
    last_target: Option<([f32; 3], Vec3, f64)>,
    /// main-proc is silent: the leg holds instead of following the (old) gait command.
    main_silent: bool,
    lesioned_knee_fold_rad: f32,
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
            network: LowLevelNetwork::new(config),
            last_contact: false,
            last_hole: false,
            descending_frames: 0,
            position_follow_frames: config.contact.position_follow_frames,
            planted_foot: PlantedFootFilter::new(&config.servo),
            frame_dt: config.rates.frame_dt() as f32,
            last_target: None,
            main_silent: false,
            lesioned_knee_fold_rad: config.gait.lesioned_knee_fold_rad,
        }
    }

    /// main-proc fell silent (`true`: the leg holds, its foot down, [`FootTrajectory::hold`]) or
    /// is back (it follows the gait commands again).
    pub fn set_main_silent(&mut self, silent: bool) {
        self.main_silent = silent;
    }

    /// The leg's low-level network (pains, injury states, offsets).
    pub fn network(&self) -> &LowLevelNetwork {
        &self.network
    }

    /// One frame: raw counts at simulation time `now_s`, under gait command `cmd`.
    pub fn step(&mut self, counts: &[u8; CHANNELS_PER_LEG], now_s: f64, cmd: &LegCommand) -> LegOutput {
        self.step_with_events(counts, now_s, cmd).0
    }

    /// One frame, and what the injury agents declared on it.
    pub fn step_with_events(
        &mut self,
        counts: &[u8; CHANNELS_PER_LEG],
        now_s: f64,
        cmd: &LegCommand,
    ) -> (LegOutput, &[InjuryEvent]) {
        let sensed = self.decoder.decode(counts);
        let before = self.trajectory.target()[2];
        self.trajectory
            .set_compliant_step_down(probes_compliantly(self.network.contact_sensors_usable()));
        let foot_target = if self.main_silent {
            self.trajectory.hold(cmd, now_s, self.last_contact, sensed.foot)
        } else {
            self.trajectory.update(cmd, now_s, self.last_contact, sensed.foot)
        };
        let descending = self.trajectory.phase() == StepPhase::StepDown && foot_target[2] < before - 1e-6;
        self.descending_frames = if descending { self.descending_frames + 1 } else { 0 };
        let previous = self.last_target.map(|(q, _, _)| q).unwrap_or(sensed.joint_angle);
        let mut target = self.kinematics.inverse(foot_target).unwrap_or(previous);
        // A lesioned leg whose shoulder has lost its actuator cannot be held up by it: the knee
        // folds the shin up instead, so that the foot hangs clear of the ground.
        if cmd.lesioned != 0 && self.network.not_following(Joint::Shoulder) {
            target[2] = self.lesioned_knee_fold_rad;
        }
        let lowest_foot = [foot_target[0], foot_target[1], self.trajectory.lowest_z()];
        let lowest_shoulder = self.kinematics.inverse(lowest_foot).map(|q| q[1]).unwrap_or(target[1]);
        let ground_foot = [foot_target[0], foot_target[1], self.trajectory.stance_z()];
        let ground_shoulder = self.kinematics.inverse(ground_foot).map(|q| q[1]).unwrap_or(target[1]);
        let ctx = LegContext {
            phase: self.trajectory.phase(),
            commanded_shoulder: target[1],
            lowest_shoulder,
            ground_shoulder,
            probe_at_bottom: self.trajectory.probe_at_bottom(),
            command_descending: self.descending_frames >= self.position_follow_frames,
        };
        let filters = self.ground_contact.filters(&sensed, &ctx);
        self.network.update(&NetworkInput {
            counts,
            now_s,
            phase: ctx.phase,
            progress: cmd.progress,
            in_hole: self.last_hole,
            filters: &filters,
            joint_angle: sensed.joint_angle,
            commanded_angle: target,
            foot_off_target_m: distance(sensed.foot, foot_target),
        });
        self.decoder.offset_correction = self.network.offsets();
        self.decoder.potentiometer_trusted = std::array::from_fn(|j| self.network.potentiometer_usable(Joint::ALL[j]));
        let working = self.network.contact_sensors_usable();
        let contact = self.ground_contact.decide_held(&filters, ctx.phase, working);
        let hole = step_in_hole(&ctx, &contact, working);
        self.last_contact = contact.contact;
        self.last_hole = hole;
        let rate = |now: f32, before: f32, dt: f64| (now - before) / dt as f32;
        let (target_velocity, foot_target_velocity) = match self.last_target {
            Some((q, x, t)) if now_s > t => (
                std::array::from_fn(|j| rate(target[j], q[j], now_s - t)),
                std::array::from_fn(|i| rate(foot_target[i], x[i], now_s - t)),
            ),
            _ => ([0.0; 3], [0.0; 3]),
        };
        self.last_target = Some((target, foot_target, now_s));
        let phase = self.trajectory.phase();
        let probing = phase == StepPhase::StepDown && probes_compliantly(working);
        let duty = if phase == StepPhase::Stance {
            let foot = self
                .planted_foot
                .update(sensed.foot, foot_target_velocity, self.frame_dt);
            self.servo
                .stance_duty(&self.kinematics, foot_target, foot_target_velocity, foot, &sensed)
        } else if probing {
            self.planted_foot.reset();
            self.servo
                .probe_duty(&self.kinematics, foot_target, foot_target_velocity, &sensed)
        } else {
            self.planted_foot.reset();
            self.servo
                .duty(target, target_velocity, sensed.joint_angle, sensed.joint_velocity)
        };
        let out = LegOutput {
            duty,
            phase,
            ground_contact: contact.contact,
            step_in_hole: hole,
            contact,
            context: ctx,
            sensed,
            foot_target,
            broken_channels: self.network.broken_mask(),
            pain: self.network.pains(),
            offset_counts: self.network.offsets(),
        };
        (out, self.network.events())
    }
}
