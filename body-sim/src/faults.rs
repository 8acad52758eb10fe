//! Faults (DESIGN §5) as body-sim injects them: sensor faults into the sensor pipeline (what a
//! broken wire, a frozen reading, a decalibration or erroneous readings do to one channel's
//! counts), and actuator faults into a joint's drive ([`ActuatorFaults`]: cut motor wires leave
//! only the gearbox's drag, a sheared output shaft lets the joint swing free).
//!
//! A fault acts where its cause would: an offset or a drift shifts the analog signal before the
//! A/D converter (so it is quantised and clipped like the signal); with a disconnected wire the
//! converter reads its input's pull resistor, a steady rail count without noise; a stuck channel
//! repeats the count it read when it froze; erroneous readings replace a sample with a random
//! count with the fault's probability. The random counts come from a source of their own, so a
//! fault leaves the sensor noise of every other reading, and of the run after a clear, as it
//! would have been without it.

use ipc_types::msg::{FaultAction, FaultRequest, FaultTarget};
use ipc_types::{CHANNELS_PER_LEG, Channel, FaultMode, JOINTS_PER_LEG, Joint, LEG_COUNT, Leg};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_model::calibration::FULL_SCALE_COUNTS;

use crate::motor::JointDrive;

/// Mixed into the sensor seed for the fault's own random source.
const FAULT_SEED_SALT: u64 = 0x6661_756c_7473;

/// One injected sensor fault, with what it needs to act.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// A broken wire: the reading sits on a rail.
    Disconnect,
    /// The reading freezes at the count it read when the fault came (`None` until the first read).
    Stuck { frozen: Option<u8> },
    /// A DC offset step of this many counts.
    Offset { counts: f32 },
    /// An offset ramping at `counts_per_s` from the injection: `shift_counts` so far.
    Drift { counts_per_s: f32, shift_counts: f32 },
    /// Each sample replaced by a random count with this probability.
    Noise { probability: f32 },
}

/// Why a fault cannot be injected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    #[error("{mode} acts on a joint's actuator, not on a channel")]
    ActuatorMode { mode: FaultMode },
    #[error("{mode} needs a value")]
    MissingValue { mode: FaultMode },
    #[error("{mode} {value}: {why}")]
    BadValue {
        mode: FaultMode,
        value: f32,
        why: &'static str,
    },
}

impl SensorFault {
    /// The fault of `mode` with `value` (counts, counts/s or a probability).
    pub fn new(mode: FaultMode, value: Option<f32>) -> Result<Self, FaultError> {
        let value_of = |mode: FaultMode| value.ok_or(FaultError::MissingValue { mode });
        let finite = |mode: FaultMode, v: f32| {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(FaultError::BadValue {
                    mode,
                    value: v,
                    why: "not a finite number",
                })
            }
        };
        Ok(match mode {
            FaultMode::Disconnect => SensorFault::Disconnect,
            FaultMode::Stuck => SensorFault::Stuck { frozen: None },
            FaultMode::Offset => SensorFault::Offset {
                counts: finite(mode, value_of(mode)?)?,
            },
            FaultMode::Drift => SensorFault::Drift {
                counts_per_s: finite(mode, value_of(mode)?)?,
                shift_counts: 0.0,
            },
            FaultMode::Noise => {
                let p = finite(mode, value_of(mode)?)?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(FaultError::BadValue {
                        mode,
                        value: p,
                        why: "a probability is between 0 and 1",
                    });
                }
                SensorFault::Noise { probability: p }
            }
            FaultMode::MotorOff | FaultMode::ShaftShear => return Err(FaultError::ActuatorMode { mode }),
        })
    }

    pub fn mode(&self) -> FaultMode {
        match self {
            SensorFault::Disconnect => FaultMode::Disconnect,
            SensorFault::Stuck { .. } => FaultMode::Stuck,
            SensorFault::Offset { .. } => FaultMode::Offset,
            SensorFault::Drift { .. } => FaultMode::Drift,
            SensorFault::Noise { .. } => FaultMode::Noise,
        }
    }

    /// The shift of the analog signal (counts).
    pub fn analog_shift_counts(&self) -> f32 {
        match *self {
            SensorFault::Offset { counts } => counts,
            SensorFault::Drift { shift_counts, .. } => shift_counts,
            _ => 0.0,
        }
    }

    /// Advances a drift by `dt` seconds.
    fn advance(&mut self, dt: f32) {
        if let SensorFault::Drift {
            counts_per_s,
            shift_counts,
        } = self
        {
            *shift_counts += *counts_per_s * dt;
        }
    }
}

