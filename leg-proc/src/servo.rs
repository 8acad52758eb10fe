//! The leg servo, closed on *sensed* angles and velocities, so that a failed potentiometer really
//! breaks it (paper §7.5).
//!
//! - A moving foot is servoed joint by joint: a PD law on each joint's angle.
//! - A supporting foot is servoed in Cartesian space: a spring and damper pull the foot towards
//!   its target, and the transposed Jacobian turns that force into joint torques. A joint PD that
//!   presses a foot into the ground also pushes it sideways (the leg is stiffer about some joints
//!   than others), and opposite stance legs then squeeze the body between them, near the limit
//!   of friction.

use robot_model::config::{MotorParams, ServoGains};
use robot_model::kinematics::{LegKinematics, Vec3};

use crate::sensing::SensedLeg;

/// The planted foot's place for the stance servo: the sensed foot, followed through a first-order
/// filter whose prediction is the foot target's own motion (so it does not lag a foot that moves
/// with its target). A planted foot moves only as the body does, slowly; one frame of an 8-bit
/// potentiometer's noise is a millimetre or two at the foot, and the stance spring would turn it
/// into a newton-sized push each frame, enough to make a lightly loaded foot slip and a standing
/// robot creep. Once the target has stood still for a while (the robot stands: stopped at a
/// cliff, in a safe stand) the vertical place is filtered too: the vertical spring is the
/// stiffest, and its noise shakes each foot's load from frame to frame, which over a minute of
/// standing lets the feet slide under the horizontal forces the legs hold against each other.
/// While the target moves (the stance sweep), and in the short holds of a walk (a pause, a foot
/// being re-placed, a catch: where the load moves between the feet), the vertical spring acts on
/// the sensed place, as quick as those load changes need it.
/// (`servo.stance_filter_s`, `servo.stance_still_m_s`, `servo.stance_still_after_s`.)
#[derive(Debug, Clone)]
pub struct PlantedFootFilter {
    time_constant_s: f32,
    /// A target slower than this stands still (m/s) ...
    still_m_s: f32,
    /// ... and once it has for this long, the foot stands (s).
    still_after_s: f32,
    estimate: Option<Vec3>,
    /// How long the target has stood still (s).
    still_s: f32,
}

impl PlantedFootFilter {
    pub fn new(gains: &ServoGains) -> Self {
        PlantedFootFilter {
            time_constant_s: gains.stance_filter_s,
            still_m_s: gains.stance_still_m_s,
            still_after_s: gains.stance_still_after_s,
            estimate: None,
            still_s: 0.0,
        }
    }

    /// Forgets the estimate (the foot left the ground).
    pub fn reset(&mut self) {
        self.estimate = None;
        self.still_s = 0.0;
    }

    /// One frame of `dt` seconds: the sensed foot, and the target's velocity (body frame, m/s).
    pub fn update(&mut self, sensed: Vec3, target_velocity: Vec3, dt: f32) -> Vec3 {
        let a = (dt / self.time_constant_s.max(dt)).clamp(0.0, 1.0);
        let speed = target_velocity.iter().map(|v| v * v).sum::<f32>().sqrt();
        self.still_s = if speed < self.still_m_s { self.still_s + dt } else { 0.0 };
        let stands = self.still_s >= self.still_after_s;
        let estimate = match self.estimate {
            Some(e) => std::array::from_fn(|k| {
                if k == 2 && !stands {
                    sensed[2]
                } else {
                    let predicted = e[k] + target_velocity[k] * dt;
                    predicted + a * (sensed[k] - predicted)
                }
            }),
            None => sensed,
        };
        self.estimate = Some(estimate);
        estimate
    }
}

/// The servo of a leg's three joints, output in duty cycles.
#[derive(Debug, Clone)]
pub struct JointServo {
    gains: ServoGains,
    /// Stall torque per joint (N·m): the torque of a full duty cycle at rest.
    stall_torque: [f32; 3],
}

fn to_duty(d: f32) -> f32 {
    if d.is_finite() { d.clamp(-1.0, 1.0) } else { 0.0 }
}

impl JointServo {
    pub fn new(gains: ServoGains, motor: &MotorParams) -> Self {
        JointServo {
            gains,
            stall_torque: motor.stall_torque_nm,
        }
    }

