//! Decoding a sensor frame: raw 8-bit counts → the leg's sensed joint angles, velocities, loads
//! and foot position, with the nominal calibration (minus any recalibrated DC offsets).
//!
//! A potentiometer's single-sample glitch (a random count now and then) would jerk the servo and
//! throw the sensed foot centimetres off for a frame: each potentiometer passes a
//! [`GlitchFilter`] first, which holds the prediction from the last sample and the joint's
//! velocity sensor instead of a sample that lands implausibly far from it. The load sensors need
//! no such filter: the ground-contact decision already asks for agreement over sensors and time.
//!
//! A potentiometer that is not trusted (its injury agent declares it broken, or its sample lies
//! outside its plausible band, where a broken wire reads) is replaced by the same prediction for
//! as long as it is not: the joint's angle dead-reckoned from its velocity sensor, the robust
//! virtual sensor of a lost potentiometer. The servo keeps the joint where it was meant to be
//! instead of driving it against a rail until the leg is lesioned.

use ipc_types::{CHANNELS_PER_LEG, Channel, Joint};
use robot_model::StackConfig;
use robot_model::calibration::ChannelCalibration;
use robot_model::kinematics::{LegKinematics, Vec3};

/// What the leg's sensors say, in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensedLeg {
    /// Potentiometers: joint angles (rad).
    pub joint_angle: [f32; 3],
    /// Analog-differentiated joint velocities (rad/s).
    pub joint_velocity: [f32; 3],
    /// Strain gauges: [hip torque (N·m), vertical load (N), knee torque (N·m)].
    pub gauge: [f32; 3],
    /// Ankle spring deflection (m).
    pub ankle: f32,
    /// Foot centre in the body frame (m), from the potentiometers.
    pub foot: Vec3,
    /// Foot velocity in the body frame (m/s), from potentiometers and velocity sensors.
    pub foot_velocity: Vec3,
}

/// Drops a single-sample glitch of a potentiometer: a sample farther than `limit_counts` from the
/// prediction (the last accepted sample moved on by the velocity sensor's rate) is replaced by the
/// prediction. Only one sample in a row is replaced: a second one as far off is a real change
/// (a broken wire, a shaft that slipped), which the fault monitors must see.
#[derive(Debug, Clone, Copy, Default)]
pub struct GlitchFilter {
    last: Option<f32>,
    replaced_last: bool,
    /// Samples replaced so far.
    pub replaced: u64,
}

impl GlitchFilter {
    /// Filters one sample (counts); `predicted_change` is the change since the last sample the
    /// velocity sensor expects (counts). An untrusted sample is always replaced by the prediction.
    pub fn filter(&mut self, sample: f32, predicted_change: f32, limit_counts: f32, trusted: bool) -> f32 {
        let out = match self.last {
            Some(last) => {
                let predicted = last
                    + if predicted_change.is_finite() {
                        predicted_change
                    } else {
                        0.0
                    };
                if !trusted {
                    predicted
                } else if (sample - predicted).abs() > limit_counts && !self.replaced_last {
                    self.replaced_last = true;
                    self.replaced += 1;
                    predicted
                } else {
                    self.replaced_last = false;
                    sample
                }
            }
            None => sample,
        };
        self.last = Some(out);
        out
    }
}

/// Turns counts into a [`SensedLeg`].
#[derive(Debug, Clone)]
pub struct Decoder {
    calibration: [ChannelCalibration; CHANNELS_PER_LEG],
    /// Per-channel DC offset correction (counts), set by recalibration.
    pub offset_correction: [f32; CHANNELS_PER_LEG],
    kinematics: LegKinematics,
    glitch_filters: [GlitchFilter; 3],
    glitch_limit_counts: f32,
    frame_dt: f32,
    /// Per joint: its potentiometer is trusted (set by the leg controller from the network's
    /// injury agents); an untrusted one is dead-reckoned from its velocity sensor.
    pub potentiometer_trusted: [bool; 3],
    /// Each potentiometer's plausible band of counts (the network's sensor model).
    potentiometer_band: [(u8, u8); 3],
}

impl Decoder {
    pub fn new(config: &StackConfig, kinematics: LegKinematics) -> Self {
        let sensors = &config.sensors;
        Decoder {
            calibration: std::array::from_fn(|i| ChannelCalibration::nominal(sensors, Channel::ALL[i])),
            offset_correction: [0.0; CHANNELS_PER_LEG],
            kinematics,
            glitch_filters: [GlitchFilter::default(); 3],
            glitch_limit_counts: config.sensing.potentiometer_glitch_counts,
            frame_dt: config.rates.frame_dt() as f32,
            potentiometer_trusted: [true; 3],
            potentiometer_band: std::array::from_fn(|j| {
                let i = Channel::position_of(Joint::ALL[j]).index();
                (config.network.band_low_counts[i], config.network.band_high_counts[i])
            }),
        }
    }

    /// The physical value of one channel's count.
    pub fn value(&self, channel: Channel, counts: &[u8; CHANNELS_PER_LEG]) -> f32 {
        self.value_of(channel, counts[channel.index()] as f32)
    }

    fn value_of(&self, channel: Channel, counts: f32) -> f32 {
        let i = channel.index();
        self.calibration[i].to_value(counts - self.offset_correction[i])
    }

