//! Ground truth for evaluation only (DESIGN §4): what really happened, accumulated over the run.

use ipc_types::LEG_COUNT;
use robot_model::World;

/// How deep below the ground surface a foot must be to count as inside a hole (m).
const IN_HOLE_DEPTH_M: f32 = 0.005;
/// A body rolled or pitched past this has fallen over (degrees).
const TIPPED_OVER_DEG: f32 = 60.0;

/// Running evaluation of the robot's behaviour.
#[derive(Debug, Clone, Default)]
pub struct TruthTracker {
    start_x: Option<f32>,
    pub distance_m: f32,
    pub max_abs_roll_deg: f32,
    pub max_abs_pitch_deg: f32,
    pub fell: bool,
    /// When the robot first fell (s).
    pub fell_at_s: Option<f64>,
    in_hole_since: [Option<f64>; LEG_COUNT],
    pub foot_in_hole: [bool; LEG_COUNT],
    pub max_foot_in_hole_s: f32,
}

impl TruthTracker {
    /// Accounts one observation at simulation time `t`.
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        world: &World,
        t: f64,
        body_x: f32,
        roll_deg: f32,
        pitch_deg: f32,
        body_on_ground: bool,
        feet: &[[f32; 3]; LEG_COUNT],
    ) {
        let start = *self.start_x.get_or_insert(body_x);
        self.distance_m = body_x - start;
        self.max_abs_roll_deg = self.max_abs_roll_deg.max(roll_deg.abs());
        self.max_abs_pitch_deg = self.max_abs_pitch_deg.max(pitch_deg.abs());
        if body_on_ground || roll_deg.abs() > TIPPED_OVER_DEG || pitch_deg.abs() > TIPPED_OVER_DEG {
            self.fell = true;
            self.fell_at_s.get_or_insert(t);
        }
        for (i, foot) in feet.iter().enumerate() {
            let inside = foot[2] < -IN_HOLE_DEPTH_M && world.is_hole(foot[0], foot[1]);
            self.foot_in_hole[i] = inside;
            match (inside, self.in_hole_since[i]) {
                (true, None) => self.in_hole_since[i] = Some(t),
                (true, Some(since)) => self.max_foot_in_hole_s = self.max_foot_in_hole_s.max((t - since) as f32),
                (false, _) => self.in_hole_since[i] = None,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_foot_in_a_hole_is_timed_and_a_body_on_the_ground_has_fallen() {
        let world = World::builtin_default();
        let hole = &world.holes[0];
        let mut t = TruthTracker::default();
        let mut feet = [[0.0, 0.18, 0.0]; LEG_COUNT];
        t.observe(&world, 0.0, 0.0, 0.0, 0.0, false, &feet);
        feet[0] = [hole.x, hole.y, -0.02];
        t.observe(&world, 1.0, 0.1, 2.0, -3.0, false, &feet);
        t.observe(&world, 1.5, 0.2, 1.0, 1.0, false, &feet);
        assert!(t.foot_in_hole[0]);
        assert!((t.max_foot_in_hole_s - 0.5).abs() < 1e-6);
        assert!((t.distance_m - 0.2).abs() < 1e-6 && t.max_abs_pitch_deg == 3.0 && !t.fell);
        t.observe(&world, 2.0, 0.2, 1.0, 1.0, true, &feet);
        assert!(t.fell);
    }
}
