//! The foot trajectory of each step phase (lift, swing, step-down, stance), as main-proc
//! commands them: main-proc says which phase and how far through it; the leg decides the path.
//!
//! - lift: straight up from where the foot was, to the lift height;
//! - swing: forward through the air to the foothold, once the foot is out of any hole it was
//!   in (a foot that swings while still below the ground's level catches on the hole's wall);
//! - step-down: down at a constant speed until the ground-contact virtual sensor says contact
//!   (then the command holds, pressing), or until the probe depth (a hole);
//! - stance: the planted foot, held where it landed, moves back at the stride rate, which
//!   propels the body.

use ipc_types::StepPhase;
use ipc_types::msg::LegCommand;
use robot_model::config::GaitParams;
use robot_model::kinematics::Vec3;

/// Swing progress by which a foot starts its horizontal travel even if it is not yet clear.
const CLIMB_OUT_BY: f32 = 0.4;
/// A swing that begins with the foot planted (no lift before it: the walk caught the body with
/// this foot and goes on with its step) moves the foot forward only once it is this part of the
/// lift height above the ground: taken at once, the foot would drag along the ground.
const CLEAR_OF_GROUND: f32 = 0.5;
/// Swing progress from which the foot comes down toward the ground.
const SWING_LOWERS_FROM: f32 = 0.7;

