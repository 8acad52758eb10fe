//! Changing the gait at a safe moment (DESIGN §7, paper §7.5.3: the lesion behaviour adopts a
//! gait that is stable without the damaged leg; §7.5.4: a retried leg is used again).
//!
//! A change goes through these stages:
//!
//! 1. **To a safe moment**: the old gait walks on to its next touch-down, and the clock holds
//!    there until every leg that stays has landed: every foot is down.
//! 2. **Putting down** a leg that comes back (a retry): it takes a whole step from where it was held up (its joints seen to follow their commands in the air),
//!    until it has ground contact.
//! 3. **Shifting**: the body moves over its planted feet to the new gait's place.
//!
//! Then the new gait starts a fresh step cycle, and a leg that leaves it is held up.

use ipc_types::LEG_COUNT;

use crate::gait::{Gait, Point};

/// Where a gait change is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stage {
    /// Walking on to the step-cycle clock value `stop_at`, where a leg touches down.
    ToSafeMoment { stop_at: f64 },
    /// Leg `leg` steps down into the walk, since `since_s`.
    PuttingDown { leg: usize, since_s: f64 },
    /// The body moves over the feet from the place `from`, since `since_s`.
    Shifting { since_s: f64, from: Point },
}

/// A gait change under way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitChange {
    /// The legs the new gait walks on.
    pub usable: [bool; LEG_COUNT],
    /// The new gait; `None`: no statically stable gait walks on those legs, the robot stands.
    pub target: Option<Gait>,
    pub stage: Stage,
}

impl GaitChange {
    /// The stage after the safe moment (or after a leg was put down): the next leg of `usable`
    /// that the walk does not use yet is put down, else the body shifts from `shift`.
    pub fn next_stage(usable: &[bool; LEG_COUNT], in_walk: &[bool; LEG_COUNT], shift: Point, now_s: f64) -> Stage {
        match (0..LEG_COUNT).find(|&i| usable[i] && !in_walk[i]) {
            Some(leg) => Stage::PuttingDown { leg, since_s: now_s },
            None => Stage::Shifting {
                since_s: now_s,
                from: shift,
            },
        }
    }

    /// The body's place over its feet at `now_s` while shifting for `shift_s` seconds to the
    /// target's place (the origin for a stand), and whether the shift is done.
    pub fn body_shift(&self, now_s: f64, shift_s: f32) -> Option<(Point, bool)> {
        let Stage::Shifting { since_s, from } = self.stage else {
            return None;
        };
        let to = self.target.map_or([0.0, 0.0], |g| g.foot_shift_m);
        let u = if shift_s > 0.0 {
            ((now_s - since_s) / shift_s as f64).clamp(0.0, 1.0) as f32
        } else {
            1.0
        };
        // Smooth at both ends: the feet start and stop without a jerk.
        let s = u * u * (3.0 - 2.0 * u);
        let at = [from[0] + (to[0] - from[0]) * s, from[1] + (to[1] - from[1]) * s];
        Some((at, u >= 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leg_coming_back_is_put_down_before_the_body_shifts() {
        let usable = [true; LEG_COUNT];
        let mut in_walk = [true; LEG_COUNT];
        in_walk[2] = false;
        assert_eq!(
            GaitChange::next_stage(&usable, &in_walk, [0.0, 0.0], 3.0),
            Stage::PuttingDown { leg: 2, since_s: 3.0 }
        );
        assert!(matches!(
            GaitChange::next_stage(&usable, &usable, [0.01, 0.0], 3.0),
            Stage::Shifting { from: [0.01, 0.0], .. }
        ));
    }

    #[test]
    fn the_body_shifts_smoothly_to_the_new_place_in_its_time() {
        let change = GaitChange {
            usable: [true; LEG_COUNT],
            target: None,
            stage: Stage::Shifting {
                since_s: 1.0,
                from: [0.02, -0.02],
            },
        };
        let (start, done) = change.body_shift(1.0, 0.5).unwrap();
        assert_eq!((start, done), ([0.02, -0.02], false));
        let (mid, _) = change.body_shift(1.25, 0.5).unwrap();
        assert!((mid[0] - 0.01).abs() < 1e-6 && (mid[1] + 0.01).abs() < 1e-6);
        let (end, done) = change.body_shift(1.6, 0.5).unwrap();
        assert_eq!((end, done), ([0.0, 0.0], true));
    }
}
