//! Every payload of DESIGN §3, as `#[repr(C)]`, fixed-size, plain-array structs that travel
//! zero-copy through iceoryx2.
//!
//! Every message starts with a [`Stamp`]: the sequence number, the simulation time (the clock all
//! controllers run on) and a CLOCK_MONOTONIC time (for latency measurements only; every process on
//! one host shares that clock). A message read from shared memory is untrusted: each payload has a
//! `validate` that names what is wrong with it, and receivers drop (and log) what fails it.

use std::fmt;
use std::str::FromStr;

use iceoryx2::prelude::ZeroCopySend;

use crate::NameError;
use crate::names::{
    CHANNELS_PER_LEG, Channel, FaultMode, Finding, JOINTS_PER_LEG, Joint, LEG_COUNT, Leg, LesionEvent, StepPhase,
    WalkState,
};

/// Why a received message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidMessage {
    /// A leg index outside 0..6.
    #[error("{message}: leg index {index} does not exist (legs are 0..6)")]
    BadLeg { message: &'static str, index: u8 },
    /// A number that is NaN or infinite.
    #[error("{message}: field `{field}` is not a finite number ({value})")]
    NotFinite {
        message: &'static str,
        field: &'static str,
        value: f32,
    },
    /// An enumeration code that is not defined.
    #[error("{message}: field `{field}` has undefined code {code}")]
    BadCode {
        message: &'static str,
        field: &'static str,
        code: u8,
    },
    /// Fields that do not go together (for example a sensor fault mode on a joint).
    #[error("{message}: {detail}")]
    Inconsistent { message: &'static str, detail: String },
    /// A value outside its allowed range.
    #[error("{message}: field `{field}` = {value} is outside {min}..={max}")]
    OutOfRange {
        message: &'static str,
        field: &'static str,
        value: f32,
        min: f32,
        max: f32,
    },
}

fn check_leg(message: &'static str, index: u8) -> Result<Leg, InvalidMessage> {
    Leg::from_index(index as usize).ok_or(InvalidMessage::BadLeg { message, index })
}

fn check_finite(message: &'static str, field: &'static str, values: &[f32]) -> Result<(), InvalidMessage> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(InvalidMessage::NotFinite { message, field, value }),
        None => Ok(()),
    }
}

fn check_range(
    message: &'static str,
    field: &'static str,
    values: &[f32],
    min: f32,
    max: f32,
) -> Result<(), InvalidMessage> {
    check_finite(message, field, values)?;
    match values.iter().find(|v| **v < min || **v > max) {
        Some(&value) => Err(InvalidMessage::OutOfRange {
            message,
            field,
            value,
            min,
            max,
        }),
        None => Ok(()),
    }
}

/// The distance (m) that stands for "the world has no such place" in a payload's `f32` field (no
/// cliff for ground truth's `cliff_x`, no ground to judge a finding against): a fixed-size plain
/// payload has no `Option`, and an infinity would not pass the finite-number checks.
pub const NO_SUCH_PLACE_M: f32 = 1.0e9;

fn place(m: f32) -> Option<f32> {
    (m < 0.5 * NO_SUCH_PLACE_M).then_some(m)
}

/// Sequence number and the two clocks every message carries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.Stamp")]
pub struct Stamp {
    /// The body-sim tick this message belongs to (sensor frames count ticks; answers echo them).
    pub seq: u64,
    /// Simulation time in nanoseconds.
    pub sim_time_ns: u64,
    /// CLOCK_MONOTONIC nanoseconds when the message was published (latency measurement only).
    pub mono_ns: u64,
}

impl Stamp {
    /// Simulation time in seconds.
    pub fn sim_seconds(&self) -> f64 {
        self.sim_time_ns as f64 * 1e-9
    }
}

/// Raw 8-bit A/D counts of one leg's ten channels, body-sim → that leg's leg-proc, 200 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.SensorFrame")]
pub struct SensorFrame {
    pub stamp: Stamp,
    /// Index of the leg ([`Leg::index`]).
    pub leg: u8,
    /// One count per channel, in [`crate::names::Channel`] order.
    pub counts: [u8; CHANNELS_PER_LEG],
    pub reserved: [u8; 5],
}

impl SensorFrame {
    pub fn validate(&self) -> Result<Leg, InvalidMessage> {
        check_leg("sensor frame", self.leg)
    }
}

/// Duty cycles for one leg's three motors, leg-proc → body-sim, one per sensor frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.ServoCommand")]
pub struct ServoCommand {
    /// `seq` and `sim_time_ns` echo the sensor frame this command answers; `mono_ns` is when it was sent.
    pub stamp: Stamp,
    /// The `mono_ns` of the sensor frame it answers (servo-loop latency).
    pub frame_mono_ns: u64,
    pub leg: u8,
    pub reserved: [u8; 3],
    /// Duty cycle per joint ([`crate::names::Joint`] order), each in [-1, 1].
    pub duty: [f32; JOINTS_PER_LEG],
}

impl ServoCommand {
    pub fn validate(&self) -> Result<Leg, InvalidMessage> {
        let leg = check_leg("servo command", self.leg)?;
        check_range("servo command", "duty", &self.duty, -1.0, 1.0)?;
        Ok(leg)
    }
}

