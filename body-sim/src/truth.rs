//! Ground truth for evaluation only (DESIGN §4): what really happened, accumulated over the run.

use ipc_types::{Finding, LEG_COUNT};
use robot_model::World;

/// How deep below the ground surface a foot must be to count as inside a hole (m).
const IN_HOLE_DEPTH_M: f32 = 0.005;

// How near a drop (a hole, the ground's edge) a foot must be for truth to agree with a walk
// finding (DESIGN §9.3). Distances are horizontal, from the foot centre, measured when body-sim
// takes the finding in (in lockstep, at the frame the finding was made on).

/// A hole finding is real within a foot radius plus this of a drop (m): a foot whose rim caught a
/// hole's edge, or that slides in from the rim, is not yet over the hole, but has found it.
pub const HOLE_FINDING_MARGIN_M: f32 = 0.015;
/// A perch finding is real within this of a drop's edge (m): a foot perched on a rim has its
/// centre over the drop or just short of it, at most about a foot diameter onto solid ground.
pub const PERCH_EDGE_M: f32 = 0.025;
/// A slip finding is real within this of a drop (m): a supporting foot that lost the ground has
/// slid over an edge, so it is over the drop or overhangs it (a foot radius) by the time it is found.
pub const SLIP_EDGE_M: f32 = 0.015;
/// A cliff finding is real if the world has a cliff and the front foot that found it is within
/// this of the edge, or beyond it (m): the foot found no ground past the edge, or stepped down on
/// its rim, while the body was still a step away from it.
pub const CLIFF_FOUND_M: f32 = 0.06;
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

/// Horizontal distance (m) from a foot centre to the ground a finding is about: the nearest drop
/// (a hole, the ground's edge) for a hole, perch or slip, the cliff edge for a cliff; 0 over it or
/// beyond it. `None` for a cliff finding in a world without a cliff.
pub fn finding_distance_m(world: &World, finding: Finding, foot_world: [f32; 3]) -> Option<f32> {
    let [x, y, _] = foot_world;
    match finding {
        Finding::Hole | Finding::Perch | Finding::Slip => Some(world.distance_to_drop(x, y)),
        Finding::Cliff => world.cliff_x().map(|edge| (edge - x).max(0.0)),
    }
}

/// How far from the ground it is about (see [`finding_distance_m`]) a finding may be and still be
/// real (m), for a foot of `foot_radius_m`.
pub fn finding_tolerance_m(finding: Finding, foot_radius_m: f32) -> f32 {
    match finding {
        Finding::Hole => foot_radius_m + HOLE_FINDING_MARGIN_M,
        Finding::Perch => PERCH_EDGE_M,
        Finding::Slip => SLIP_EDGE_M,
        Finding::Cliff => CLIFF_FOUND_M,
    }
}

/// True if ground truth agrees with `finding`, made by a foot of `foot_radius_m` whose centre is
/// at `foot_world` (m, world frame); false for a false alarm.
pub fn judge_finding(world: &World, finding: Finding, foot_world: [f32; 3], foot_radius_m: f32) -> bool {
    finding_distance_m(world, finding, foot_world).is_some_and(|d| d <= finding_tolerance_m(finding, foot_radius_m))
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

    const FOOT_RADIUS_M: f32 = 0.01;

    #[test]
    fn a_finding_over_a_hole_is_real_and_one_on_open_ground_a_false_alarm() {
        let world = World::builtin_default();
        let hole = &world.holes[0];
        let over_hole = [hole.x, hole.y, -0.02];
        let open_ground = [0.0, 0.18, 0.0];
        for kind in [Finding::Hole, Finding::Perch, Finding::Slip] {
            assert!(judge_finding(&world, kind, over_hole, FOOT_RADIUS_M), "{kind}");
            assert_eq!(finding_distance_m(&world, kind, over_hole), Some(0.0));
        }
        for kind in Finding::ALL {
            assert!(!judge_finding(&world, *kind, open_ground, FOOT_RADIUS_M), "{kind}");
        }
        // Beyond the cliff edge there is no ground either.
        let edge = world.cliff_x().unwrap();
        assert!(judge_finding(
            &world,
            Finding::Hole,
            [edge + 0.03, 0.18, -0.05],
            FOOT_RADIUS_M
        ));
    }

    #[test]
    fn each_kind_has_its_own_reach_from_the_edge() {
        let world = World::builtin_default();
        let hole = &world.holes[0];
        let rim = hole.x + 0.5 * hole.length;
        let at = |beyond_rim: f32| [rim + beyond_rim, hole.y, 0.0];
        // A hole: within a foot radius and a margin (2.5 cm).
        assert!(judge_finding(&world, Finding::Hole, at(0.02), FOOT_RADIUS_M));
        assert!(!judge_finding(&world, Finding::Hole, at(0.03), FOOT_RADIUS_M));
        // A perch: within 2.5 cm of the edge.
        assert!(judge_finding(&world, Finding::Perch, at(0.02), FOOT_RADIUS_M));
        assert!(!judge_finding(&world, Finding::Perch, at(0.035), FOOT_RADIUS_M));
        // A slip: within 1.5 cm.
        assert!(judge_finding(&world, Finding::Slip, at(0.01), FOOT_RADIUS_M));
        assert!(!judge_finding(&world, Finding::Slip, at(0.02), FOOT_RADIUS_M));
    }

    #[test]
    fn a_cliff_found_at_the_edge_is_real_and_far_from_it_or_without_one_false() {
        let world = World::builtin_default();
        let edge = world.cliff_x().unwrap();
        for x in [edge - 0.05, edge, edge + 0.04] {
            assert!(
                judge_finding(&world, Finding::Cliff, [x, 0.18, 0.0], FOOT_RADIUS_M),
                "{x}"
            );
        }
        assert!(!judge_finding(
            &world,
            Finding::Cliff,
            [edge - 0.2, 0.18, 0.0],
            FOOT_RADIUS_M
        ));
        // Over a hole, far from the edge: a hole, not a cliff.
        let hole = &world.holes[1];
        assert!(!judge_finding(
            &world,
            Finding::Cliff,
            [hole.x, hole.y, -0.02],
            FOOT_RADIUS_M
        ));
        let mut no_cliff = world.clone();
        no_cliff.ground.cliff = false;
        assert_eq!(finding_distance_m(&no_cliff, Finding::Cliff, [edge, 0.0, 0.0]), None);
        assert!(!judge_finding(
            &no_cliff,
            Finding::Cliff,
            [edge, 0.18, 0.0],
            FOOT_RADIUS_M
        ));
    }
}
