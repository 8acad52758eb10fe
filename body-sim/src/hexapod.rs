//! The rapier3d model of Hannibal on its terrain.
//!
//! The body is a box; each leg is three links (coxa, thigh, shin) on revolute impulse joints
//! whose motors are the joints' DC motors ([`crate::motor`]); the shin ends in a ball foot with
//! Coulomb friction. World frame: x forward, y left, z up; the ground surface is z = 0.
//! Strain-gauge loads are derived from the feet's contact forces through the leg's kinematics
//! (rapier reports no joint forces).

use ipc_types::{LEG_COUNT, Leg};
use rapier3d::prelude::*;
use robot_model::World;
use robot_model::config::StackConfig;
use robot_model::kinematics::LegKinematics;

use crate::motor::{DcMotor, JointDrive};

fn v3(a: [f32; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

/// The rapier handles of one leg.
#[derive(Debug, Clone)]
struct LegBodies {
    /// Parent and child body of each joint (hip, shoulder, knee).
    parents: [RigidBodyHandle; 3],
    links: [RigidBodyHandle; 3],
    joints: [ImpulseJointHandle; 3],
    /// Each joint's limits (rad), from the angle it was built at.
    limits: [[f32; 2]; 3],
    /// Each joint's axis in its parent's local frame.
    axes: [Vector; 3],
    foot: ColliderHandle,
}

/// The whole simulated robot and world.
pub struct Hexapod {
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    gravity: Vector,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    body: RigidBodyHandle,
    body_collider: ColliderHandle,
    legs: Vec<LegBodies>,
    motors: [DcMotor; 3],
    kinematics: [LegKinematics; LEG_COUNT],
    /// Joint angles at which the model was built (rapier measures angles from there).
    build_angles: [[f32; 3]; LEG_COUNT],
    /// See `body.joint_limit_guard_rad`.
    joint_limit_guard_rad: f32,
    /// The ground's force on each foot over the last physics steps of one sensor frame: the
    /// strain gauges and the ankle read their mean, as the analog filter before a real A/D
    /// converter does (a resting contact's force in a rigid-body solver jumps from step to step).
    recent_foot_forces: Vec<[Vector; LEG_COUNT]>,
    /// How many steps `recent_foot_forces` holds (the physics steps of one frame).
    force_window: usize,
    /// Where the next step's forces go in `recent_foot_forces`.
    next_force_slot: usize,
}

/// A revolute joint's angle (rad) from the pose it was built at, between `parent` and `child`.
fn revolute_angle(joint: &GenericJoint, parent: &RigidBody, child: &RigidBody) -> Option<f32> {
    joint
        .as_revolute()
        .map(|r| r.angle(parent.rotation(), child.rotation()))
}

impl Hexapod {
    /// Builds the robot standing (feet at their neutral places) above the start of `world`.
    pub fn new(world: &World, config: &StackConfig) -> Self {
        let g = &config.body;
        let params = IntegrationParameters {
            dt: config.rates.physics_dt() as f32,
            num_solver_iterations: g.solver_iterations.max(1),
            num_internal_pgs_iterations: g.solver_pgs_iterations.max(1),
            friction_model: FrictionModel::Coulomb,
            ..Default::default()
        };
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut impulse_joints = ImpulseJointSet::new();
        let robot_groups = InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        let ground_groups = InteractionGroups::new(Group::GROUP_2, Group::ALL, InteractionTestMode::And);

        let ground = bodies.insert(RigidBodyBuilder::fixed());
        for b in world.terrain_boxes() {
            let half = [
                (b.max[0] - b.min[0]) * 0.5,
                (b.max[1] - b.min[1]) * 0.5,
                (b.max[2] - b.min[2]) * 0.5,
            ];
            let centre = [
                (b.max[0] + b.min[0]) * 0.5,
                (b.max[1] + b.min[1]) * 0.5,
                (b.max[2] + b.min[2]) * 0.5,
            ];
            colliders.insert_with_parent(
                ColliderBuilder::cuboid(half[0], half[1], half[2])
                    .translation(v3(centre))
                    .friction(g.foot_friction)
                    .restitution(0.0)
                    .collision_groups(ground_groups),
                ground,
                &mut bodies,
            );
        }

        let origin = [0.0, 0.0, g.start_height_m];
        let body = bodies.insert(RigidBodyBuilder::dynamic().translation(v3(origin)).can_sleep(false));
        let body_collider = colliders.insert_with_parent(
            ColliderBuilder::cuboid(g.size[0] * 0.5, g.size[1] * 0.5, g.size[2] * 0.5)
                .mass(g.body_mass_kg)
                .collision_groups(robot_groups),
            body,
            &mut bodies,
        );

        let link_mass = [g.coxa_mass_kg, g.thigh_mass_kg, g.shin_mass_kg];
        let armature = config.motor.reflected_inertia_kg_m2;
        let mut legs = Vec::with_capacity(LEG_COUNT);
        let kinematics: [LegKinematics; LEG_COUNT] = std::array::from_fn(|i| LegKinematics::new(Leg::ALL[i], g));
        let mut build_angles = [[0.0; 3]; LEG_COUNT];
        for (i, kin) in kinematics.iter().enumerate() {
            let neutral = kin.neutral_foot(&config.gait);
            let q0 = kin.inverse(neutral).expect("the neutral foot place is reachable");
            build_angles[i] = q0;
            let pose = kin.pose(q0);
            // Each link's frame sits at its proximal joint, axis-aligned with the body at build time.
            let joint_points = [pose.hip, pose.shoulder, pose.knee];
            let ends = [pose.shoulder, pose.knee, pose.foot];
            let mut parents = [body; 3];
            let mut links = [body; 3];
            let mut joints = Vec::with_capacity(3);
            let mut axes = [Vector::ZERO; 3];
            let mut limits = [[0.0; 2]; 3];
            let mut parent = body;
            let mut parent_origin = [0.0f32; 3];
            for j in 0..3 {
                let p = joint_points[j];
                let half_link = [
                    (ends[j][0] - p[0]) * 0.5,
                    (ends[j][1] - p[1]) * 0.5,
                    (ends[j][2] - p[2]) * 0.5,
                ];
                let link = bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .translation(v3([origin[0] + p[0], origin[1] + p[1], origin[2] + p[2]]))
                        .can_sleep(false)
                        .additional_mass_properties(MassProperties::new(
                            v3(half_link),
                            link_mass[j],
                            Vector::splat(armature),
                        )),
                );
                let axis = v3(pose.axes[j]);
                let anchor1 = [
                    p[0] - parent_origin[0],
                    p[1] - parent_origin[1],
                    p[2] - parent_origin[2],
                ];
                let [lo, hi] = config.motor.limits_rad[j];
                limits[j] = [lo - q0[j], hi - q0[j]];
                let joint = RevoluteJointBuilder::new(axis)
                    .local_anchor1(v3(anchor1))
                    .local_anchor2(Vector::ZERO)
                    .contacts_enabled(false)
                    .motor_model(MotorModel::ForceBased)
                    .motor_velocity(0.0, config.motor.gearbox_drag_nm_s)
                    .motor_max_force(config.motor.stall_torque_nm[j])
                    .limits(limits[j]);
                joints.push(impulse_joints.insert(parent, link, joint, true));
                parents[j] = parent;
                links[j] = link;
                axes[j] = axis;
                parent = link;
                parent_origin = p;
            }
            let foot_local = [
                pose.foot[0] - pose.knee[0],
                pose.foot[1] - pose.knee[1],
                pose.foot[2] - pose.knee[2],
            ];
            let foot = colliders.insert_with_parent(
                ColliderBuilder::ball(g.foot_radius_m)
                    .translation(v3(foot_local))
                    .mass(0.005)
                    .friction(g.foot_friction)
                    .restitution(0.0)
                    .collision_groups(robot_groups),
                links[2],
                &mut bodies,
            );
            legs.push(LegBodies {
                parents,
                links,
                joints: [joints[0], joints[1], joints[2]],
                limits,
                axes,
                foot,
            });
        }
        let motors = std::array::from_fn(|j| DcMotor::new(&config.motor, j));
        Hexapod {
            pipeline: PhysicsPipeline::new(),
            params,
            gravity: Vector::new(0.0, 0.0, -9.81),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints,
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            body,
            body_collider,
            legs,
            motors,
            kinematics,
            build_angles,
            joint_limit_guard_rad: g.joint_limit_guard_rad,
            recent_foot_forces: Vec::with_capacity(config.rates.steps_per_frame().max(1) as usize),
            force_window: config.rates.steps_per_frame().max(1) as usize,
            next_force_slot: 0,
        }
    }

    /// One physics step (1 ms) with each joint driven as given.
    pub fn step(&mut self, drives: &[[JointDrive; 3]; LEG_COUNT]) {
        self.bodies[self.body].reset_torques(false);
        for leg in &self.legs {
            for link in leg.links {
                self.bodies[link].reset_torques(false);
            }
        }
        let guard = self.joint_limit_guard_rad;
        for (leg, drive) in self.legs.iter().zip(drives) {
            for (j, (motor, joint_drive)) in self.motors.iter().zip(drive).enumerate() {
                let a = motor.actuation(*joint_drive);
                if let Some(joint) = self.impulse_joints.get_mut(leg.joints[j], false) {
                    joint.data.set_motor_velocity(JointAxis::AngX, 0.0, a.damping);
                    joint.data.set_motor_max_force(JointAxis::AngX, a.max_damping_torque);
                    // The limit is solved for only near it (`body.joint_limit_guard_rad`).
                    let angle = revolute_angle(&joint.data, &self.bodies[leg.parents[j]], &self.bodies[leg.links[j]]);
                    let [lo, hi] = leg.limits[j];
                    if angle.is_none_or(|q| q < lo + guard || q > hi - guard) {
                        joint.data.limit_axes |= JointAxesMask::ANG_X;
                    } else {
                        joint.data.limit_axes.remove(JointAxesMask::ANG_X);
                    }
                }
                let torque = (*self.bodies[leg.parents[j]].rotation() * leg.axes[j]) * a.drive_torque;
                self.bodies[leg.links[j]].add_torque(torque, false);
                self.bodies[leg.parents[j]].add_torque(-torque, false);
            }
        }
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        let forces = std::array::from_fn(|i| self.foot_force_world(Leg::ALL[i]));
        if self.recent_foot_forces.len() < self.force_window {
            self.recent_foot_forces.push(forces);
        } else {
            self.recent_foot_forces[self.next_force_slot] = forces;
        }
        self.next_force_slot = (self.next_force_slot + 1) % self.force_window;
    }

    /// The ground's mean force on a foot over the last frame's physics steps, in the body frame
    /// (N); the current force before the first step.
    pub fn foot_force_body_filtered(&self, leg: Leg) -> [f32; 3] {
        let world = if self.recent_foot_forces.is_empty() {
            self.foot_force_world(leg)
        } else {
            let sum: Vector = self.recent_foot_forces.iter().map(|f| f[leg.index()]).sum();
            sum / self.recent_foot_forces.len() as f32
        };
        let f = self.bodies[self.body].rotation().inverse() * world;
        [f.x, f.y, f.z]
    }

    /// True joint angles (rad) and angular velocities (rad/s) of a leg.
    pub fn joint_state(&self, leg: Leg) -> ([f32; 3], [f32; 3]) {
        let l = &self.legs[leg.index()];
        let mut q = [0.0; 3];
        let mut qd = [0.0; 3];
        for j in 0..3 {
            let (p, c) = (&self.bodies[l.parents[j]], &self.bodies[l.links[j]]);
            let angle = self
                .impulse_joints
                .get(l.joints[j])
                .and_then(|jt| revolute_angle(&jt.data, p, c))
                .unwrap_or(0.0);
            q[j] = self.build_angles[leg.index()][j] + angle;
            qd[j] = (c.angvel() - p.angvel()).dot(*p.rotation() * l.axes[j]);
        }
        (q, qd)
    }

    /// The ground's force on a foot, in the world frame (N): normal plus Coulomb friction.
    pub fn foot_force_world(&self, leg: Leg) -> Vector {
        let foot = self.legs[leg.index()].foot;
        let dt = self.params.dt;
        let mut total = Vector::ZERO;
        for pair in self.narrow_phase.contact_pairs_with(foot) {
            let foot_is_1 = pair.collider1 == foot;
            for m in pair.solver_manifolds() {
                let n = m.data.normal;
                let [t1, t2] = tangent_basis(-n);
                for pt in &m.points {
                    let normal = n * (pt.data.impulse / dt);
                    let friction_on_1 = (t1 * pt.data.tangent_impulse[0] + t2 * pt.data.tangent_impulse[1]) / dt;
                    // Force on collider 1: −n·f_n + friction; on collider 2 the opposite.
                    total += if foot_is_1 {
                        friction_on_1 - normal
                    } else {
                        normal - friction_on_1
                    };
                }
            }
        }
        total
    }

    /// True if the foot touches anything (ground, hole floor).
    pub fn foot_contact(&self, leg: Leg) -> bool {
        let foot = self.legs[leg.index()].foot;
        self.narrow_phase
            .contact_pairs_with(foot)
            .any(|p| p.has_any_active_contact())
    }

    /// World position of a foot centre.
    pub fn foot_world(&self, leg: Leg) -> [f32; 3] {
        let t = self.colliders[self.legs[leg.index()].foot].translation();
        [t.x, t.y, t.z]
    }

    /// The true foot position in the body frame (m).
    pub fn foot_in_body_frame(&self, leg: Leg) -> [f32; 3] {
        let b = &self.bodies[self.body];
        let foot = self.colliders[self.legs[leg.index()].foot].translation();
        let v = b.rotation().inverse() * (foot - b.translation());
        [v.x, v.y, v.z]
    }

    /// Body position and orientation (quaternion x, y, z, w).
    pub fn body_pose(&self) -> ([f32; 3], [f32; 4]) {
        let b = &self.bodies[self.body];
        let t = b.translation();
        let r = b.rotation();
        ([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])
    }

    /// Roll, pitch, yaw of the body (rad): rotations about x, y, z (z-y-x convention).
    pub fn body_roll_pitch_yaw(&self) -> [f32; 3] {
        let (yaw, pitch, roll) = self.bodies[self.body]
            .rotation()
            .to_euler(rapier3d::glamx::EulerRot::ZYX);
        [roll, pitch, yaw]
    }

    /// How many collider pairs touch (feet on the ground, the body on it): the contacts the
    /// solver handles this step.
    pub fn contact_pairs(&self) -> usize {
        self.narrow_phase
            .contact_pairs()
            .filter(|p| p.has_any_active_contact())
            .count()
    }

    /// True if the body box touches the terrain.
    pub fn body_touches_ground(&self) -> bool {
        self.narrow_phase
            .contact_pairs_with(self.body_collider)
            .any(|p| p.has_any_active_contact())
    }

    /// The physical value every channel of a leg measures, in [`ipc_types::Channel`] order:
    /// joint angles, joint velocities, the strain gauges' loads (derived from the foot's mean
    /// contact force over the frame through the leg's kinematics) and the ankle spring's
    /// deflection.
    pub fn channel_values(&self, leg: Leg, ankle_stiffness_n_m: f32) -> [f32; ipc_types::CHANNELS_PER_LEG] {
        let (q, qd) = self.joint_state(leg);
        let force = self.foot_force_body_filtered(leg);
        let gauge = self.kinematics[leg.index()].gauge_loads(q, force);
        let ankle = (force[2] / ankle_stiffness_n_m).max(0.0);
        [
            q[0], q[1], q[2], qd[0], qd[1], qd[2], gauge[0], gauge[1], gauge[2], ankle,
        ]
    }

    /// The kinematic model of a leg (shared with leg-proc).
    pub fn kinematics(&self, leg: Leg) -> &LegKinematics {
        &self.kinematics[leg.index()]
    }
}

/// The tangent basis rapier's contact solver uses for a contact direction `dir1` (= −normal),
/// in which `tangent_impulse` is expressed.
fn tangent_basis(dir1: Vector) -> [Vector; 2] {
    let sign = 1.0f32.copysign(dir1.z);
    let a = -1.0 / (sign + dir1.z);
    let b = dir1.x * dir1.y * a;
    let t1 = Vector::new(b, sign + dir1.y * dir1.y * a, -dir1.y);
    [t1, dir1.cross(t1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing(config: &StackConfig) -> Hexapod {
        Hexapod::new(&World::builtin_default(), config)
    }

    #[test]
    fn the_model_is_built_at_the_standing_pose_and_measures_it() {
        let config = StackConfig::default();
        let h = standing(&config);
        for leg in Leg::ALL {
            let (q, _) = h.joint_state(*leg);
            let neutral = h.kinematics(*leg).neutral_foot(&config.gait);
            let expected = h.kinematics(*leg).inverse(neutral).unwrap();
            for j in 0..3 {
                assert!((q[j] - expected[j]).abs() < 1e-4, "{leg} joint {j}");
            }
        }
    }

    #[test]
    fn unpowered_legs_collapse_and_the_body_lands_on_the_ground() {
        let config = StackConfig::default();
        let mut h = standing(&config);
        let limp = [[JointDrive::Unpowered; 3]; LEG_COUNT];
        for _ in 0..1500 {
            h.step(&limp);
        }
        assert!(h.body_touches_ground(), "body at {:?}", h.body_pose().0);
    }

    #[test]
    fn the_feet_carry_the_robots_weight_when_held_by_a_servo() {
        let config = StackConfig::default();
        let mut h = standing(&config);
        let target: [[f32; 3]; LEG_COUNT] = std::array::from_fn(|i| h.joint_state(Leg::ALL[i]).0);
        for _ in 0..1500 {
            let drives = std::array::from_fn(|i| {
                let (q, qd) = h.joint_state(Leg::ALL[i]);
                std::array::from_fn(|j| {
                    JointDrive::Duty((10.0 * (target[i][j] - q[j]) - 0.05 * qd[j]).clamp(-1.0, 1.0))
                })
            });
            h.step(&drives);
        }
        let weight: f32 = Leg::ALL.iter().map(|l| h.foot_force_world(*l).z).sum();
        assert!((weight - 2.78 * 9.81).abs() < 2.0, "feet carry {weight} N");
        assert!(!h.body_touches_ground());
        let height = h.body_pose().0[2];
        assert!(height > 0.08 && height < 0.11, "body height {height}");
    }

    /// Guards the joint limits that are solved for only near them: a joint driven flat out into
    /// its limit stops there, and every joint of every leg moves to the bit as when each limit is
    /// always solved for.
    #[test]
    fn a_limit_solved_for_only_near_it_holds_the_joint_and_changes_nothing_else() {
        let guarded = StackConfig::default();
        let mut always = StackConfig::default();
        always.body.joint_limit_guard_rad = f32::INFINITY;
        let (mut a, mut b) = (standing(&guarded), standing(&always));
        // L1's shoulder flat out one way, then the other; R2's knee free; the rest limp.
        let drives = |k: usize| -> [[JointDrive; 3]; LEG_COUNT] {
            std::array::from_fn(|i| match Leg::ALL[i] {
                Leg::L1 => [
                    JointDrive::Unpowered,
                    JointDrive::Duty(if k < 800 { 1.0 } else { -1.0 }),
                    JointDrive::Unpowered,
                ],
                Leg::R2 => [JointDrive::Unpowered, JointDrive::Unpowered, JointDrive::Sheared],
                _ => [JointDrive::Unpowered; 3],
            })
        };
        let [lo, hi] = guarded.motor.limits_rad[1];
        let (mut reached_hi, mut reached_lo) = (false, false);
        for k in 0..1600 {
            a.step(&drives(k));
            b.step(&drives(k));
            for leg in Leg::ALL {
                assert_eq!(a.joint_state(*leg), b.joint_state(*leg), "{leg} at step {k}");
            }
            let shoulder = a.joint_state(Leg::L1).0[1];
            assert!(
                shoulder > lo - 0.05 && shoulder < hi + 0.05,
                "shoulder at {shoulder} rad, step {k}"
            );
            reached_hi |= shoulder > hi - 0.05;
            reached_lo |= shoulder < lo + 0.05;
        }
        assert!(
            reached_hi && reached_lo,
            "the shoulder reached its limits: {reached_hi} {reached_lo}"
        );
    }
}
