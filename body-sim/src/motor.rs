//! A geared DC motor at a joint.
//!
//! Torque at the joint: τ = τ_stall·duty − (τ_stall/ω₀)·ω − b·ω, where ω₀ is the no-load speed
//! (back-EMF) and b the gearbox drag. The drive term τ_stall·duty is applied as a torque between
//! the two links; the speed terms are a damper that rapier integrates implicitly (stable at any
//! gain, and it brakes a joint that is pushed). Rapier's own velocity motor is not used for the
//! drive term: in a leg closed through the ground it does not deliver its nominal torque. Without
//! drive only the gearbox drags; a sheared shaft transmits nothing.

use robot_model::config::MotorParams;

/// What drives a joint this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointDrive {
    /// The motor gets this duty cycle in [-1, 1].
    Duty(f32),
    /// No drive (a silent leg-proc, or cut motor wires): the gearbox still drags.
    Unpowered,
    /// The output shaft sheared: the joint swings free.
    Sheared,
}

/// What the physics applies at a joint: a drive torque between the links, and an implicit damper
/// (a velocity motor with target zero) with its torque limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointActuation {
    /// N·m, positive turns the joint's angle up.
    pub drive_torque: f32,
    /// N·m·s/rad.
    pub damping: f32,
    pub max_damping_torque: f32,
}

/// The DC motor of one joint.
#[derive(Debug, Clone, Copy)]
pub struct DcMotor {
    pub stall_torque: f32,
    pub no_load_speed: f32,
    pub gearbox_drag: f32,
}

impl DcMotor {
    pub fn new(params: &MotorParams, joint: usize) -> Self {
        DcMotor {
            stall_torque: params.stall_torque_nm[joint],
            no_load_speed: params.no_load_speed_rad_s,
            gearbox_drag: params.gearbox_drag_nm_s,
        }
    }

    pub fn actuation(&self, drive: JointDrive) -> JointActuation {
        match drive {
            JointDrive::Duty(duty) => {
                let duty = if duty.is_finite() { duty.clamp(-1.0, 1.0) } else { 0.0 };
                JointActuation {
                    drive_torque: self.stall_torque * duty,
                    damping: self.stall_torque / self.no_load_speed + self.gearbox_drag,
                    max_damping_torque: 2.0 * self.stall_torque,
                }
            }
            JointDrive::Unpowered => JointActuation {
                drive_torque: 0.0,
                damping: self.gearbox_drag,
                max_damping_torque: 2.0 * self.stall_torque,
            },
            JointDrive::Sheared => JointActuation {
                drive_torque: 0.0,
                damping: 0.0,
                max_damping_torque: 0.0,
            },
        }
    }

    /// The torque this motor gives at joint speed `omega` (the same law, explicit; for tests).
    pub fn torque(&self, drive: JointDrive, omega: f32) -> f32 {
        let a = self.actuation(drive);
        a.drive_torque - (a.damping * omega).clamp(-a.max_damping_torque, a.max_damping_torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_duty_stalls_at_the_stall_torque_and_back_emf_limits_speed() {
        let m = DcMotor::new(&MotorParams::default(), 1);
        let stall = m.torque(JointDrive::Duty(1.0), 0.0);
        assert!((stall - m.stall_torque).abs() < 1e-4 * m.stall_torque + 1e-3);
        // At the no-load speed only the gearbox drag is left to overcome.
        let at_speed = m.torque(JointDrive::Duty(1.0), m.no_load_speed);
        assert!(at_speed < 0.0 && at_speed > -m.gearbox_drag * m.no_load_speed - 1e-4);
    }

    #[test]
    fn an_unpowered_joint_only_drags_and_a_sheared_one_is_free() {
        let m = DcMotor::new(&MotorParams::default(), 0);
        assert!((m.torque(JointDrive::Unpowered, 2.0) + 2.0 * m.gearbox_drag).abs() < 1e-6);
        assert_eq!(m.torque(JointDrive::Sheared, 2.0), 0.0);
        assert_eq!(m.torque(JointDrive::Duty(f32::NAN), 0.0), 0.0);
    }
}