/// Every channel's injected fault, if any.
#[derive(Debug, Clone)]
pub struct SensorFaults {
    faults: [[Option<SensorFault>; CHANNELS_PER_LEG]; LEG_COUNT],
    /// The random counts of `noise` faults.
    rng: ChaCha8Rng,
}

impl SensorFaults {
    /// No faults; the random source of `noise` faults drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        SensorFaults {
            faults: Default::default(),
            rng: ChaCha8Rng::seed_from_u64(seed ^ FAULT_SEED_SALT),
        }
    }

    /// Injects `fault` on a channel, replacing the fault it had.
    pub fn inject(&mut self, leg: Leg, channel: Channel, fault: SensorFault) {
        self.faults[leg.index()][channel.index()] = Some(fault);
    }

    /// Clears a channel's fault (repair); returns the fault it had.
    pub fn clear(&mut self, leg: Leg, channel: Channel) -> Option<SensorFault> {
        self.faults[leg.index()][channel.index()].take()
    }

    pub fn get(&self, leg: Leg, channel: Channel) -> Option<SensorFault> {
        self.faults[leg.index()][channel.index()]
    }

    /// One frame of `dt` seconds passes: every drift ramps on.
    pub fn advance(&mut self, dt: f32) {
        for fault in self.faults.iter_mut().flatten().flatten() {
            fault.advance(dt);
        }
    }

    /// The analog shift of a channel (counts; 0 without an offset or drift).
    pub fn analog_shift_counts(&self, leg: usize, channel: usize) -> f32 {
        self.faults[leg][channel].map_or(0.0, |f| f.analog_shift_counts())
    }

    /// What the converter puts out for a channel that read `converted`: the rail for a broken
    /// wire, the frozen count for a stuck channel, with a `noise` fault's probability a random
    /// count; else `converted`.
    pub fn output(&mut self, leg: usize, channel: usize, converted: u8, rail_counts: u8) -> u8 {
        let rng = &mut self.rng;
        match &mut self.faults[leg][channel] {
            None => converted,
            Some(SensorFault::Disconnect) => rail_counts,
            Some(SensorFault::Stuck { frozen }) => *frozen.get_or_insert(converted),
            Some(SensorFault::Noise { probability }) => {
                if rng.random::<f32>() < *probability {
                    rng.random_range(0..=FULL_SCALE_COUNTS as u8)
                } else {
                    converted
                }
            }
            Some(SensorFault::Offset { .. } | SensorFault::Drift { .. }) => converted,
        }
    }

    /// Each channel's fault mode code plus one (0: none), for ground truth.
    pub fn mode_codes(&self) -> [[u8; CHANNELS_PER_LEG]; LEG_COUNT] {
        self.faults.map(|leg| leg.map(|f| f.map_or(0, |f| f.mode() as u8 + 1)))
    }
}

/// An injected actuator fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActuatorFault {
    /// `motor-off`: the motor wires are cut; the gearbox still drags.
    MotorOff,
    /// `shaft-shear`: the output shaft sheared; the joint swings free.
    ShaftShear,
}

impl ActuatorFault {
    /// The actuator fault of `mode`, if it is one.
    pub fn of(mode: FaultMode) -> Option<Self> {
        match mode {
            FaultMode::MotorOff => Some(ActuatorFault::MotorOff),
            FaultMode::ShaftShear => Some(ActuatorFault::ShaftShear),
            _ => None,
        }
    }

