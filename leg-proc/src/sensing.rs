//! Decoding a sensor frame: raw 8-bit counts → the leg's sensed joint angles, velocities, loads
//! and foot position, with the nominal calibration (minus any recalibrated DC offsets).

use ipc_types::{CHANNELS_PER_LEG, Channel, Joint};
use robot_model::calibration::ChannelCalibration;
use robot_model::config::SensorParams;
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

/// Turns counts into a [`SensedLeg`].
#[derive(Debug, Clone)]
pub struct Decoder {
    calibration: [ChannelCalibration; CHANNELS_PER_LEG],
    /// Per-channel DC offset correction (counts), set by recalibration.
    pub offset_correction: [f32; CHANNELS_PER_LEG],
    kinematics: LegKinematics,
}

impl Decoder {
    pub fn new(sensors: &SensorParams, kinematics: LegKinematics) -> Self {
        Decoder {
            calibration: std::array::from_fn(|i| ChannelCalibration::nominal(sensors, Channel::ALL[i])),
            offset_correction: [0.0; CHANNELS_PER_LEG],
            kinematics,
        }
    }

    /// The physical value of one channel's count.
    pub fn value(&self, channel: Channel, counts: &[u8; CHANNELS_PER_LEG]) -> f32 {
        let i = channel.index();
        self.calibration[i].to_value(counts[i] as f32 - self.offset_correction[i])
    }

    pub fn decode(&self, counts: &[u8; CHANNELS_PER_LEG]) -> SensedLeg {
        let joints = Joint::ALL;
        let joint_angle = std::array::from_fn(|j| self.value(Channel::position_of(joints[j]), counts));
        let joint_velocity = std::array::from_fn(|j| self.value(Channel::velocity_of(joints[j]), counts));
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
        let sensors = SensorParams::default();
        let kin = LegKinematics::new(Leg::L2, &BodyGeometry::default());
        let decoder = Decoder::new(&sensors, kin);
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
}