/// A leg's virtual sensors, state and pains, leg-proc → main-proc, one per sensor frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.LegStatus")]
pub struct LegStatus {
    /// `seq` and `sim_time_ns` echo the sensor frame this status was computed from.
    pub stamp: Stamp,
    /// The `mono_ns` of that sensor frame (upward-path latency).
    pub frame_mono_ns: u64,
    /// The `seq` of the gait command the leg was executing.
    pub gait_seq: u64,
    pub leg: u8,
    /// The step phase being executed ([`StepPhase`] code).
    pub phase: u8,
    /// Output of the ground-contact virtual sensor (0 or 1).
    pub ground_contact: u8,
    /// Output of the step-in-hole virtual sensor (0 or 1).
    pub step_in_hole: u8,
    /// Number of sensors the ground-contact virtual sensor is using.
    pub contact_sensors_used: u8,
    pub reserved: [u8; 1],
    /// Bit i set: channel i is declared broken by its injury agent.
    pub broken_channels: u16,
    /// Pain level per channel, 0..=15.
    pub pain: [u8; CHANNELS_PER_LEG],
    pub reserved2: [u8; 2],
    /// Sensed joint angles (rad), from the potentiometers.
    pub joint_angle: [f32; JOINTS_PER_LEG],
    /// Sensed foot position in the body frame (m), from the potentiometers.
    pub foot_position: [f32; 3],
    /// Duty cycles sent with the matching servo command.
    pub duty: [f32; JOINTS_PER_LEG],
    /// Per channel, the DC offset recalibration has found (counts, subtracted from the reading).
    pub offset_counts: [f32; CHANNELS_PER_LEG],
    /// The foot's vertical load by the leg's strain gauge (N; its `broken_channels` bit says
    /// whether the gauge can be believed). A foot sliding off a rim leaves its load behind.
    pub foot_load_n: f32,
    pub reserved3: [u8; 4],
}

impl LegStatus {
    pub fn validate(&self) -> Result<Leg, InvalidMessage> {
        let leg = check_leg("leg status", self.leg)?;
        if StepPhase::from_index(self.phase as usize).is_none() {
            return Err(InvalidMessage::BadCode {
                message: "leg status",
                field: "phase",
                code: self.phase,
            });
        }
        check_finite("leg status", "joint_angle", &self.joint_angle)?;
        check_finite("leg status", "foot_position", &self.foot_position)?;
        check_range("leg status", "duty", &self.duty, -1.0, 1.0)?;
        check_finite("leg status", "offset_counts", &self.offset_counts)?;
        check_finite("leg status", "foot_load_n", &[self.foot_load_n])?;
        if let Some(&pain) = self.pain.iter().find(|p| **p > MAX_PAIN) {
            return Err(InvalidMessage::BadCode {
                message: "leg status",
                field: "pain",
                code: pain,
            });
        }
        if self.broken_channels >> CHANNELS_PER_LEG != 0 {
            return Err(InvalidMessage::Inconsistent {
                message: "leg status",
                detail: format!(
                    "broken_channels {:#x} names a channel beyond the ten",
                    self.broken_channels
                ),
            });
        }
        Ok(leg)
    }

    pub fn phase(&self) -> StepPhase {
        StepPhase::from_index(self.phase as usize).unwrap_or(StepPhase::Stance)
    }
}

/// The low-level potentiometer injury message, leg-proc → main-proc, every 0.1 s (paper §7.5.3).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.InjuryMessage")]
pub struct InjuryMessage {
    pub stamp: Stamp,
    pub leg: u8,
    /// Per joint potentiometer: 1 if its injury agent declares it broken.
    pub potentiometer_broken: [u8; JOINTS_PER_LEG],
    /// Per joint potentiometer: its pain level, 0..=15.
    pub potentiometer_pain: [u8; JOINTS_PER_LEG],
    pub reserved: [u8; 1],
}

impl InjuryMessage {
    pub fn validate(&self) -> Result<Leg, InvalidMessage> {
        let leg = check_leg("injury message", self.leg)?;
        if let Some(&pain) = self.potentiometer_pain.iter().find(|p| **p > MAX_PAIN) {
            return Err(InvalidMessage::BadCode {
                message: "injury message",
                field: "potentiometer_pain",
                code: pain,
            });
        }
        if let Some(&b) = self.potentiometer_broken.iter().find(|b| **b > 1) {
            return Err(InvalidMessage::BadCode {
                message: "injury message",
                field: "potentiometer_broken",
                code: b,
            });
        }
        Ok(leg)
    }
}

/// The highest pain level a message may carry (the paper's pain runs from 0 to 15).
pub const MAX_PAIN: u8 = 15;

/// A sensor's injury agent changed its verdict: leg-proc → evaluators (the launcher's summary and
/// events, `hannibal status`). Sent once per change, on the frame it was decided on.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.SensorInjury")]
pub struct SensorInjury {
    /// The sensor frame the verdict was made on.
    pub stamp: Stamp,
    pub leg: u8,
    /// [`Channel`] code.
    pub channel: u8,
    /// 1: declared broken; 0: working again (reintegrated).
    pub broken: u8,
    /// The pain that made the verdict, 0..=15.
    pub pain: u8,
    pub reserved: [u8; 4],
}

