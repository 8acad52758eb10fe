//! Kinematics of one Hannibal leg, in the body frame (x forward, y left, z up, origin at the
//! body centre).
//!
//! Joint angles are `[hip, shoulder, knee]`: the hip swings the leg fore and aft about a vertical
//! axis (positive: foot forward), the shoulder raises the thigh (positive: up), the knee bends the
//! shin down from the thigh's line (positive: bent).

use ipc_types::Leg;

use crate::config::{BodyGeometry, GaitParams};

/// A point or direction in the body frame.
pub type Vec3 = [f32; 3];

/// A foot target the leg cannot reach.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("foot target {target:?} is out of the leg's reach")]
pub struct Unreachable {
    pub target: Vec3,
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: Vec3, s: f32) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: Vec3, b: Vec3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Positions (body frame) of a leg's joints and foot for one set of joint angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPose {
    pub hip: Vec3,
    pub shoulder: Vec3,
    pub knee: Vec3,
    pub foot: Vec3,
    /// Rotation axes of the hip, shoulder and knee joints (unit vectors, body frame), oriented so
    /// that a positive rotation about them increases the joint angle.
    pub axes: [Vec3; 3],
}

/// The kinematic model of one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegKinematics {
    /// Hip joint position in the body frame.
    pub hip: Vec3,
    /// +1 for a left leg (outward is +y), −1 for a right leg.
    pub side: f32,
    pub coxa: f32,
    pub thigh: f32,
    pub shin: f32,
    /// 0 for a front leg, 1 middle, 2 rear.
    pub row: usize,
}

impl LegKinematics {
    pub fn new(leg: Leg, body: &BodyGeometry) -> Self {
        let row = leg.index() % 3;
        let side = if leg.is_left() { 1.0 } else { -1.0 };
        LegKinematics {
            hip: [body.hip_x[row], side * body.hip_y, 0.0],
            side,
            coxa: body.coxa_m,
            thigh: body.thigh_m,
            shin: body.shin_m,
            row,
        }
    }

    /// Horizontal direction of the leg for a hip angle.
    fn heading(&self, hip_angle: f32) -> Vec3 {
        [hip_angle.sin(), self.side * hip_angle.cos(), 0.0]
    }

    /// Joint and foot positions, and joint axes, for joint angles `q`.
    pub fn pose(&self, q: [f32; 3]) -> LegPose {
        let [theta, alpha, beta] = q;
        let d = self.heading(theta);
        let z = [0.0, 0.0, 1.0];
        let shoulder = add(self.hip, scale(d, self.coxa));
        let thigh_dir = add(scale(d, alpha.cos()), scale(z, alpha.sin()));
        let knee = add(shoulder, scale(thigh_dir, self.thigh));
        let shin_angle = alpha - beta;
        let shin_dir = add(scale(d, shin_angle.cos()), scale(z, shin_angle.sin()));
        let foot = add(knee, scale(shin_dir, self.shin));
        let hip_axis = [0.0, 0.0, -self.side];
        let shoulder_axis = cross(d, z);
        let knee_axis = cross(z, d);
        LegPose {
            hip: self.hip,
            shoulder,
            knee,
            foot,
            axes: [hip_axis, shoulder_axis, knee_axis],
        }
    }

    /// Foot centre for joint angles `q`.
    pub fn forward(&self, q: [f32; 3]) -> Vec3 {
        self.pose(q).foot
    }

    /// Joint angles that put the foot centre at `target` (knee above the foot).
    pub fn inverse(&self, target: Vec3) -> Result<[f32; 3], Unreachable> {
        let rel = sub(target, self.hip);
        let forward = rel[0];
        let outward = rel[1] * self.side;
        let theta = forward.atan2(outward);
        let u = forward.hypot(outward) - self.coxa;
        let w = rel[2];
        let (l1, l2) = (self.thigh, self.shin);
        let c = (u * u + w * w - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&c) || outward <= 0.0 {
            return Err(Unreachable { target });
        }
        let beta = c.acos();
        let alpha = w.atan2(u) + (l2 * beta.sin()).atan2(l1 + l2 * beta.cos());
        Ok([theta, alpha, beta])
    }

    /// The loads the three strain gauges see when the ground pushes on the foot with `force`
    /// (body frame, N): `[torque about the hip axis (N·m), vertical load (N), torque about the
    /// knee axis (N·m)]`.
    pub fn gauge_loads(&self, q: [f32; 3], force: Vec3) -> [f32; 3] {
        let [hip_torque, _, knee_torque] = self.joint_torques(q, force);
        [hip_torque, force[2], knee_torque]
    }

    /// The joint torques (N·m, about the joint axes) with which the leg pushes on whatever holds
    /// its foot with `force` (body frame, N): the transposed Jacobian, τ = Jᵀ·F.
    pub fn joint_torques(&self, q: [f32; 3], force: Vec3) -> [f32; 3] {
        let p = self.pose(q);
        let joints = [p.hip, p.shoulder, p.knee];
        std::array::from_fn(|j| dot(p.axes[j], cross(sub(p.foot, joints[j]), force)))
    }