    pub fn mode(self) -> FaultMode {
        match self {
            ActuatorFault::MotorOff => FaultMode::MotorOff,
            ActuatorFault::ShaftShear => FaultMode::ShaftShear,
        }
    }
}

/// Every joint's injected actuator fault, if any.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActuatorFaults {
    faults: [[Option<ActuatorFault>; JOINTS_PER_LEG]; LEG_COUNT],
}

impl ActuatorFaults {
    /// Injects `fault` on a joint, replacing the fault it had.
    pub fn inject(&mut self, leg: Leg, joint: Joint, fault: ActuatorFault) {
        self.faults[leg.index()][joint.index()] = Some(fault);
    }

    /// Clears a joint's fault (repair); returns the fault it had.
    pub fn clear(&mut self, leg: Leg, joint: Joint) -> Option<ActuatorFault> {
        self.faults[leg.index()][joint.index()].take()
    }

    /// What drives a joint: the leg-proc's duty cycle (`None`: its leg-proc is silent), through
    /// the joint's fault.
    pub fn drive(&self, leg: usize, joint: usize, duty: Option<f32>) -> JointDrive {
        match (self.faults[leg][joint], duty) {
            (Some(ActuatorFault::ShaftShear), _) => JointDrive::Sheared,
            (Some(ActuatorFault::MotorOff), _) | (None, None) => JointDrive::Unpowered,
            (None, Some(d)) => JointDrive::Duty(d),
        }
    }

    /// Each joint's fault mode code plus one (0: none), for ground truth.
    pub fn mode_codes(&self) -> [[u8; JOINTS_PER_LEG]; LEG_COUNT] {
        self.faults.map(|leg| leg.map(|f| f.map_or(0, |f| f.mode() as u8 + 1)))
    }
}