impl SensorInjury {
    pub fn validate(&self) -> Result<(Leg, Channel), InvalidMessage> {
        const M: &str = "sensor injury";
        let leg = check_leg(M, self.leg)?;
        let channel = Channel::from_index(self.channel as usize).ok_or(InvalidMessage::BadCode {
            message: M,
            field: "channel",
            code: self.channel,
        })?;
        if self.broken > 1 {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "broken",
                code: self.broken,
            });
        }
        if self.pain > MAX_PAIN {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "pain",
                code: self.pain,
            });
        }
        Ok((leg, channel))
    }
}

/// What one leg is told to do.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.LegCommand")]
pub struct LegCommand {
    /// [`StepPhase`] code.
    pub phase: u8,
    /// 1 if the leg is lesioned: it is held up out of the way and not used.
    pub lesioned: u8,
    /// Counts the gait's changes (wrapping): a stance goes on from where its foot stands when it
    /// changes, whatever the progress of the leg's place in the new gait.
    pub gait_epoch: u8,
    pub reserved: [u8; 1],
    /// Progress through the phase, 0..=1 (for step-down: time since it began, in phase units).
    pub progress: f32,
    /// Fore-aft offset (m) of the foothold from its nominal place; used to re-place a foot.
    pub foothold_dx: f32,
    /// Fore-aft travel of a foot during a whole stance (m).
    pub stride: f32,
    /// The body's sideways travel over the ground during a whole stance (m, body frame, +y to
    /// the left), as `stride` is fore-aft: a planted foot sweeps that far the other way, and a
    /// step lands half of it to that side of its place.
    pub side_stride: f32,
    /// Every foot place of the gait is offset by this (m, fore-aft and sideways, body frame):
    /// the body stands that much the other way over its feet. A change moves planted feet too.
    pub foot_shift_m: [f32; 2],
}

/// A leg's lesion state changed: main-proc → evaluators (the launcher's events). Sent once per
/// change, stamped with the frame it was decided on.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.LegLesion")]
pub struct LegLesion {
    pub stamp: Stamp,
    pub leg: u8,
    /// [`LesionEvent`] code.
    pub event: u8,
    /// The leg-pain level then, 0..=15.
    pub leg_pain: u8,
    pub reserved: [u8; 5],
}

impl LegLesion {
    pub fn validate(&self) -> Result<(Leg, LesionEvent), InvalidMessage> {
        const M: &str = "leg lesion";
        let leg = check_leg(M, self.leg)?;
        let event = LesionEvent::from_index(self.event as usize).ok_or(InvalidMessage::BadCode {
            message: M,
            field: "event",
            code: self.event,
        })?;
        if self.leg_pain > MAX_PAIN {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "leg_pain",
                code: self.leg_pain,
            });
        }
        Ok((leg, event))
    }
}

/// The gait, main-proc → every leg-proc, one per body frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.GaitCommand")]
pub struct GaitCommand {
    /// `seq` and `sim_time_ns` echo the body frame it answers (body-sim waits on it in lockstep).
    pub stamp: Stamp,
    pub legs: [LegCommand; LEG_COUNT],
    /// Step cycles completed.
    pub step_cycles: u64,
    /// Additional waiting intervals taken because a stepping leg lacked ground contact.
    pub pauses: u64,
    /// Feet re-placed after stepping in a hole.
    pub hole_replacements: u32,
    /// [`WalkState`] code.
    pub walk_state: u8,
    /// Bit i set: leg i is lesioned.
    pub lesioned_legs: u8,
    /// Bit i set: leg i takes part in the gait.
    pub usable_legs: u8,
    /// Bit i set: leg i is being tried again after a lesion (retry).
    pub retrying_legs: u8,
    /// The gait's duty factor: the fraction of the step cycle a leg spends in stance.
    pub duty_factor: f32,
    /// Per leg: its leg-pain level (the highest of its critical potentiometers'), 0..=15.
    pub leg_pain: [u8; LEG_COUNT],
    pub reserved: [u8; 6],
}

impl GaitCommand {
    pub fn validate(&self) -> Result<(), InvalidMessage> {
        const M: &str = "gait command";
        if WalkState::from_index(self.walk_state as usize).is_none() {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "walk_state",
                code: self.walk_state,
            });
        }
        for leg in &self.legs {
            if StepPhase::from_index(leg.phase as usize).is_none() {
                return Err(InvalidMessage::BadCode {
                    message: M,
                    field: "legs.phase",
                    code: leg.phase,
                });
            }
            check_range(M, "legs.progress", &[leg.progress], 0.0, 1.0e3)?;
            check_range(M, "legs.foothold_dx", &[leg.foothold_dx], -0.5, 0.5)?;
            check_range(M, "legs.stride", &[leg.stride], -0.5, 0.5)?;
            check_range(M, "legs.foot_shift_m", &leg.foot_shift_m, -0.2, 0.2)?;
        }
        if let Some(&pain) = self.leg_pain.iter().find(|p| **p > MAX_PAIN) {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "leg_pain",
                code: pain,
            });
        }
        check_range(M, "duty_factor", &[self.duty_factor], 0.0, 1.0)?;
        Ok(())
    }

    pub fn walk_state(&self) -> WalkState {
        WalkState::from_index(self.walk_state as usize).unwrap_or(WalkState::Standing)
    }
}