    /// Joint space: duty = kp·(θ* − θ) + kd·(ω* − ω), clamped to [-1, 1].
    pub fn duty(&self, target: [f32; 3], target_velocity: [f32; 3], angle: [f32; 3], velocity: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|j| {
            to_duty(self.gains.kp[j] * (target[j] - angle[j]) + self.gains.kd[j] * (target_velocity[j] - velocity[j]))
        })
    }

    /// Cartesian space, for a supporting foot at `foot` (its filtered place): F = K·(x* − x) +
    /// D·(ẋ* − ẋ) at the foot, and duty = Jᵀ·F / stall torque, clamped to [-1, 1].
    pub fn stance_duty(
        &self,
        kinematics: &LegKinematics,
        foot_target: Vec3,
        foot_target_velocity: Vec3,
        foot: Vec3,
        sensed: &SensedLeg,
    ) -> [f32; 3] {
        self.cartesian_duty(
            kinematics,
            foot_target,
            foot_target_velocity,
            foot,
            sensed,
            self.gains.stance_stiffness_n_m,
            self.gains.stance_damping_n_s_m,
        )
    }

    /// A compliant step-down probe (reconfiguration, with a ground-contact sensor broken): the
    /// stance spring, but only `probe_stiffness_z_n_m` stiff vertically, on the sensed foot, so
    /// that the ground holds a planted foot instead of the leg lifting the body on it.
    pub fn probe_duty(
        &self,
        kinematics: &LegKinematics,
        foot_target: Vec3,
        foot_target_velocity: Vec3,
        sensed: &SensedLeg,
    ) -> [f32; 3] {
        let [kx, ky, _] = self.gains.stance_stiffness_n_m;
        self.cartesian_duty(
            kinematics,
            foot_target,
            foot_target_velocity,
            sensed.foot,
            sensed,
            [kx, ky, self.gains.probe_stiffness_z_n_m],
            self.gains.stance_damping_n_s_m,
        )
    }

    /// Cartesian space with the given stiffness (N/m) and damping (N·s/m), per body axis.
    #[allow(clippy::too_many_arguments)]
    fn cartesian_duty(
        &self,
        kinematics: &LegKinematics,
        foot_target: Vec3,
        foot_target_velocity: Vec3,
        foot: Vec3,
        sensed: &SensedLeg,
        k: [f32; 3],
        d: [f32; 3],
    ) -> [f32; 3] {
        let force = std::array::from_fn(|i| {
            k[i] * (foot_target[i] - foot[i]) + d[i] * (foot_target_velocity[i] - sensed.foot_velocity[i])
        });
        let torque = kinematics.joint_torques(sensed.joint_angle, force);
        std::array::from_fn(|j| to_duty(torque[j] / self.stall_torque[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Leg;
    use robot_model::StackConfig;

    /// The filter at 30 ms, standing after 2 s below 1 mm/s.
    fn planted_foot_filter() -> PlantedFootFilter {
        PlantedFootFilter::new(&ServoGains {
            stance_filter_s: 0.03,
            stance_still_m_s: 0.001,
            stance_still_after_s: 2.0,
            ..ServoGains::default()
        })
    }

    fn servo() -> JointServo {
        let c = StackConfig::default();
        JointServo::new(c.servo, &c.motor)
    }

    #[test]
    fn the_servo_drives_toward_the_target_and_saturates() {
        let s = servo();
        let d = s.duty([0.1, 0.0, 2.0], [0.0; 3], [0.0, 0.0, 0.0], [0.0; 3]);
        assert!(d[0] > 0.0 && d[1] == 0.0 && d[2] == 1.0);
        let d = s.duty([0.0; 3], [0.0; 3], [0.0; 3], [f32::NAN, 0.0, 0.0]);
        assert_eq!(d[0], 0.0, "a NaN never reaches a motor");
    }

    #[test]
    fn the_planted_foot_filter_follows_a_foot_that_moves_with_its_target_and_drops_noise() {
        let mut f = planted_foot_filter();
        let (dt, v) = (0.005, [-0.08, 0.0, 0.0]);
        let mut x = 0.2f32;
        let mut worst = 0.0f32;
        for k in 0..200 {
            x += v[0] * dt;
            // Two millimetres of alternating noise on the sensed foot.
            let noise = if k % 2 == 0 { 0.002 } else { -0.002 };
            let e = f.update([x + noise, 0.18, -0.09 + noise], v, dt);
            assert_eq!(e[2], -0.09 + noise, "walking, the vertical place is not filtered");
            if k > 20 {
                worst = worst.max((e[0] - x).abs());
            }
        }
        assert!(worst < 0.0006, "no lag and a fraction of the noise: {worst}");
    }

    #[test]
    fn a_foot_that_stands_is_filtered_vertically_too_after_a_while() {
        let mut f = planted_foot_filter();
        let mut worst = 0.0f32;
        for k in 0..800 {
            let noise = if k % 2 == 0 { 0.002 } else { -0.002 };
            let e = f.update([0.2 + noise, 0.18, -0.09 + noise], [0.0; 3], 0.005);
            if k < 200 {
                assert_eq!(e[2], -0.09 + noise, "a short hold is not standing");
            }
            if k > 500 {
                worst = worst.max((e[0] - 0.2).abs()).max((e[2] + 0.09).abs());
            }
        }
        assert!(worst < 0.0006, "a fraction of the noise on every axis: {worst}");
    }

    #[test]
    fn a_stance_foot_pressed_down_pushes_straight_down_not_sideways() {
        let c = StackConfig::default();
        let s = servo();
        let k = LegKinematics::new(Leg::R2, &c.body);
        let foot = k.neutral_foot(&c.gait);
        let q = k.inverse(foot).unwrap();
        let sensed = SensedLeg {
            joint_angle: q,
            foot,
            ..Default::default()
        };
        let pressed = [foot[0], foot[1], foot[2] - 0.002];
        let duty = s.stance_duty(&k, pressed, [0.0; 3], foot, &sensed);
        let torque: [f32; 3] = std::array::from_fn(|j| duty[j] * c.motor.stall_torque_nm[j]);
        // The torques the leg applies are those of a purely downward force of k_z · 2 mm.
        let expected = k.joint_torques(q, [0.0, 0.0, -c.servo.stance_stiffness_n_m[2] * 0.002]);
        for j in 0..3 {
            assert!(
                (torque[j] - expected[j]).abs() < 1e-4,
                "joint {j}: {torque:?} vs {expected:?}"
            );
        }
        assert!(torque[0].abs() < 1e-4, "no fore-aft push from the hip");
    }
}
