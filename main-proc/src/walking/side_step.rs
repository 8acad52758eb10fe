//! Side-stepping a limp leg's foot clear of a known hole. A leg whose leg-proc is silent gets no
//! drive: its foot drags on the ground behind its hip, some `gait.limp_foot_track_m` from the
//! body's centre line. Where that track crosses a hole the foot drops in and catches on the far
//! wall, and the body, walking on, is held back at that corner and tips. The walk knows where
//! feet found holes (by leg odometry); while one lies ahead of a dragged foot and nearer its track
//! than `gait.limp_hole_keep_out_m`, each stance also moves the body sideways, away from the hole,
//! by up to `gait.max_side_stride_m`, until the track is clear. The body's place over its feet
//! does not change, so neither does the gait's static stability margin.

use ipc_types::{LEG_COUNT, Leg, WalkState};

use super::Walker;

/// A hole up to this far behind a limp leg's neutral foot place may still be ahead of its
/// dragged foot, which trails behind its hip (m).
const LIMP_FOOT_TRAILS_M: f64 = 0.25;

impl Walker {
    /// The legs whose leg-proc is silent (killed or hung): they get no drive, and the walk drags
    /// their feet. (A lesioned leg whose leg-proc still answers is held up.)
    pub fn set_limp_legs(&mut self, limp: [bool; LEG_COUNT]) {
        self.limp = limp;
    }

    /// The body's sideways travel per stance that takes every dragged foot's track clear of the
    /// known holes ahead of it (m, body frame, +y to the left); zero when none is near.
    pub(super) fn side_stride_clear_of_holes(&self) -> f32 {
        let p = &self.params;
        if self.state != WalkState::Walking || self.cliff.retreat_until.is_some() {
            return 0.0;
        }
        let pose = self.odometry.pose();
        let (sin, cos) = pose.heading.sin_cos();
        let keep_out = p.limp_hole_keep_out_m as f64;
        let mut wanted = 0.0f64;
        for i in (0..LEG_COUNT).filter(|&i| self.limp[i]) {
            let side = if Leg::ALL[i].is_left() { 1.0 } else { -1.0 };
            let foot = pose.to_ground([self.neutral[i][0], side * p.limp_foot_track_m]);
            for hole in self.footholds.known_holes.places() {
                let (dx, dy) = (hole[0] - foot[0], hole[1] - foot[1]);
                let ahead = dx * cos + dy * sin;
                // How far the hole lies to the left of the foot's track.
                let aside = -dx * sin + dy * cos;
                if !(-LIMP_FOOT_TRAILS_M..=p.limp_hole_ahead_m as f64).contains(&ahead) || aside.abs() >= keep_out {
                    continue;
                }
                let away = -aside.signum() * (keep_out - aside.abs());
                if away.abs() > wanted.abs() {
                    wanted = away;
                }
            }
        }
        (wanted as f32).clamp(-p.max_side_stride_m, p.max_side_stride_m)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;

    /// A walker walking on five legs, L3's leg-proc silent, its pose at the origin; and a place
    /// `ahead` of L3's neutral foot place.
    fn walking_with_l3_limp() -> (Walker, impl Fn(f64) -> f64) {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        walk_on_five_legs(&mut w, Leg::L3);
        w.state = WalkState::Walking;
        w.set_limp_legs(std::array::from_fn(|i| i == Leg::L3.index()));
        let neutral_x = w.neutral[Leg::L3.index()][0] as f64;
        (w, move |ahead| neutral_x + ahead)
    }

    #[test]
    fn a_limp_legs_foot_side_steps_away_from_a_known_hole_ahead_near_its_track() {
        let p = GaitParams::default();
        let (mut w, ahead) = walking_with_l3_limp();
        assert_eq!(w.side_stride_clear_of_holes(), 0.0, "no hole known");
        // Found by L1's foot, ahead, 3.5 cm outside the dragged foot's track: the body steps
        // right, at most the largest side stride a stance.
        w.footholds
            .known_holes
            .remember([ahead(0.1), p.limp_foot_track_m as f64 + 0.035], true);
        assert_eq!(w.side_stride_clear_of_holes(), -p.max_side_stride_m);
        w.set_limp_legs([false; LEG_COUNT]);
        assert_eq!(
            w.side_stride_clear_of_holes(),
            0.0,
            "a leg that is held up drags nothing"
        );
    }

    #[test]
    fn a_track_almost_clear_of_a_hole_side_steps_only_the_rest() {
        let p = GaitParams::default();
        let (mut w, ahead) = walking_with_l3_limp();
        let aside = p.limp_hole_keep_out_m as f64 - 0.005;
        w.footholds
            .known_holes
            .remember([ahead(0.0), p.limp_foot_track_m as f64 + aside], true);
        let rest = w.side_stride_clear_of_holes();
        assert!((rest + 0.005).abs() < 1e-4, "{rest}");
    }

    #[test]
    fn a_hole_behind_far_ahead_or_beside_another_track_takes_no_side_step() {
        let p = GaitParams::default();
        let track = p.limp_foot_track_m as f64;
        let (_, ahead) = walking_with_l3_limp();
        let holes = [
            [ahead(-0.3), track],
            [ahead(p.limp_hole_ahead_m as f64 + 0.05), track],
            [ahead(0.1), -0.18],
            [ahead(0.1), track + 0.09],
        ];
        for hole in holes {
            let (mut w, _) = walking_with_l3_limp();
            w.footholds.known_holes.remember(hole, false);
            assert_eq!(w.side_stride_clear_of_holes(), 0.0, "hole at {hole:?}");
        }
    }
}