/// The inclinometer, the rate gyro and the tick, body-sim → main-proc, one per sensor frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.BodyFrame")]
pub struct BodyFrame {
    pub stamp: Stamp,
    /// Inclinometer roll, raw 8-bit counts over ±45°.
    pub roll_counts: u8,
    /// Inclinometer pitch, raw 8-bit counts over 360°.
    pub pitch_counts: u8,
    /// Rate gyro, raw signed 16-bit counts: its mean rate about the body's x, y and z axes over
    /// the frame (`sensors.gyro_counts_per_dps` counts per °/s).
    pub rate_counts: [i16; 3],
}

/// Ground truth, body-sim → evaluators only (the launcher, tests). Controllers never read it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.GroundTruth")]
pub struct GroundTruth {
    pub stamp: Stamp,
    /// Body centre in the world frame (m); x is the walking direction.
    pub body_position: [f32; 3],
    /// Body orientation as a unit quaternion (x, y, z, w).
    pub body_orientation: [f32; 4],
    pub roll_deg: f32,
    pub pitch_deg: f32,
    pub yaw_deg: f32,
    /// Forward travel of the body since the start (m).
    pub distance_m: f32,
    /// Largest |roll| and |pitch| seen since the start (degrees).
    pub max_abs_roll_deg: f32,
    pub max_abs_pitch_deg: f32,
    /// Longest time any foot has stayed continuously inside a hole (s).
    pub max_foot_in_hole_s: f32,
    /// x of the world's cliff edge (m), or [`NO_SUCH_PLACE_M`] if the world has none.
    pub cliff_x: f32,
    /// World position of every foot (m).
    pub foot_position: [[f32; 3]; LEG_COUNT],
    /// True joint angles (rad).
    pub joint_angle: [[f32; JOINTS_PER_LEG]; LEG_COUNT],
    /// Per leg: 1 if the foot touches the ground.
    pub foot_contact: [u8; LEG_COUNT],
    /// Per leg: 1 if the foot is inside a hole, below the ground surface.
    pub foot_in_hole: [u8; LEG_COUNT],
    /// Per leg: 1 if its motors get drive (its leg-proc is answering).
    pub leg_driven: [u8; LEG_COUNT],
    /// 1 once the body has touched the ground or rolled over.
    pub fell: u8,
    /// 1 once the run's simulated duration is reached and the physics is held.
    pub finished: u8,
    /// Per leg and channel: the injected sensor fault's [`FaultMode`] code plus one, 0 for none.
    pub sensor_fault: [[u8; CHANNELS_PER_LEG]; LEG_COUNT],
    /// Per leg and joint: the injected actuator fault's [`FaultMode`] code plus one, 0 for none.
    pub actuator_fault: [[u8; JOINTS_PER_LEG]; LEG_COUNT],
    /// Fills the struct to its 8-byte alignment (no implicit padding).
    pub reserved: [u8; 2],
}

impl GroundTruth {
    /// x of the world's cliff edge (m), if it has one.
    pub fn cliff_edge_x(&self) -> Option<f32> {
        place(self.cliff_x)
    }

    /// The fault injected on a channel or a joint, if any.
    pub fn fault_on(&self, leg: Leg, target: FaultTarget) -> Option<FaultMode> {
        let code = match target {
            FaultTarget::Channel(c) => self.sensor_fault[leg.index()][c.index()],
            FaultTarget::Joint(j) => self.actuator_fault[leg.index()][j.index()],
        };
        code.checked_sub(1).and_then(|c| FaultMode::from_index(c as usize))
    }
}

/// A fault to inject into body-sim, or to clear (DESIGN §5), from the launcher's commands.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.FaultCommand")]
pub struct FaultCommand {
    pub stamp: Stamp,
    pub leg: u8,
    /// 0: the target is a channel; 1: the target is a joint.
    pub target_is_joint: u8,
    /// Channel or joint index.
    pub target: u8,
    /// [`crate::names::FaultMode`] code; ignored when `clear` is set.
    pub mode: u8,
    /// 1: clear (repair) whatever fault the target has.
    pub clear: u8,
    pub reserved: [u8; 3],
    /// `offset N` counts, `drift R` counts/s, `noise P` probability.
    pub value: f32,
    /// Fills the struct to its 8-byte alignment (no implicit padding).
    pub reserved2: [u8; 4],
}

/// What a fault acts on: a sensor channel, or a joint's actuator (DESIGN §9.1 names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultTarget {
    Channel(Channel),
    Joint(Joint),
}

impl fmt::Display for FaultTarget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FaultTarget::Channel(c) => c.fmt(f),
            FaultTarget::Joint(j) => j.fmt(f),
        }
    }
}

impl FromStr for FaultTarget {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, NameError> {
        if let Ok(c) = s.parse::<Channel>() {
            return Ok(FaultTarget::Channel(c));
        }
        s.parse::<Joint>()
            .map(FaultTarget::Joint)
            .map_err(|_| NameError::Unknown {
                what: "fault target (a channel or a joint)",
                given: s.to_string(),
                expected: Channel::ALL
                    .iter()
                    .map(|c| c.name())
                    .chain(Joint::ALL.iter().map(|j| j.name()))
                    .collect::<Vec<_>>()
                    .join(" "),
            })
    }
}

