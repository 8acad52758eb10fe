//! Leg odometry: the body's motion over the ground from its planted feet, and its turn from the
//! gyro where it is given. A foot that carries the body stays where it is on the ground, so from
//! one frame to the next the supporting feet, seen from the body, move by the inverse of the
//! body's own motion. The rigid planar motion that best maps the feet's places in this frame onto
//! their places in the last one (least squares, over every foot supporting in both) is the body's
//! step; the steps add up to its pose: heading and travel. With the gyro's turn, the rotation is
//! the gyro's and the feet give the translation that goes with it.
//!
//! The feet it is given are main-proc's planted-foot means (the mean of each foot's places since
//! it found the ground), so a frame's step carries little noise, and over a stance the steps of
//! a foot add up to the difference of two means, not of two noisy frames.

use ipc_types::LEG_COUNT;

/// The body's pose on the ground, from where walking began: x forward and y left in the start
/// heading (m), heading counter-clockwise (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl Pose {
    /// A place given in the body frame (x forward, y left, m), on the ground in this pose's frame.
    pub fn to_ground(&self, body: [f32; 2]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        let (x, y) = (body[0] as f64, body[1] as f64);
        [self.x + c * x - s * y, self.y + s * x + c * y]
    }
}

/// Leg odometry over the supporting feet.
#[derive(Debug, Clone, Default)]
pub struct LegOdometry {
    /// Each supporting foot's place (body frame x, y) in the last frame, `None` if it did not
    /// support then.
    last: [Option<[f64; 2]>; LEG_COUNT],
    pose: Pose,
}

impl LegOdometry {
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// One frame: `feet[i]` is leg i's foot place in the body frame (m) if it supports the body
    /// now, else `None`; `turn` the gyro's turn since the last frame (rad), if there is one.
    /// Returns the body's step (dx, dy in the last body frame, dheading), or `None` if fewer
    /// than two feet supported in both frames (the gyro's turn is taken then all the same).
    pub fn update(&mut self, feet: &[Option<[f32; 3]>; LEG_COUNT], turn: Option<f64>) -> Option<(f64, f64, f64)> {
        let now: [Option<[f64; 2]>; LEG_COUNT] = feet.map(|f| f.map(|f| [f[0] as f64, f[1] as f64]));
        let mut pairs = [([0.0; 2], [0.0; 2]); LEG_COUNT];
        let mut n = 0;
        for (last, now) in self.last.iter().zip(&now) {
            if let (Some(last), Some(now)) = (last, now) {
                pairs[n] = (*last, *now);
                n += 1;
            }
        }
        self.last = now;
        let Some(step) = rigid_step(&pairs[..n], turn) else {
            self.pose.heading += turn.unwrap_or(0.0);
            return None;
        };
        let (dx, dy, dh) = step;
        let (s, c) = self.pose.heading.sin_cos();
        self.pose.x += c * dx - s * dy;
        self.pose.y += s * dx + c * dy;
        self.pose.heading += dh;
        Some(step)
    }
}

/// The body's planar step from world-fixed points seen as `before` in the old body frame and
/// `after` in the new one: the rotation `dh` and translation `(dx, dy)` with
/// `before ≈ R(dh)·after + (dx, dy)`, in the least-squares sense; with `turn`, `dh` is that.
fn rigid_step(pairs: &[([f64; 2], [f64; 2])], turn: Option<f64>) -> Option<(f64, f64, f64)> {
    if pairs.len() < 2 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut bx, mut by, mut ax, mut ay) = (0.0, 0.0, 0.0, 0.0);
    for (b, a) in pairs {
        bx += b[0] / n;
        by += b[1] / n;
        ax += a[0] / n;
        ay += a[1] / n;
    }
    let (mut dot, mut cross) = (0.0, 0.0);
    for (b, a) in pairs {
        let (bx, by) = (b[0] - bx, b[1] - by);
        let (ax, ay) = (a[0] - ax, a[1] - ay);
        dot += ax * bx + ay * by;
        cross += ax * by - ay * bx;
    }
    let dh = match turn {
        Some(turn) => turn,
        None if dot.abs() + cross.abs() < 1e-12 => return None,
        None => cross.atan2(dot),
    };
    let (s, c) = dh.sin_cos();
    let dx = bx - (c * ax - s * ay);
    let dy = by - (s * ax + c * ay);
    Some((dx, dy, dh))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// World-fixed feet seen from a body at `pose`.
    fn seen_from(pose: Pose, world: &[[f64; 2]]) -> [Option<[f32; 3]>; LEG_COUNT] {
        let (s, c) = pose.heading.sin_cos();
        std::array::from_fn(|i| {
            world.get(i).map(|w| {
                let (dx, dy) = (w[0] - pose.x, w[1] - pose.y);
                [(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32, -0.09]
            })
        })
    }

    #[test]
    fn a_body_that_walks_and_turns_over_planted_feet_is_followed() {
        let world = [[0.2, 0.18], [0.0, -0.18], [-0.2, 0.18]];
        let mut odometry = LegOdometry::default();
        let mut truth = Pose::default();
        for _ in 0..100 {
            odometry.update(&seen_from(truth, &world), None);
            truth.x += 0.0005;
            truth.y += 0.0001;
            truth.heading += 0.001;
        }
        odometry.update(&seen_from(truth, &world), None);
        let p = odometry.pose();
        assert!((p.heading - truth.heading).abs() < 1e-4, "{p:?} vs {truth:?}");
        assert!(
            (p.x - truth.x).abs() < 1e-4 && (p.y - truth.y).abs() < 1e-4,
            "{p:?} vs {truth:?}"
        );
    }

    #[test]
    fn with_the_gyros_turn_the_heading_is_the_gyros_and_the_feet_give_the_travel() {
        let world = [[0.2, 0.18], [0.0, -0.18], [-0.2, 0.18]];
        let mut odometry = LegOdometry::default();
        let mut truth = Pose::default();
        let mut feet = seen_from(truth, &world);
        for k in 0..100 {
            odometry.update(&feet, Some(if k == 0 { 0.0 } else { 0.001 }));
            truth.x += 0.0005;
            truth.heading += 0.001;
            feet = seen_from(truth, &world);
        }
        odometry.update(&feet, Some(0.001));
        let p = odometry.pose();
        assert!((p.heading - truth.heading).abs() < 1e-9, "{p:?} vs {truth:?}");
        assert!((p.x - truth.x).abs() < 1e-4 && p.y.abs() < 2e-4, "{p:?} vs {truth:?}");
        // The feet alone (or none) say nothing of the turn then: the gyro's is taken.
        let before = odometry.pose().heading;
        assert_eq!(odometry.update(&[None; LEG_COUNT], Some(0.01)), None);
        assert!((odometry.pose().heading - before - 0.01).abs() < 1e-12);
    }

    #[test]
    fn one_supporting_foot_tells_nothing_and_feet_that_change_are_not_paired() {
        let mut odometry = LegOdometry::default();
        let mut feet = [None; LEG_COUNT];
        feet[0] = Some([0.2, 0.18, -0.09]);
        assert_eq!(odometry.update(&feet, None), None);
        assert_eq!(odometry.update(&feet, None), None);
        // Two feet, but the second only now: still nothing to pair.
        feet[1] = Some([0.0, -0.18, -0.09]);
        assert_eq!(odometry.update(&feet, None), None);
        let step = odometry.update(&feet, None).unwrap();
        assert!(step.0.abs() < 1e-9 && step.2.abs() < 1e-9);
    }
}