    /// The foot's neutral place: `foot_reach_m` outwards from the hip, shifted fore or aft by
    /// the leg row's `neutral_dx_m`, at the stance height.
    pub fn neutral_foot(&self, gait: &GaitParams) -> Vec3 {
        [
            self.hip[0] + gait.neutral_dx_m[self.row],
            self.hip[1] + self.side * gait.foot_reach_m,
            gait.stance_z_m,
        ]
    }
}

/// The height of a body-frame point in a level frame at the body centre, for a body at `roll`
/// and `pitch` (rad; rotations about x then y, as the inclinometer reports them).
pub fn level_height(point: Vec3, roll: f32, pitch: f32) -> f32 {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    -sp * point[0] + cp * sr * point[1] + cp * cr * point[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-4)
    }

    #[test]
    fn a_nose_down_body_holds_its_front_feet_lower_in_the_level_frame() {
        let front = [0.2, 0.1, -0.09];
        assert!((level_height(front, 0.0, 0.0) + 0.09).abs() < 1e-6);
        // Positive pitch about +y turns +x downwards.
        assert!(level_height(front, 0.0, 0.1) < -0.09 - 0.015);
        // Positive roll about +x turns +y upwards.
        assert!(level_height(front, 0.1, 0.0) > -0.09 + 0.005);
    }

    #[test]
    fn inverse_kinematics_inverts_forward_kinematics_for_every_leg() {
        let body = BodyGeometry::default();
        for leg in Leg::ALL {
            let k = LegKinematics::new(*leg, &body);
            for (dx, dz) in [(0.0, 0.0), (0.05, 0.02), (-0.06, -0.025), (0.03, 0.03)] {
                let mut target = k.neutral_foot(&GaitParams::default());
                target[0] += dx;
                target[2] += dz;
                let q = k.inverse(target).unwrap();
                assert!(
                    close(k.forward(q), target),
                    "{leg}: {target:?} -> {q:?} -> {:?}",
                    k.forward(q)
                );
                assert!(q[2] > 0.0, "knee bends down");
            }
        }
    }

    #[test]
    fn a_positive_hip_angle_moves_the_foot_forward_on_both_sides() {
        let body = BodyGeometry::default();
        for leg in [Leg::L1, Leg::R1] {
            let k = LegKinematics::new(leg, &body);
            assert!(k.forward([0.2, 0.1, 1.5])[0] > k.forward([0.0, 0.1, 1.5])[0]);
        }
    }

    #[test]
    fn the_joint_axes_turn_the_foot_the_way_the_angles_do() {
        let body = BodyGeometry::default();
        let k = LegKinematics::new(Leg::R2, &body);
        let q = [0.1, 0.2, 1.4];
        let p = k.pose(q);
        let joints = [p.hip, p.shoulder, p.knee];
        for j in 0..3 {
            let mut q2 = q;
            q2[j] += 1e-3;
            let moved = scale(sub(k.forward(q2), p.foot), 1e3);
            let predicted = cross(p.axes[j], sub(p.foot, joints[j]));
            assert!(close(moved, predicted), "joint {j}: {moved:?} vs {predicted:?}");
        }
    }

    #[test]
    fn a_vertical_ground_force_loads_the_shoulder_gauge_and_the_knee() {
        let body = BodyGeometry::default();
        let k = LegKinematics::new(Leg::L1, &body);
        let q = k.inverse(k.neutral_foot(&GaitParams::default())).unwrap();
        let loads = k.gauge_loads(q, [0.0, 0.0, 9.0]);
        assert!((loads[1] - 9.0).abs() < 1e-6);
        assert!(
            loads[0].abs() < 1e-4,
            "a vertical force has no moment about the vertical hip axis"
        );
        assert!(loads[2].abs() > 0.05);
    }
    #[test]
    fn joint_torques_do_the_work_of_the_foot_force() {
        // Virtual work: τ·δq = F·δx for any small joint motion.
        let body = BodyGeometry::default();
        let k = LegKinematics::new(Leg::L2, &body);
        let q = k.inverse(k.neutral_foot(&GaitParams::default())).unwrap();
        let force = [1.5, -2.0, 9.0];
        let tau = k.joint_torques(q, force);
        for j in 0..3 {
            let mut q2 = q;
            q2[j] += 1e-3;
            let work = dot(force, sub(k.forward(q2), k.forward(q)));
            assert!(
                (tau[j] * 1e-3 - work).abs() < 1e-5,
                "joint {j}: {} vs {work}",
                tau[j] * 1e-3
            );
        }
    }

    #[test]
    fn a_target_beyond_reach_is_refused() {
        let k = LegKinematics::new(Leg::L3, &BodyGeometry::default());
        assert!(k.inverse([-0.13, 0.5, -0.09]).is_err());
    }
}