/// What a fault command asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultAction {
    /// Inject `mode`, with its value where it takes one (`offset N`, `drift R`, `noise P`).
    Inject { mode: FaultMode, value: Option<f32> },
    /// Clear (repair) whatever fault the target has.
    Clear,
}

/// A fault command, checked: a leg that exists, a mode that fits its target, a value in range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultRequest {
    pub leg: Leg,
    pub target: FaultTarget,
    pub action: FaultAction,
}

/// The largest |offset| (counts) and |drift| (counts/s) of a fault: the A/D converter's range.
pub const MAX_FAULT_COUNTS: f32 = 255.0;

impl FaultRequest {
    /// Checks that `action` fits `target` (sensor modes on channels, actuator modes on joints)
    /// and that its value is given where the mode takes one, finite and in range.
    pub fn new(leg: Leg, target: FaultTarget, action: FaultAction) -> Result<Self, InvalidMessage> {
        const M: &str = "fault command";
        if let FaultAction::Inject { mode, value } = action {
            match (mode.is_actuator(), target) {
                (true, FaultTarget::Channel(c)) => {
                    return Err(InvalidMessage::Inconsistent {
                        message: M,
                        detail: format!("{mode} acts on a joint (hip shoulder knee), not on the channel {c}"),
                    });
                }
                (false, FaultTarget::Joint(j)) => {
                    return Err(InvalidMessage::Inconsistent {
                        message: M,
                        detail: format!("{mode} acts on a channel, not on the joint {j}"),
                    });
                }
                _ => {}
            }
            match (mode.takes_value(), value) {
                (true, None) => {
                    return Err(InvalidMessage::Inconsistent {
                        message: M,
                        detail: format!("{mode} needs a value"),
                    });
                }
                (false, Some(v)) => {
                    return Err(InvalidMessage::Inconsistent {
                        message: M,
                        detail: format!("{mode} takes no value (given {v})"),
                    });
                }
                _ => {}
            }
            match (mode, value) {
                (FaultMode::Noise, Some(p)) => check_range(M, "value", &[p], 0.0, 1.0)?,
                (_, Some(v)) => check_range(M, "value", &[v], -MAX_FAULT_COUNTS, MAX_FAULT_COUNTS)?,
                (_, None) => {}
            }
        }
        Ok(FaultRequest { leg, target, action })
    }
}

impl fmt::Display for FaultRequest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.action {
            FaultAction::Inject { mode, value: Some(v) } => write!(f, "{mode} {v} on {} {}", self.leg, self.target),
            FaultAction::Inject { mode, value: None } => write!(f, "{mode} on {} {}", self.leg, self.target),
            FaultAction::Clear => write!(f, "clear {} {}", self.leg, self.target),
        }
    }
}

impl FaultCommand {
    /// The command of `request`, sent at `stamp`.
    pub fn new(stamp: Stamp, request: &FaultRequest) -> Self {
        let (target_is_joint, target) = match request.target {
            FaultTarget::Channel(c) => (0, c as u8),
            FaultTarget::Joint(j) => (1, j as u8),
        };
        let (mode, clear, value) = match request.action {
            FaultAction::Inject { mode, value } => (mode as u8, 0, value.unwrap_or(0.0)),
            FaultAction::Clear => (0, 1, 0.0),
        };
        FaultCommand {
            stamp,
            leg: request.leg as u8,
            target_is_joint,
            target,
            mode,
            clear,
            value,
            ..Default::default()
        }
    }

    pub fn validate(&self) -> Result<FaultRequest, InvalidMessage> {
        const M: &str = "fault command";
        let leg = check_leg(M, self.leg)?;
        let bad = |field: &'static str, code: u8| InvalidMessage::BadCode {
            message: M,
            field,
            code,
        };
        let target = match self.target_is_joint {
            0 => FaultTarget::Channel(Channel::from_index(self.target as usize).ok_or(bad("target", self.target))?),
            1 => FaultTarget::Joint(Joint::from_index(self.target as usize).ok_or(bad("target", self.target))?),
            code => return Err(bad("target_is_joint", code)),
        };
        let action = match self.clear {
            1 => FaultAction::Clear,
            0 => {
                let mode = FaultMode::from_index(self.mode as usize).ok_or(bad("mode", self.mode))?;
                check_finite(M, "value", &[self.value])?;
                FaultAction::Inject {
                    mode,
                    value: mode.takes_value().then_some(self.value),
                }
            }
            code => return Err(bad("clear", code)),
        };
        FaultRequest::new(leg, target, action)
    }
}

/// A fault command as body-sim carried it out, body-sim → evaluators (the launcher, the fault
/// commands, tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.AppliedFault")]
pub struct AppliedFault {
    /// The frame it took effect on.
    pub stamp: Stamp,
    /// The command as received (its stamp is the sender's).
    pub command: FaultCommand,
    /// 1: injected or cleared; 0: body-sim refused it (its log says why).
    pub applied: u8,
    /// For a clear: 1 if the target had a fault.
    pub had_fault: u8,
    pub reserved: [u8; 6],
}

fn check_finding(message: &'static str, code: u8) -> Result<Finding, InvalidMessage> {
    Finding::from_index(code as usize).ok_or(InvalidMessage::BadCode {
        message,
        field: "kind",
        code,
    })
}