    pub fn decode(&mut self, counts: &[u8; CHANNELS_PER_LEG]) -> SensedLeg {
        let joints = Joint::ALL;
        let joint_velocity: [f32; 3] = std::array::from_fn(|j| self.value(Channel::velocity_of(joints[j]), counts));
        let joint_angle = std::array::from_fn(|j| {
            let pot = Channel::position_of(joints[j]);
            let gain = self.calibration[pot.index()].gain;
            let count = counts[pot.index()];
            let (low, high) = self.potentiometer_band[j];
            let trusted = self.potentiometer_trusted[j] && (low..=high).contains(&count);
            let filtered = self.glitch_filters[j].filter(
                count as f32,
                joint_velocity[j] * self.frame_dt * gain,
                self.glitch_limit_counts,
                trusted,
            );
            self.value_of(pot, filtered)
        });
        let gauge = std::array::from_fn(|j| self.value(Channel::force_of(joints[j]), counts));
        let ankle = self.value(Channel::Ankle, counts);
        let pose = self.kinematics.pose(joint_angle);
        let points = [pose.hip, pose.shoulder, pose.knee];
        let mut foot_velocity = [0.0f32; 3];
        for j in 0..3 {
            let r = [
                pose.foot[0] - points[j][0],
                pose.foot[1] - points[j][1],
                pose.foot[2] - points[j][2],
            ];
            let a = pose.axes[j];
            let v = [
                a[1] * r[2] - a[2] * r[1],
                a[2] * r[0] - a[0] * r[2],
                a[0] * r[1] - a[1] * r[0],
            ];
            for k in 0..3 {
                foot_velocity[k] += v[k] * joint_velocity[j];
            }
        }
        SensedLeg {
            joint_angle,
            joint_velocity,
            gauge,
            ankle,
            foot: pose.foot,
            foot_velocity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Leg;
    use robot_model::calibration::quantise;
    use robot_model::config::BodyGeometry;

    #[test]
    fn decoding_the_counts_of_a_pose_gives_back_that_pose_within_one_count() {
        let config = StackConfig::default();
        let sensors = config.sensors.clone();
        let kin = LegKinematics::new(Leg::L2, &BodyGeometry::default());
        let mut decoder = Decoder::new(&config, kin);
        let q = [0.2, 0.1, 1.4];
        let mut counts = [0u8; CHANNELS_PER_LEG];
        for (j, joint) in Joint::ALL.iter().enumerate() {
            let ch = Channel::position_of(*joint);
            counts[ch.index()] = quantise(ChannelCalibration::nominal(&sensors, ch).to_counts(q[j]));
        }
        let ch = Channel::ShoulderForce;
        counts[ch.index()] = quantise(ChannelCalibration::nominal(&sensors, ch).to_counts(9.0));
        let sensed = decoder.decode(&counts);
        for (sensed_angle, angle) in sensed.joint_angle.iter().zip(q) {
            assert!((sensed_angle - angle).abs() < 0.011, "{sensed:?}");
        }
        assert!((sensed.gauge[1] - 9.0).abs() < 0.12);
        let foot = kin.forward(q);
        assert!((sensed.foot[2] - foot[2]).abs() < 0.003);
    }

    #[test]
    fn a_single_glitch_is_replaced_by_the_prediction_but_a_lasting_change_is_believed() {
        let mut f = GlitchFilter::default();
        let mut x = 100.0;
        for _ in 0..5 {
            x += 2.0;
            assert_eq!(f.filter(x, 2.0, 8.0, true), x, "a moving joint is followed");
        }
        assert_eq!(
            f.filter(250.0, 2.0, 8.0, true),
            x + 2.0,
            "a glitch is replaced by the prediction"
        );
        assert_eq!(
            f.filter(x + 4.0, 2.0, 8.0, true),
            x + 4.0,
            "and the next sample is taken"
        );
        assert_eq!(f.filter(0.0, 0.0, 8.0, true), x + 4.0);
        assert_eq!(
            f.filter(0.0, 0.0, 8.0, true),
            0.0,
            "a wire that stays at the rail is seen"
        );
        assert_eq!(f.replaced, 2);
    }

    #[test]
    fn an_untrusted_potentiometer_is_dead_reckoned_from_its_velocity_sensor() {
        let mut f = GlitchFilter::default();
        f.filter(120.0, 0.0, 8.0, true);
        // The wire breaks: the rail is never believed; the joint moves on as its velocity says.
        assert_eq!(f.filter(0.0, 1.5, 8.0, false), 121.5);
        assert_eq!(f.filter(0.0, 1.5, 8.0, false), 123.0);
        assert_eq!(f.filter(0.0, -0.5, 8.0, false), 122.5);
        // Repaired and trusted again: one sample far off is a glitch, the next is believed.
        assert_eq!(f.filter(140.0, 0.0, 8.0, true), 122.5);
        assert_eq!(f.filter(140.0, 0.0, 8.0, true), 140.0);
    }

    #[test]
    fn a_potentiometer_on_a_rail_is_not_believed_even_before_it_is_declared_broken() {
        let config = StackConfig::default();
        let mut d = Decoder::new(&config, LegKinematics::new(ipc_types::Leg::L1, &config.body));
        let mut counts = [128u8; CHANNELS_PER_LEG];
        let before = d.decode(&counts).joint_angle;
        for _ in 0..10 {
            counts[Channel::ShoulderPos.index()] = 0;
            let after = d.decode(&counts).joint_angle;
            assert!((after[1] - before[1]).abs() < 0.05, "{before:?} {after:?}");
        }
    }
}