/// Carries out a validated fault request on the sensor and actuator faults; returns whether a
/// clear found a fault to clear, or why the request cannot be carried out.
pub fn carry_out(
    sensors: &mut SensorFaults,
    actuators: &mut ActuatorFaults,
    request: &FaultRequest,
) -> Result<bool, String> {
    let leg = request.leg;
    match (request.target, request.action) {
        (FaultTarget::Channel(channel), FaultAction::Inject { mode, value }) => {
            let fault = SensorFault::new(mode, value).map_err(|e| e.to_string())?;
            sensors.inject(leg, channel, fault);
            Ok(false)
        }
        (FaultTarget::Channel(channel), FaultAction::Clear) => Ok(sensors.clear(leg, channel).is_some()),
        (FaultTarget::Joint(joint), FaultAction::Inject { mode, .. }) => {
            let fault = ActuatorFault::of(mode).ok_or_else(|| format!("{mode} is not an actuator fault"))?;
            actuators.inject(leg, joint, fault);
            Ok(false)
        }
        (FaultTarget::Joint(joint), FaultAction::Clear) => Ok(actuators.clear(leg, joint).is_some()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_motor_drags_and_a_sheared_shaft_swings_free_whatever_the_leg_proc_sends() {
        let mut faults = ActuatorFaults::default();
        assert_eq!(faults.drive(0, 2, Some(0.4)), JointDrive::Duty(0.4));
        assert_eq!(faults.drive(0, 2, None), JointDrive::Unpowered, "a silent leg-proc");
        faults.inject(Leg::L1, Joint::Knee, ActuatorFault::MotorOff);
        faults.inject(Leg::R3, Joint::Hip, ActuatorFault::ShaftShear);
        assert_eq!(faults.drive(0, 2, Some(0.4)), JointDrive::Unpowered);
        assert_eq!(faults.drive(5, 0, Some(0.4)), JointDrive::Sheared);
        assert_eq!(faults.drive(5, 0, None), JointDrive::Sheared);
        assert_eq!(
            faults.drive(0, 1, Some(0.4)),
            JointDrive::Duty(0.4),
            "other joints untouched"
        );
        assert_eq!(faults.mode_codes()[5][0], FaultMode::ShaftShear as u8 + 1);
        assert_eq!(faults.clear(Leg::L1, Joint::Knee), Some(ActuatorFault::MotorOff));
        assert_eq!(faults.drive(0, 2, Some(0.4)), JointDrive::Duty(0.4));
        assert_eq!(faults.clear(Leg::L1, Joint::Knee), None);
    }

    #[test]
    fn a_stuck_channel_repeats_the_count_it_froze_at() {
        let mut faults = SensorFaults::new(7);
        faults.inject(
            Leg::L1,
            Channel::Ankle,
            SensorFault::new(FaultMode::Stuck, None).unwrap(),
        );
        let a = Channel::Ankle.index();
        assert_eq!(faults.output(0, a, 97, 0), 97);
        assert_eq!(faults.output(0, a, 120, 0), 97);
        assert_eq!(faults.output(1, a, 120, 0), 120, "other legs untouched");
        assert_eq!(
            faults.clear(Leg::L1, Channel::Ankle).map(|f| f.mode()),
            Some(FaultMode::Stuck)
        );
        assert_eq!(faults.output(0, a, 120, 0), 120, "cleared");
    }

    #[test]
    fn a_disconnected_channel_reads_the_rail() {
        let mut faults = SensorFaults::new(7);
        faults.inject(Leg::R3, Channel::HipVel, SensorFault::Disconnect);
        let (leg, c) = (Leg::R3.index(), Channel::HipVel.index());
        assert_eq!(faults.output(leg, c, 140, 0), 0);
        assert_eq!(faults.mode_codes()[leg][c], FaultMode::Disconnect as u8 + 1);
        assert_eq!(faults.mode_codes()[0][0], 0);
    }

    #[test]
    fn offset_and_drift_shift_the_analog_signal() {
        let mut faults = SensorFaults::new(7);
        faults.inject(
            Leg::L1,
            Channel::HipPos,
            SensorFault::new(FaultMode::Offset, Some(-20.0)).unwrap(),
        );
        faults.inject(
            Leg::L1,
            Channel::KneePos,
            SensorFault::new(FaultMode::Drift, Some(2.5)).unwrap(),
        );
        let (hip, knee) = (Channel::HipPos.index(), Channel::KneePos.index());
        assert_eq!(
            faults.analog_shift_counts(0, knee),
            0.0,
            "a drift starts where it is injected"
        );
        for _ in 0..800 {
            faults.advance(0.005);
        }
        assert!(
            (faults.analog_shift_counts(0, knee) - 10.0).abs() < 1e-3,
            "2.5 counts/s for 4 s"
        );
        assert_eq!(faults.analog_shift_counts(0, hip), -20.0);
        assert_eq!(faults.analog_shift_counts(1, hip), 0.0);
        assert_eq!(
            faults.output(0, hip, 77, 0),
            77,
            "the converter reads the shifted signal"
        );
    }

    #[test]
    fn erroneous_readings_come_with_the_faults_probability() {
        let mut faults = SensorFaults::new(7);
        faults.inject(
            Leg::L2,
            Channel::KneeForce,
            SensorFault::new(FaultMode::Noise, Some(0.25)).unwrap(),
        );
        let c = Channel::KneeForce.index();
        let replaced = (0..4000).filter(|_| faults.output(1, c, 50, 0) != 50).count();
        // 25 % replaced, less the 1 in 256 replaced by the same count (s.d. of the count ~27).
        assert!((850..1150).contains(&replaced), "{replaced} of 4000 replaced");
    }

    #[test]
    fn bad_fault_values_are_named() {
        let e = SensorFault::new(FaultMode::Noise, Some(1.5)).unwrap_err();
        assert!(e.to_string().contains("noise 1.5"), "{e}");
        assert!(SensorFault::new(FaultMode::Offset, Some(f32::NAN)).is_err());
        assert_eq!(
            SensorFault::new(FaultMode::Drift, None),
            Err(FaultError::MissingValue { mode: FaultMode::Drift })
        );
        assert!(matches!(
            SensorFault::new(FaultMode::MotorOff, None),
            Err(FaultError::ActuatorMode { .. })
        ));
    }
}