/// Something the walking behaviour found about the ground under one foot (a hole, a perch, a
/// slip, a cliff; DESIGN §9.3), main-proc → body-sim, which judges it against ground truth. Sent
/// on the frame the walk found it, before that frame's gait command; a few per second at most.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.WalkFinding")]
pub struct WalkFinding {
    /// `seq` and `sim_time_ns` of the body frame the finding was made on.
    pub stamp: Stamp,
    /// [`Finding`] code.
    pub kind: u8,
    /// Index of the leg whose foot found it.
    pub leg: u8,
    /// Fills the struct to its 8-byte alignment (no implicit padding).
    pub reserved: [u8; 6],
}

impl WalkFinding {
    /// A finding of `leg` on the frame of `stamp`.
    pub fn new(stamp: Stamp, kind: Finding, leg: Leg) -> Self {
        WalkFinding {
            stamp,
            kind: kind as u8,
            leg: leg as u8,
            ..Default::default()
        }
    }

    pub fn validate(&self) -> Result<(Finding, Leg), InvalidMessage> {
        const M: &str = "walk finding";
        let leg = check_leg(M, self.leg)?;
        Ok((check_finding(M, self.kind)?, leg))
    }
}

/// A walk finding judged against ground truth, body-sim → evaluators only (the launcher, tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.JudgedFinding")]
pub struct JudgedFinding {
    /// The finding's own stamp (the frame it was made on).
    pub stamp: Stamp,
    /// [`Finding`] code.
    pub kind: u8,
    pub leg: u8,
    /// 1 if ground truth disagrees: there was no such ground under the foot.
    pub false_alarm: u8,
    pub reserved: [u8; 1],
    /// The foot centre in the world frame when body-sim took the finding in (m).
    pub foot_world: [f32; 3],
    /// Horizontal distance (m) from the foot centre to what the finding is judged against: the
    /// nearest drop (a hole, the ground's edge) for a hole, perch or slip, the cliff edge for a
    /// cliff; 0 over it or beyond it; [`NO_SUCH_PLACE_M`] if the world has no such thing.
    pub distance_m: f32,
    /// Fills the struct to its 8-byte alignment (no implicit padding).
    pub reserved2: [u8; 4],
}

impl JudgedFinding {
    pub fn validate(&self) -> Result<(Finding, Leg), InvalidMessage> {
        const M: &str = "judged finding";
        let leg = check_leg(M, self.leg)?;
        let kind = check_finding(M, self.kind)?;
        if self.false_alarm > 1 {
            return Err(InvalidMessage::BadCode {
                message: M,
                field: "false_alarm",
                code: self.false_alarm,
            });
        }
        check_finite(M, "foot_world", &self.foot_world)?;
        check_range(M, "distance_m", &[self.distance_m], 0.0, NO_SUCH_PLACE_M)?;
        Ok((kind, leg))
    }

    /// True if ground truth disagrees with the finding.
    pub fn is_false_alarm(&self) -> bool {
        self.false_alarm != 0
    }

    /// The distance it was judged by (m), `None` if the world has no such place.
    pub fn distance(&self) -> Option<f32> {
        place(self.distance_m)
    }
}

// Every payload travels as raw bytes over the socket transports: each is declared plain here,
// which checks at compile time that it has no padding and only fields whose every bit pattern is
// valid (see `crate::wire::Plain`).
crate::plain!(Stamp {
    seq: u64,
    sim_time_ns: u64,
    mono_ns: u64
});
crate::plain!(SensorFrame {
    stamp: Stamp,
    leg: u8,
    counts: [u8; CHANNELS_PER_LEG],
    reserved: [u8; 5]
});
crate::plain!(ServoCommand {
    stamp: Stamp,
    frame_mono_ns: u64,
    leg: u8,
    reserved: [u8; 3],
    duty: [f32; JOINTS_PER_LEG]
});
crate::plain!(LegStatus {
    stamp: Stamp,
    frame_mono_ns: u64,
    gait_seq: u64,
    leg: u8,
    phase: u8,
    ground_contact: u8,
    step_in_hole: u8,
    contact_sensors_used: u8,
    reserved: [u8; 1],
    broken_channels: u16,
    pain: [u8; CHANNELS_PER_LEG],
    reserved2: [u8; 2],
    joint_angle: [f32; JOINTS_PER_LEG],
    foot_position: [f32; 3],
    duty: [f32; JOINTS_PER_LEG],
    offset_counts: [f32; CHANNELS_PER_LEG],
    foot_load_n: f32,
    reserved3: [u8; 4],
});
crate::plain!(InjuryMessage {
    stamp: Stamp,
    leg: u8,
    potentiometer_broken: [u8; JOINTS_PER_LEG],
    potentiometer_pain: [u8; JOINTS_PER_LEG],
    reserved: [u8; 1],
});
crate::plain!(SensorInjury {
    stamp: Stamp,
    leg: u8,
    channel: u8,
    broken: u8,
    pain: u8,
    reserved: [u8; 4],
});
crate::plain!(LegLesion {
    stamp: Stamp,
    leg: u8,
    event: u8,
    leg_pain: u8,
    reserved: [u8; 5],
});
crate::plain!(LegCommand {
    phase: u8,
    lesioned: u8,
    gait_epoch: u8,
    reserved: [u8; 1],
    progress: f32,
    foothold_dx: f32,
    stride: f32,
    side_stride: f32,
    foot_shift_m: [f32; 2]
});
crate::plain!(GaitCommand {
    stamp: Stamp,
    legs: [LegCommand; LEG_COUNT],
    step_cycles: u64,
    pauses: u64,
    hole_replacements: u32,
    walk_state: u8,
    lesioned_legs: u8,
    usable_legs: u8,
    retrying_legs: u8,
    duty_factor: f32,
    leg_pain: [u8; LEG_COUNT],
    reserved: [u8; 6],
});
crate::plain!(BodyFrame {
    stamp: Stamp,
    roll_counts: u8,
    pitch_counts: u8,
    rate_counts: [i16; 3]
});
crate::plain!(GroundTruth {
    stamp: Stamp,
    body_position: [f32; 3],
    body_orientation: [f32; 4],
    roll_deg: f32,
    pitch_deg: f32,
    yaw_deg: f32,
    distance_m: f32,
    max_abs_roll_deg: f32,
    max_abs_pitch_deg: f32,
    max_foot_in_hole_s: f32,
    cliff_x: f32,
    foot_position: [[f32; 3]; LEG_COUNT],
    joint_angle: [[f32; JOINTS_PER_LEG]; LEG_COUNT],
    foot_contact: [u8; LEG_COUNT],
    foot_in_hole: [u8; LEG_COUNT],
    leg_driven: [u8; LEG_COUNT],
    fell: u8,
    finished: u8,
    sensor_fault: [[u8; CHANNELS_PER_LEG]; LEG_COUNT],
    actuator_fault: [[u8; JOINTS_PER_LEG]; LEG_COUNT],
    reserved: [u8; 2],
});
crate::plain!(FaultCommand {
    stamp: Stamp,
    leg: u8,
    target_is_joint: u8,
    target: u8,
    mode: u8,
    clear: u8,
    reserved: [u8; 3],
    value: f32,
    reserved2: [u8; 4],
});