fn smoothstep(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// One leg's foot trajectory generator.
#[derive(Debug, Clone)]
pub struct FootTrajectory {
    params: GaitParams,
    neutral: Vec3,
    phase: StepPhase,
    target: Vec3,
    /// Where the foot was when the current phase began.
    phase_start: Vec3,
    /// Simulation time the current phase began (s).
    phase_start_s: f64,
    /// Stance: progress at which the stance began, and at the last update (the sweep moves the
    /// foot by the stride times the progress made, so a change of stride changes only its speed).
    stance_start_progress: f32,
    stance_last_progress: f32,
    /// Step-down: the foot height at which contact was found; the command then presses the
    /// stance preload below it, so the foot takes load.
    contact_z: Option<f32>,
    /// Swing: the progress at which the sensed foot was first above the stance height (the
    /// horizontal travel starts there).
    cleared_at: Option<f32>,
    /// Swing: it began with the foot planted, not lifted ([`CLEAR_OF_GROUND`]).
    swing_from_ground: bool,
    /// The body's place over the feet last commanded (`LegCommand::foot_shift_m`): a change
    /// moves a planted foot by as much.
    foot_shift: [f32; 2],
    /// The gait epoch last commanded: a stance goes on from where the foot stands when it changes.
    gait_epoch: u8,
    /// Held while main-proc is silent ([`FootTrajectory::hold`]); the next command starts its
    /// phase afresh from where the foot is.
    held: bool,
    /// The step-down probes, or has probed, compliantly (a ground-contact sensor is broken): the
    /// servo lets the foot lag its command, so the ground is where the foot is sensed, not where
    /// it was sent.
    compliant_step_down: bool,
}

impl FootTrajectory {
    /// Starts standing, foot at its neutral place.
    pub fn new(params: GaitParams, neutral: Vec3) -> Self {
        FootTrajectory {
            params,
            neutral,
            phase: StepPhase::Stance,
            target: neutral,
            phase_start: neutral,
            phase_start_s: 0.0,
            stance_start_progress: 0.0,
            stance_last_progress: 0.0,
            contact_z: None,
            cleared_at: None,
            swing_from_ground: false,
            foot_shift: [0.0, 0.0],
            gait_epoch: 0,
            held: false,
            compliant_step_down: false,
        }
    }

    /// Whether the step-down is servoed compliantly now (see `LegController`'s
    /// reconfiguration). Once it was in a step-down, it counts as compliant to its end: a
    /// sensor declared working again does not bring the foot up to its command.
    pub fn set_compliant_step_down(&mut self, compliant: bool) {
        let latched = self.phase == StepPhase::StepDown && self.compliant_step_down;
        self.compliant_step_down = compliant || latched;
    }

    /// The foot height at which a step-down with the sensed foot at `foot` found the ground. A
    /// compliant probe's command runs on below the foot the ground has stopped (by 25 mm at the
    /// probe depth): pressing the preload below the command would drive the planted foot that
    /// far into the ground once the stance servo stiffens, lifting the body's corner off the
    /// other feet. A stiff one's foot is where it was sent, and the command is the less noisy.
    fn touched_at(&self, foot: Vec3) -> f32 {
        if self.compliant_step_down {
            self.target[2].max(foot[2])
        } else {
            self.target[2]
        }
    }

    pub fn phase(&self) -> StepPhase {
        self.phase
    }

    /// The current foot target (body frame).
    pub fn target(&self) -> Vec3 {
        self.target
    }

    /// The foot's height in stance (body frame, m): where the ground is expected.
    pub fn stance_z(&self) -> f32 {
        self.params.stance_z_m
    }

    /// The deepest the foot goes in step-down before the leg concludes it is over a hole.
    pub fn lowest_z(&self) -> f32 {
        self.params.stance_z_m - self.params.hole_probe_depth_m
    }

    /// True once the step-down command has reached the probe depth.
    pub fn probe_at_bottom(&self) -> bool {
        self.phase == StepPhase::StepDown && self.target[2] <= self.lowest_z() + 1e-5
    }

    /// Advances to `now_s` with no gait to follow (main-proc is silent; `last` is its last
    /// command): a foot in the air comes straight down where it is until it finds the ground
    /// (`ground_contact`) or the probe depth, and then stands; a planted foot stays where it is.
    /// A lesioned leg stays up. The robot stands on all its feet until the gait comes back.
    /// `foot` is the sensed foot (body frame).
    pub fn hold(&mut self, last: &LegCommand, now_s: f64, ground_contact: bool, foot: Vec3) -> Vec3 {
        if last.lesioned != 0 {
            return self.target;
        }
        if !self.held {
            self.held = true;
            if matches!(self.phase, StepPhase::Lift | StepPhase::Swing) {
                self.phase = StepPhase::StepDown;
                self.phase_start = self.target;
                self.phase_start_s = now_s;
                self.contact_z = None;
            }
        }
        if self.phase == StepPhase::StepDown {
            let p = &self.params;
            if ground_contact {
                // Planted: it stands, pressing the stance preload below where it touched.
                self.phase = StepPhase::Stance;
                self.target[2] = self.contact_z.unwrap_or_else(|| self.touched_at(foot)) - p.stance_preload_m;
                self.phase_start = self.target;
                self.phase_start_s = now_s;
            } else {
                let elapsed = (now_s - self.phase_start_s) as f32;
                self.target[2] = (self.phase_start[2] - p.step_down_speed_m_s * elapsed).max(self.lowest_z());
            }
        }
        self.target
    }

    fn foothold_x(&self, cmd: &LegCommand) -> f32 {
        self.neutral[0]
            + self
                .params
                .step_landing_dx(cmd.stride, cmd.foothold_dx, cmd.foot_shift_m[0])
    }

    /// The foot's place sideways for a step (body frame): half a side stride to that side.
    fn foothold_y(&self, cmd: &LegCommand) -> f32 {
        self.neutral[1] + cmd.foot_shift_m[1] + 0.5 * cmd.side_stride
    }

    /// Advances to `now_s` under command `cmd`; `ground_contact` is the leg's current
    /// ground-contact decision and `foot` the sensed foot position (body frame). Returns the new
    /// foot target.
    pub fn update(&mut self, cmd: &LegCommand, now_s: f64, ground_contact: bool, foot: Vec3) -> Vec3 {
        let phase = StepPhase::from_index(cmd.phase as usize).unwrap_or(StepPhase::Stance);
        // A stance progress that drops is a new stance that began without a phase change (the
        // gait restarted from a standstill): it starts from where the foot is held now.
        // So is a stance whose gait changed: the leg's place in the new gait is another progress.
        let stance_restarts = phase == StepPhase::Stance
            && self.phase == StepPhase::Stance
            && (cmd.progress < self.stance_last_progress || cmd.gait_epoch != self.gait_epoch);
        self.gait_epoch = cmd.gait_epoch;
        let shift = [
            cmd.foot_shift_m[0] - self.foot_shift[0],
            cmd.foot_shift_m[1] - self.foot_shift[1],
        ];
        self.foot_shift = cmd.foot_shift_m;
        // After a hold the foot is not where the phase left it: the phase starts afresh.
        let resumed = std::mem::take(&mut self.held);
        if phase != self.phase || stance_restarts || resumed {
            self.phase_start = self.target;
            if phase != self.phase && phase == StepPhase::Stance {
                // A planted foot is held where it stands: pulling it to where it was meant to
                // land would push the supporting feet against each other.
                self.phase_start[0] = foot[0];
                self.phase_start[1] = foot[1];
                self.target = self.phase_start;
            }
            self.swing_from_ground = phase == StepPhase::Swing && self.phase == StepPhase::Stance;
            self.phase = phase;
            self.phase_start_s = now_s;
            self.stance_start_progress = cmd.progress;
            self.stance_last_progress = cmd.progress;
            self.contact_z = None;
            self.cleared_at = None;
        }
        let p = &self.params;
        let top = p.stance_z_m + p.lift_height_m;
        let start = self.phase_start;
        if cmd.lesioned != 0 {
            self.target = [self.neutral[0], self.neutral[1], top + 0.5 * p.lift_height_m];
            return self.target;
        }
        self.target = match phase {
            StepPhase::Lift => [start[0], start[1], lerp(start[2], top, smoothstep(cmd.progress))],
            StepPhase::Swing => {
                // A foot that cannot get clear (the body tilted into the hole with it) swings
                // anyway once the rise of the swing is over.
                let cleared = if self.swing_from_ground {
                    foot[2] >= p.stance_z_m + CLEAR_OF_GROUND * p.lift_height_m
                } else {
                    foot[2] >= p.stance_z_m || cmd.progress >= CLIMB_OUT_BY
                };
                if self.cleared_at.is_none() && cleared {
                    self.cleared_at = Some(cmd.progress.min(0.9));
                }
                let s = match self.cleared_at {
                    Some(p0) => smoothstep((cmd.progress - p0) / (1.0 - p0)),
                    None => 0.0,
                };
                // Up to the lift height, then, over the swing's last part, down to just above the
                // ground, so that the step-down finds it early in its time.
                let rise = smoothstep(cmd.progress / 0.2);
                let lower = smoothstep((cmd.progress - SWING_LOWERS_FROM) / (1.0 - SWING_LOWERS_FROM));
                let z = lerp(lerp(start[2], top, rise), p.stance_z_m + p.swing_end_height_m, lower);
                [
                    lerp(start[0], self.foothold_x(cmd), s),
                    lerp(start[1], self.foothold_y(cmd), s),
                    z,
                ]
            }
            StepPhase::StepDown => {
                let x = self.foothold_x(cmd);
                if ground_contact && self.contact_z.is_none() {
                    self.contact_z = Some(self.touched_at(foot));
                }
                let z = match self.contact_z {
                    Some(z) => z - p.stance_preload_m,
                    None => {
                        let elapsed = (now_s - self.phase_start_s) as f32;
                        (start[2] - p.step_down_speed_m_s * elapsed).max(self.lowest_z())
                    }
                };
                [x, self.foothold_y(cmd), z]
            }
            StepPhase::Stance => {
                let advance = (cmd.progress - self.stance_last_progress).max(0.0);
                let step = cmd.stride * advance;
                self.stance_last_progress = cmd.progress;
                // The body moving over its feet moves each planted foot the same way; so does a
                // side step.
                self.phase_start[1] += shift[1] - cmd.side_stride * advance;
                let start = self.phase_start;
                let x = (self.target[0] - step + shift[0])
                    .clamp(self.neutral[0] - p.max_foot_dx_m, self.neutral[0] + p.max_foot_dx_m);
                let settle = smoothstep((cmd.progress - self.stance_start_progress) / 0.3);
                let settle = if cmd.stride == 0.0 { 1.0 } else { settle };
                let z = lerp(start[2], p.stance_z_m - p.stance_preload_m, settle);
                [x, start[1], z]
            }
        };
        self.target
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sensed foot at height `z`, at no particular place.
    fn z(z: f32) -> Vec3 {
        [0.0, 0.0, z]
    }

    fn cmd(phase: StepPhase, progress: f32) -> LegCommand {
        LegCommand {
            phase: phase as u8,
            progress,
            stride: 0.05,
            ..Default::default()
        }
    }

    #[test]
    fn a_step_lifts_swings_forward_steps_down_and_then_sweeps_back_in_stance() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        let lifted = t.update(&cmd(StepPhase::Lift, 1.0), 0.1, false, z(0.0));
        assert!((lifted[2] - (params.stance_z_m + params.lift_height_m)).abs() < 1e-6);
        t.update(&cmd(StepPhase::Swing, 0.0), 0.1, false, z(0.0));
        let swung = t.update(&cmd(StepPhase::Swing, 1.0), 0.35, false, z(0.0));
        assert!((swung[0] - (neutral[0] + 0.025)).abs() < 1e-6);
        t.update(&cmd(StepPhase::StepDown, 0.0), 0.35, false, z(0.0));
        let down = t.update(&cmd(StepPhase::StepDown, 0.5), 0.40, false, z(0.0));
        assert!(down[2] < swung[2]);
        // Contact: the command stops descending and presses the preload below the contact height.
        let touch = t.target()[2];
        let held = t.update(&cmd(StepPhase::StepDown, 0.6), 0.42, true, z(0.0));
        let still = t.update(&cmd(StepPhase::StepDown, 0.9), 0.48, false, z(0.0));
        assert!((held[2] - (touch - params.stance_preload_m)).abs() < 1e-6);
        assert_eq!(held[2], still[2]);
        let landed = t.target();
        t.update(&cmd(StepPhase::Stance, 0.0), 0.5, true, landed);
        let end = t.update(&cmd(StepPhase::Stance, 1.0), 1.0, true, z(0.0));
        assert!((end[0] - (neutral[0] - 0.025)).abs() < 1e-5, "{end:?}");
    }

    #[test]
    fn without_a_gait_a_foot_in_the_air_comes_straight_down_and_a_planted_one_stays() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.update(&cmd(StepPhase::Lift, 1.0), 0.1, false, z(0.0));
        let last = cmd(StepPhase::Swing, 0.5);
        let mid = t.update(&last, 0.2, false, [0.0, 0.0, params.stance_z_m + 0.01]);
        // main-proc falls silent: down where it is, not on to the foothold.
        let first = t.hold(&last, 0.25, false, z(0.0));
        let lower = t.hold(&last, 0.30, false, z(0.0));
        assert_eq!(t.phase(), StepPhase::StepDown);
        assert_eq!([lower[0], lower[1]], [mid[0], mid[1]]);
        assert!(lower[2] < first[2] && first[2] <= mid[2], "{mid:?} {first:?} {lower:?}");
        let touch = t.target()[2];
        let stood = t.hold(&last, 0.32, true, z(0.0));
        assert_eq!(t.phase(), StepPhase::Stance);
        assert!((stood[2] - (touch - params.stance_preload_m)).abs() < 1e-6);
        assert_eq!(
            t.hold(&last, 2.0, false, z(0.0)),
            stood,
            "it stands, whatever the contact says"
        );
        // The gait comes back: its stance starts from where the foot stands.
        let resumed = t.update(&cmd(StepPhase::Stance, 0.8), 2.005, true, stood);
        assert!((resumed[0] - stood[0]).abs() < 1e-6, "{stood:?} {resumed:?}");
        // A planted foot is held; a lesioned leg stays up.
        let planted = t.hold(&cmd(StepPhase::Stance, 0.9), 2.1, true, z(0.0));
        assert_eq!(t.hold(&cmd(StepPhase::Stance, 0.9), 2.5, false, z(0.0)), planted);
        let mut up = FootTrajectory::new(params.clone(), neutral);
        let lesioned = LegCommand {
            lesioned: 1,
            ..cmd(StepPhase::Swing, 0.5)
        };
        let held_up = up.update(&lesioned, 0.1, false, z(0.0));
        assert_eq!(up.hold(&lesioned, 1.0, false, z(0.0)), held_up);
    }

    #[test]
    fn a_swing_can_end_low_so_that_the_step_down_starts_near_the_ground() {
        let params = GaitParams {
            swing_end_height_m: 0.01,
            ..GaitParams::default()
        };
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.update(&cmd(StepPhase::Lift, 1.0), 0.1, false, z(0.0));
        let mid = t.update(&cmd(StepPhase::Swing, 0.5), 0.2, false, z(0.0));
        assert!(
            (mid[2] - (params.stance_z_m + params.lift_height_m)).abs() < 1e-6,
            "clear at mid-swing"
        );
        let end = t.update(&cmd(StepPhase::Swing, 1.0), 0.35, false, z(0.0));
        assert!((end[2] - (params.stance_z_m + 0.01)).abs() < 1e-6, "{end:?}");
    }

    #[test]
    fn a_side_stride_lands_the_step_half_of_it_to_that_side_and_sweeps_the_planted_foot_back_across() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        let side = |phase, progress| LegCommand {
            side_stride: -0.012,
            ..cmd(phase, progress)
        };
        t.update(&side(StepPhase::Lift, 1.0), 0.1, false, z(0.0));
        t.update(&side(StepPhase::Swing, 0.0), 0.1, false, z(0.0));
        let swung = t.update(&side(StepPhase::Swing, 1.0), 0.35, false, z(0.0));
        assert!((swung[1] - (neutral[1] - 0.006)).abs() < 1e-6, "{swung:?}");
        let landed = t.update(&side(StepPhase::StepDown, 0.5), 0.40, true, z(0.0));
        assert!((landed[1] - swung[1]).abs() < 1e-6);
        t.update(&side(StepPhase::Stance, 0.0), 0.5, true, landed);
        let end = t.update(&side(StepPhase::Stance, 1.0), 1.0, true, z(0.0));
        // The body moved 12 mm to the right over it.
        assert!((end[1] - (neutral[1] + 0.006)).abs() < 1e-5, "{end:?}");
    }

    #[test]
    fn a_change_of_stride_in_stance_changes_the_sweeps_speed_not_the_foots_place() {
        let params = GaitParams::default();
        let mut t = FootTrajectory::new(params.clone(), [0.13, 0.18, params.stance_z_m]);
        let standing = t.target();
        t.update(&cmd(StepPhase::Stance, 0.0), 0.0, true, standing);
        let half = t.update(&cmd(StepPhase::Stance, 0.5), 0.25, true, z(0.0));
        let back = LegCommand {
            stride: -0.05,
            ..cmd(StepPhase::Stance, 0.5)
        };
        let same = t.update(&back, 0.26, true, z(0.0));
        assert!((same[0] - half[0]).abs() < 1e-6, "no jump: {half:?} {same:?}");
        let later = t.update(&LegCommand { progress: 0.7, ..back }, 0.35, true, z(0.0));
        assert!(later[0] > same[0], "now the foot sweeps forwards");
    }

    #[test]
    fn a_foot_in_a_hole_climbs_out_before_it_swings() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        let in_hole = params.stance_z_m - 0.02;
        t.update(&cmd(StepPhase::Lift, 1.0), 0.1, false, z(in_hole));
        let start_x = t.target()[0];
        let held = t.update(&cmd(StepPhase::Swing, 0.5), 0.2, false, z(in_hole));
        assert_eq!(
            held[0], start_x,
            "no horizontal travel while the foot is below the ground's level"
        );
        t.update(&cmd(StepPhase::Swing, 0.6), 0.25, false, z(params.stance_z_m + 0.01));
        let end = t.update(&cmd(StepPhase::Swing, 1.0), 0.35, false, z(params.stance_z_m + 0.03));
        assert!(
            (end[0] - (neutral[0] + 0.025)).abs() < 1e-6,
            "then it swings all the way: {end:?}"
        );
    }

    #[test]
    fn a_swing_that_begins_with_the_foot_planted_lifts_it_clear_before_moving_it_forward() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        let planted = params.stance_z_m - params.stance_preload_m;
        t.update(&cmd(StepPhase::Stance, 0.0), 0.0, true, z(planted));
        let start_x = t.target()[0];
        // The step goes on mid-swing (the walk caught the body with this foot).
        let at_once = t.update(&cmd(StepPhase::Swing, 0.5), 0.1, true, z(planted));
        assert_eq!(
            at_once[0], start_x,
            "no horizontal travel while the foot is on the ground"
        );
        assert!(at_once[2] > params.stance_z_m, "it rises: {at_once:?}");
        let low = t.update(&cmd(StepPhase::Swing, 0.55), 0.12, false, z(params.stance_z_m + 0.005));
        assert_eq!(low[0], start_x, "nor a few millimetres above it");
        t.update(&cmd(StepPhase::Swing, 0.6), 0.14, false, z(params.stance_z_m + 0.02));
        let end = t.update(&cmd(StepPhase::Swing, 1.0), 0.3, false, z(params.stance_z_m + 0.03));
        assert!(
            (end[0] - (neutral[0] + 0.025)).abs() < 1e-6,
            "clear of the ground, it swings all the way: {end:?}"
        );
    }

    #[test]
    fn a_stance_that_restarts_from_a_standstill_neither_jumps_nor_stalls() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.update(&cmd(StepPhase::Stance, 0.0), 0.0, true, neutral);
        let held = t.update(&cmd(StepPhase::Stance, 0.6), 1.0, true, neutral);
        let again = t.update(&cmd(StepPhase::Stance, 0.0), 1.1, true, neutral);
        assert!((0..3).all(|i| (again[i] - held[i]).abs() < 1e-6), "{held:?} {again:?}");
        let swept = t.update(&cmd(StepPhase::Stance, 0.5), 1.35, true, neutral);
        assert!(
            (swept[0] - (held[0] - 0.025)).abs() < 1e-5,
            "the sweep goes on: {swept:?}"
        );
    }

    #[test]
    fn a_stance_whose_gait_changes_goes_on_from_where_the_foot_stands() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.update(&cmd(StepPhase::Stance, 0.0), 0.0, true, neutral);
        let held = t.update(&cmd(StepPhase::Stance, 0.3), 0.3, true, neutral);
        // The new gait puts the leg at 0.8 of its stance, and moves the body over the feet.
        let new_gait = LegCommand {
            gait_epoch: 1,
            foot_shift_m: [0.0, 0.02],
            ..cmd(StepPhase::Stance, 0.8)
        };
        let after = t.update(&new_gait, 0.305, true, neutral);
        assert!(
            (after[0] - held[0]).abs() < 1e-6,
            "no jump fore-aft: {held:?} {after:?}"
        );
        assert!(
            (after[1] - (held[1] + 0.02)).abs() < 1e-6,
            "the planted foot moves with the shift"
        );
        let swept = t.update(
            &LegCommand {
                progress: 0.9,
                ..new_gait
            },
            0.4,
            true,
            neutral,
        );
        assert!((swept[0] - (held[0] - 0.005)).abs() < 1e-5, "then it sweeps: {swept:?}");
    }

    #[test]
    fn a_stance_holds_the_foot_where_it_landed() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.update(&cmd(StepPhase::StepDown, 0.0), 0.0, true, neutral);
        let landed = [0.157, 0.184, params.stance_z_m];
        let held = t.update(&cmd(StepPhase::Stance, 0.0), 0.1, true, landed);
        assert!(
            (held[0] - landed[0]).abs() < 1e-6 && (held[1] - landed[1]).abs() < 1e-6,
            "{held:?}"
        );
    }

    #[test]
    fn a_compliant_step_down_presses_the_preload_below_where_the_foot_stopped_not_below_its_command() {
        let params = GaitParams::default();
        let neutral = [0.13, 0.18, params.stance_z_m + 0.03];
        let mut t = FootTrajectory::new(params.clone(), neutral);
        t.set_compliant_step_down(true);
        t.update(&cmd(StepPhase::StepDown, 0.0), 0.0, false, z(0.0));
        // The command has run down to the probe depth; the ground stopped the foot at the
        // stance height.
        let ground = params.stance_z_m;
        let sent = t.update(&cmd(StepPhase::StepDown, 1.0), 1.0, false, z(ground));
        assert!(sent[2] < ground - 0.02, "{sent:?}");
        // (A sensor declared working again in the step-down's last frame changes nothing.)
        t.set_compliant_step_down(false);
        let held = t.update(&cmd(StepPhase::StepDown, 1.0), 1.01, true, z(ground));
        assert!((held[2] - (ground - params.stance_preload_m)).abs() < 1e-6, "{held:?}");
        // So does a foot that comes down while main-proc is silent.
        let mut silent = FootTrajectory::new(params.clone(), neutral);
        silent.set_compliant_step_down(true);
        let last = cmd(StepPhase::Swing, 0.5);
        silent.update(&last, 0.0, false, z(0.0));
        silent.hold(&last, 0.1, false, z(ground));
        let sent = silent.hold(&last, 1.0, false, z(ground));
        assert!(sent[2] < ground - 0.02, "{sent:?}");
        let stood = silent.hold(&last, 1.01, true, z(ground));
        assert!(
            (stood[2] - (ground - params.stance_preload_m)).abs() < 1e-6,
            "{stood:?}"
        );
        // A stiff step-down's foot is where it was sent: the command is the contact height.
        let mut stiff = FootTrajectory::new(params.clone(), neutral);
        stiff.update(&cmd(StepPhase::StepDown, 0.0), 0.0, false, z(0.0));
        let sent = stiff.update(&cmd(StepPhase::StepDown, 1.0), 1.0, false, z(ground));
        let held = stiff.update(&cmd(StepPhase::StepDown, 1.0), 1.01, true, z(ground));
        assert!((held[2] - (sent[2] - params.stance_preload_m)).abs() < 1e-6, "{held:?}");
    }

    #[test]
    fn without_contact_the_step_down_stops_at_the_probe_depth() {
        let params = GaitParams::default();
        let mut t = FootTrajectory::new(params.clone(), [0.0, 0.18, params.stance_z_m]);
        t.update(&cmd(StepPhase::StepDown, 0.0), 0.0, false, z(0.0));
        let bottom = t.update(&cmd(StepPhase::StepDown, 1.0), 1.0, false, z(0.0));
        assert!((bottom[2] - t.lowest_z()).abs() < 1e-6);
        assert!(t.probe_at_bottom());
    }
}
