//! The joint servo: a PD law on the *sensed* angles and velocities, so that a failed
//! potentiometer really breaks the servo (paper §7.5).

use robot_model::config::ServoGains;

/// PD servo of a leg's three joints, output in duty cycles.
#[derive(Debug, Clone)]
pub struct JointServo {
    gains: ServoGains,
}

impl JointServo {
    pub fn new(gains: ServoGains) -> Self {
        JointServo { gains }
    }

    /// duty = kp·(θ* − θ) + kd·(ω* − ω), clamped to [-1, 1].
    pub fn duty(&self, target: [f32; 3], target_velocity: [f32; 3], angle: [f32; 3], velocity: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|j| {
            let d = self.gains.kp[j] * (target[j] - angle[j]) + self.gains.kd[j] * (target_velocity[j] - velocity[j]);
            if d.is_finite() { d.clamp(-1.0, 1.0) } else { 0.0 }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_servo_drives_toward_the_target_and_saturates() {
        let s = JointServo::new(ServoGains::default());
        let d = s.duty([0.1, 0.0, 2.0], [0.0; 3], [0.0, 0.0, 0.0], [0.0; 3]);
        assert!(d[0] > 0.0 && d[1] == 0.0 && d[2] == 1.0);
        let d = s.duty([0.0; 3], [0.0; 3], [0.0; 3], [f32::NAN, 0.0, 0.0]);
        assert_eq!(d[0], 0.0, "a NaN never reaches a motor");
    }
}