/// A request to the launcher, from `hannibal restart`: restart one process of the stack.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("hannibal.ProcessRequest")]
pub struct ProcessRequest {
    pub stamp: Stamp,
    /// The process: its index in [`crate::bus::Wake::all`] (body, main, L1 ... R3).
    pub process: u8,
    pub reserved: [u8; 7],
}

impl ProcessRequest {
    /// The process it is for.
    pub fn validate(&self) -> Result<crate::bus::Wake, InvalidMessage> {
        crate::bus::Wake::all()
            .nth(self.process as usize)
            .ok_or(InvalidMessage::BadCode {
                message: "process request",
                field: "process",
                code: self.process,
            })
    }
}

crate::plain!(ProcessRequest {
    stamp: Stamp,
    process: u8,
    reserved: [u8; 7],
});

crate::plain!(AppliedFault {
    stamp: Stamp,
    command: FaultCommand,
    applied: u8,
    had_fault: u8,
    reserved: [u8; 6],
});

crate::plain!(WalkFinding {
    stamp: Stamp,
    kind: u8,
    leg: u8,
    reserved: [u8; 6]
});
crate::plain!(JudgedFinding {
    stamp: Stamp,
    kind: u8,
    leg: u8,
    false_alarm: u8,
    reserved: [u8; 1],
    foot_world: [f32; 3],
    distance_m: f32,
    reserved2: [u8; 4],
});

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, size_of};

    /// Pins the shared-memory layout: a change here must bump [`crate::service::LAYOUT_VERSION`].
    #[test]
    fn payload_sizes_are_pinned_to_the_layout_version() {
        assert_eq!(size_of::<Stamp>(), 24);
        assert_eq!(size_of::<SensorFrame>(), 40);
        assert_eq!(size_of::<ServoCommand>(), 48);
        assert_eq!(size_of::<LegStatus>(), 144);
        assert_eq!(size_of::<InjuryMessage>(), 32);
        assert_eq!(size_of::<SensorInjury>(), 32);
        assert_eq!(size_of::<LegLesion>(), 32);
        assert_eq!(size_of::<LegCommand>(), 28);
        assert_eq!(size_of::<GaitCommand>(), 232);
        assert_eq!(size_of::<BodyFrame>(), 32);
        assert_eq!(size_of::<GroundTruth>(), 328);
        assert_eq!(size_of::<AppliedFault>(), 72);
        assert_eq!(size_of::<ProcessRequest>(), 32);
        assert_eq!(size_of::<FaultCommand>(), 40);
        assert_eq!(size_of::<WalkFinding>(), 32);
        assert_eq!(size_of::<JudgedFinding>(), 48);
        assert_eq!(align_of::<GroundTruth>(), 8);
    }

    #[test]
    fn a_nan_duty_is_rejected_with_its_field_named() {
        let cmd = ServoCommand {
            leg: 2,
            duty: [0.1, f32::NAN, 0.0],
            ..Default::default()
        };
        let err = cmd.validate().unwrap_err().to_string();
        assert!(err.contains("duty") && err.contains("NaN"), "{err}");
    }

    #[test]
    fn a_leg_status_with_a_nan_foot_load_is_rejected_with_its_field_named() {
        let status = LegStatus {
            leg: 1,
            foot_load_n: f32::NAN,
            ..Default::default()
        };
        let err = status.validate().unwrap_err().to_string();
        assert!(err.contains("foot_load_n") && err.contains("NaN"), "{err}");
    }

    #[test]
    fn a_leg_that_does_not_exist_is_rejected() {
        let frame = SensorFrame {
            leg: 6,
            ..Default::default()
        };
        assert_eq!(
            frame.validate(),
            Err(InvalidMessage::BadLeg {
                message: "sensor frame",
                index: 6
            })
        );
        let frame = SensorFrame {
            leg: 5,
            ..Default::default()
        };
        assert_eq!(frame.validate(), Ok(Leg::R3));
    }

    #[test]
    fn an_undefined_walk_state_is_rejected() {
        let gait = GaitCommand {
            walk_state: 99,
            ..Default::default()
        };
        assert!(gait.validate().unwrap_err().to_string().contains("walk_state"));
        assert!(GaitCommand::default().validate().is_ok());
    }

    #[test]
    fn a_finding_of_a_bad_leg_or_an_undefined_kind_is_rejected_by_name() {
        let stamp = Stamp::default();
        let good = WalkFinding::new(stamp, Finding::Perch, Leg::R2);
        assert_eq!(good.validate(), Ok((Finding::Perch, Leg::R2)));
        let bad_leg = WalkFinding { leg: 7, ..good };
        assert!(matches!(
            bad_leg.validate(),
            Err(InvalidMessage::BadLeg { index: 7, .. })
        ));
        let bad_kind = WalkFinding { kind: 9, ..good };
        let err = bad_kind.validate().unwrap_err().to_string();
        assert!(
            err.contains("walk finding") && err.contains("kind") && err.contains('9'),
            "{err}"
        );

        let judged = JudgedFinding {
            kind: Finding::Cliff as u8,
            leg: Leg::L1 as u8,
            false_alarm: 1,
            foot_world: [2.2, 0.1, -0.01],
            ..Default::default()
        };
        assert_eq!(judged.validate(), Ok((Finding::Cliff, Leg::L1)));
        assert!(judged.is_false_alarm());
        let err = JudgedFinding {
            false_alarm: 2,
            ..judged
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("false_alarm"), "{err}");
        let err = JudgedFinding {
            foot_world: [f32::NAN, 0.0, 0.0],
            ..judged
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("foot_world"), "{err}");
        assert!(JudgedFinding { kind: 4, ..judged }.validate().is_err());
    }

    #[test]
    fn a_fault_request_goes_through_its_command_unchanged_and_bad_commands_are_named() {
        let requests = [
            FaultRequest::new(
                Leg::R2,
                FaultTarget::Channel(Channel::KneeVel),
                FaultAction::Inject {
                    mode: FaultMode::Drift,
                    value: Some(-1.5),
                },
            )
            .unwrap(),
            FaultRequest::new(
                Leg::L1,
                FaultTarget::Channel(Channel::Ankle),
                FaultAction::Inject {
                    mode: FaultMode::Stuck,
                    value: None,
                },
            )
            .unwrap(),
            FaultRequest::new(
                Leg::L3,
                FaultTarget::Joint(Joint::Knee),
                FaultAction::Inject {
                    mode: FaultMode::MotorOff,
                    value: None,
                },
            )
            .unwrap(),
            FaultRequest::new(Leg::R3, FaultTarget::Channel(Channel::HipPos), FaultAction::Clear).unwrap(),
        ];
        for r in requests {
            assert_eq!(FaultCommand::new(Stamp::default(), &r).validate(), Ok(r));
        }
        let good = FaultCommand::new(Stamp::default(), &requests[0]);
        for (bad, named) in [
            (FaultCommand { leg: 6, ..good }, "leg index 6"),
            (FaultCommand { target: 10, ..good }, "`target`"),
            (
                FaultCommand {
                    target_is_joint: 2,
                    ..good
                },
                "`target_is_joint`",
            ),
            (FaultCommand { mode: 7, ..good }, "`mode`"),
            (FaultCommand { clear: 3, ..good }, "`clear`"),
            (
                FaultCommand {
                    value: f32::NAN,
                    ..good
                },
                "not a finite number",
            ),
            (FaultCommand { value: 300.0, ..good }, "outside"),
            (
                FaultCommand {
                    target_is_joint: 1,
                    target: 0,
                    ..good
                },
                "not on the joint hip",
            ),
        ] {
            let err = bad.validate().unwrap_err().to_string();
            assert!(err.contains(named), "`{named}` not in: {err}");
        }
        assert_eq!(
            "shoulder".parse::<FaultTarget>(),
            Ok(FaultTarget::Joint(Joint::Shoulder))
        );
        assert!(
            "elbow"
                .parse::<FaultTarget>()
                .unwrap_err()
                .to_string()
                .contains("hip-pos")
        );
    }

    #[test]
    fn a_process_request_names_a_process_of_the_stack_or_is_rejected() {
        let r = |process: u8| ProcessRequest {
            process,
            ..Default::default()
        };
        assert_eq!(r(0).validate().unwrap().process_name(), "body");
        assert_eq!(r(2).validate().unwrap().process_name(), "leg-L1");
        assert_eq!(r(7).validate().unwrap().process_name(), "leg-R3");
        assert!(r(8).validate().unwrap_err().to_string().contains("`process`"));
    }
}
