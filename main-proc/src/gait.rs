//! The gait as a parameter (paper §6: one walking behaviour whose gait changes by a parameter,
//! not a switch among hard-coded gaits).
//!
//! A gait is a duty factor β (the fraction of the step cycle a leg spends in stance), a phase
//! offset per leg, a step cycle and stride, and where the body stands over its feet. With all six
//! legs: the tripod (L1 R2 L3 against R1 L2 R3). With fewer usable legs (a lesion): the legs take
//! turns in as few slots of the cycle as keep the robot statically stable, with the tripod's
//! swing time and landing time, and the slots of the legs and the body's place over the feet
//! chosen for the largest static stability margin: the smallest distance, over the cycle, of the
//! body's centre from the nearest edge of the support polygon at the nominal foot places. With
//! three legs, or no gait with a margin of `gait.min_stability_margin_m`, the robot stands.

use ipc_types::{LEG_COUNT, Leg};
use robot_model::config::{BodyGeometry, GaitParams};
use robot_model::kinematics::LegKinematics;

/// A horizontal point in the body frame (m).
pub type Point = [f32; 2];

/// Phase offsets, duty factor, step cycle, stride and body place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Fraction of the cycle each leg is in stance.
    pub duty_factor: f32,
    /// Per leg: where in the cycle its swing begins (0..1).
    pub phase_offset: [f32; LEG_COUNT],
    /// Per leg: true if the leg takes part.
    pub usable: [bool; LEG_COUNT],
    /// The step cycle (s).
    pub cycle_s: f32,
    /// Fore-aft travel of a foot during a stance (m).
    pub stride_m: f32,
    /// Every foot place is offset by this from its neutral place (m, fore-aft and sideways): the
    /// body stands that much the other way over its feet.
    pub foot_shift_m: Point,
    /// The smallest static stability margin over the cycle at the nominal foot places (m).
    pub stability_margin_m: f32,
}

/// One leg's foothold offset from the gait's, for the stability margin of a step clear of a
/// known hole.
#[derive(Debug, Clone, Copy)]
struct SteppedFoot {
    leg: usize,
    foothold_dx: f32,
    reach_m: f32,
}

/// Samples of the cycle the stability margin is judged at.
const MARGIN_SAMPLES: usize = 40;
/// Grid step of the body shifts tried (m).
const SHIFT_STEP_M: f32 = 0.005;

impl Gait {
    /// Every leg takes part (the tripod, or a gait of all six).
    pub fn on_every_leg(&self) -> bool {
        self.usable.iter().all(|u| *u)
    }

    /// The six-legged tripod.
    pub fn tripod(params: &GaitParams, neutral: &[Point; LEG_COUNT]) -> Self {
        let mut phase_offset = [0.0; LEG_COUNT];
        for (i, offset) in phase_offset.iter_mut().enumerate() {
            // R1, L2 and R3 (indices 3, 1, 5) against L1, R2 and L3.
            *offset = if matches!(i, 1 | 3 | 5) { 0.5 } else { 0.0 };
        }
        let mut gait = Gait {
            duty_factor: params.tripod_duty_factor,
            phase_offset,
            usable: [true; LEG_COUNT],
            cycle_s: params.cycle_s,
            stride_m: params.stride_m,
            foot_shift_m: [0.0, 0.0],
            stability_margin_m: 0.0,
        };
        gait.stability_margin_m = gait.stability_margin(neutral);
        gait
    }

    /// The gait for a set of usable legs, or `None` if no statically stable one walks on them.
    ///
    /// Fewer than six legs take turns in `k` slots of the cycle (the legs of a slot swing
    /// together), each slot the tripod's swing time plus `gait.fewer_legs_landing_s` for the
    /// landing before the next slot lifts. The fewest slots (the fastest gait) whose best
    /// assignment of legs to slots and body shift keeps `gait.min_stability_margin_m` is taken.
    ///
    /// The robot is left-right symmetric: of a set of legs and its mirror image, the one whose
    /// legs come first in `Leg::ALL`'s order is planned, and the other walks its mirror image
    /// (equally good gaits differ by which search finds first, and must not differ by side).
    pub fn for_legs(usable: [bool; LEG_COUNT], params: &GaitParams, neutral: &[Point; LEG_COUNT]) -> Option<Self> {
        let mirrored = mirror(usable);
        if leg_bits(mirrored) < leg_bits(usable) && is_mirror_image(neutral) {
            return Self::plan(mirrored, params, neutral).map(|g| g.mirrored());
        }
        Self::plan(usable, params, neutral)
    }

    /// This gait on the other side: each leg does what its mirror image did, sideways shifts
    /// reversed.
    fn mirrored(self) -> Self {
        let other = |i: usize| (i + LEG_COUNT / 2) % LEG_COUNT;
        Gait {
            phase_offset: std::array::from_fn(|i| self.phase_offset[other(i)]),
            usable: mirror(self.usable),
            foot_shift_m: [self.foot_shift_m[0], -self.foot_shift_m[1]],
            ..self
        }
    }

    fn plan(usable: [bool; LEG_COUNT], params: &GaitParams, neutral: &[Point; LEG_COUNT]) -> Option<Self> {
        let legs: Vec<usize> = (0..LEG_COUNT).filter(|&i| usable[i]).collect();
        let n = legs.len();
        if n == LEG_COUNT {
            return Some(Self::tripod(params, neutral));
        }
        if n < 4 {
            return None;
        }
        let swing_s = params.cycle_s * (1.0 - params.tripod_duty_factor);
        let slot_s = swing_s + params.fewer_legs_landing_s;
        let stride_m = params.fewer_legs_stride_m;
        let reach_dx = (params.max_foot_dx_m - 0.5 * stride_m).max(0.0);
        let max_shift = [params.max_body_shift_m[0].min(reach_dx), params.max_body_shift_m[1]];
        (3..=n).find_map(|k| {
            let cycle_s = k as f32 * slot_s;
            let base = Gait {
                duty_factor: 1.0 - swing_s / cycle_s,
                phase_offset: [0.0; LEG_COUNT],
                usable,
                cycle_s,
                stride_m,
                foot_shift_m: [0.0, 0.0],
                stability_margin_m: f32::NEG_INFINITY,
            };
            let best = slot_assignments(&legs, k)
                .into_iter()
                .map(|slots| {
                    let mut gait = base;
                    for (&i, &slot) in legs.iter().zip(&slots) {
                        gait.phase_offset[i] = slot as f32 / k as f32;
                    }
                    gait.best_shift(neutral, max_shift)
                })
                .fold(base, |best, g| {
                    // A millimetre better, or the first found stands.
                    if g.stability_margin_m > best.stability_margin_m + 1e-3 {
                        g
                    } else {
                        best
                    }
                });
            (best.stability_margin_m >= params.min_stability_margin_m).then_some(best)
        })
    }

    /// This gait with the body shift (within `max_shift`, fore-aft and sideways) that gives the
    /// largest stability margin: a coarse grid, then a fine one about its best.
    fn best_shift(mut self, neutral: &[Point; LEG_COUNT], max_shift: Point) -> Self {
        let search = |gait: &mut Gait, best: &mut (f32, Point), centre: Point, step: f32, steps: i32| {
            for a in -steps..=steps {
                for b in -steps..=steps {
                    let shift = [
                        (centre[0] + a as f32 * step).clamp(-max_shift[0], max_shift[0]),
                        (centre[1] + b as f32 * step).clamp(-max_shift[1], max_shift[1]),
                    ];
                    gait.foot_shift_m = shift;
                    let margin = gait.stability_margin(neutral);
                    // Of two shifts within a millimetre, the smaller.
                    let smaller = shift[0].abs() + shift[1].abs() < best.1[0].abs() + best.1[1].abs();
                    if margin > best.0 + 1e-3 || (margin > best.0 - 1e-3 && smaller) {
                        *best = (margin, shift);
                    }
                }
            }
        };
        let coarse = 2.0 * SHIFT_STEP_M;
        let steps = (max_shift[0].max(max_shift[1]) / coarse).ceil() as i32;
        let mut best: (f32, Point) = (f32::NEG_INFINITY, [0.0, 0.0]);
        search(&mut self, &mut best, [0.0, 0.0], coarse, steps);
        let centre = best.1;
        search(&mut self, &mut best, centre, SHIFT_STEP_M, 1);
        self.foot_shift_m = best.1;
        self.stability_margin_m = best.0;
        self
    }

    /// Where leg `i` is in its own step cycle at cycle clock `clock` (0..1; swing first).
    pub fn leg_phase(&self, i: usize, clock: f64) -> f32 {
        (clock - self.phase_offset[i] as f64).rem_euclid(1.0) as f32
    }

    /// The fraction of the cycle a leg is in the air.
    pub fn swing_fraction(&self) -> f32 {
        1.0 - self.duty_factor
    }

    /// The nominal places of the feet in stance at cycle clock `clock`; with `stepped`, the
    /// foothold of one leg is offset fore-aft (its leg, the offset, and the reach about its
    /// neutral place that its stance is held within, all in m).
    fn stance_feet(&self, neutral: &[Point; LEG_COUNT], clock: f64, stepped: Option<SteppedFoot>) -> Vec<Point> {
        let s = self.swing_fraction();
        (0..LEG_COUNT)
            .filter(|&i| self.usable[i])
            .filter_map(|i| {
                let u = self.leg_phase(i, clock);
                (u >= s).then(|| {
                    let progress = (u - s) / self.duty_factor;
                    let x = self.foot_shift_m[0] + self.stride_m * (0.5 - progress);
                    let x = match stepped {
                        Some(f) if f.leg == i => (x + f.foothold_dx).clamp(-f.reach_m, f.reach_m),
                        _ => x,
                    };
                    [neutral[i][0] + x, neutral[i][1] + self.foot_shift_m[1]]
                })
            })
            .collect()
    }

    /// The smallest static stability margin over the cycle (m; negative: the body's centre
    /// leaves the support polygon).
    pub fn stability_margin(&self, neutral: &[Point; LEG_COUNT]) -> f32 {
        self.margin_over_cycle(neutral, None)
    }

    /// The smallest static stability margin over the cycle with leg `leg`'s foothold offset
    /// fore-aft by `foothold_dx` (a step clear of a known hole), its stance held within
    /// `reach_m` of its neutral place as the leg holds it: a foot put down farther forward
    /// shrinks the support polygon behind it, one put down at the back of its reach stays there.
    pub fn stability_margin_stepping(
        &self,
        neutral: &[Point; LEG_COUNT],
        leg: usize,
        foothold_dx: f32,
        reach_m: f32,
    ) -> f32 {
        let stepped = SteppedFoot {
            leg,
            foothold_dx,
            reach_m,
        };
        self.margin_over_cycle(neutral, Some(stepped))
    }

    fn margin_over_cycle(&self, neutral: &[Point; LEG_COUNT], stepped: Option<SteppedFoot>) -> f32 {
        (0..MARGIN_SAMPLES)
            .map(|k| support_margin(&self.stance_feet(neutral, k as f64 / MARGIN_SAMPLES as f64, stepped)))
            .fold(f32::INFINITY, f32::min)
    }
}

/// Each leg's mirror image across the body's centre line (L1 and R1, L2 and R2, L3 and R3).
fn mirror<T: Copy>(per_leg: [T; LEG_COUNT]) -> [T; LEG_COUNT] {
    std::array::from_fn(|i| per_leg[Leg::ALL[i].mirrored().index()])
}

/// The legs of a set as bits, leg i at bit i.
pub fn leg_bits(usable: [bool; LEG_COUNT]) -> u8 {
    (0..LEG_COUNT).fold(0, |b, i| b | ((usable[i] as u8) << i))
}

/// The neutral foot places are left-right mirror images (the default robot's are).
fn is_mirror_image(neutral: &[Point; LEG_COUNT]) -> bool {
    let m = mirror(*neutral);
    (0..LEG_COUNT).all(|i| (neutral[i][0] - m[i][0]).abs() < 1e-6 && (neutral[i][1] + m[i][1]).abs() < 1e-6)
}

/// The neutral foot places of every leg, in the body frame.
pub fn neutral_feet(body: &BodyGeometry, gait: &GaitParams) -> [Point; LEG_COUNT] {
    std::array::from_fn(|i| {
        let f = LegKinematics::new(Leg::ALL[i], body).neutral_foot(gait);
        [f[0], f[1]]
    })
}

/// Every way to give each of `legs` one of `k` slots of the cycle, every slot used, up to
/// where the cycle starts (the first leg's slot is 0).
fn slot_assignments(legs: &[usize], k: usize) -> Vec<Vec<usize>> {
    let n = legs.len();
    let mut out = Vec::new();
    if n == 0 || k == 0 {
        return out;
    }
    let mut slots = vec![0usize; n];
    loop {
        let mut used = vec![false; k];
        for &s in &slots {
            used[s] = true;
        }
        if used.iter().all(|u| *u) {
            out.push(slots.clone());
        }
        // The next assignment, counting in base k over legs 1..n (leg 0 stays in slot 0).
        let mut j = 1;
        while j < n {
            slots[j] += 1;
            if slots[j] < k {
                break;
            }
            slots[j] = 0;
            j += 1;
        }
        if j >= n {
            return out;
        }
    }
}

/// The signed distance of the origin (the body's centre) from the nearest edge of the convex
/// hull of `feet`: positive inside, negative outside; −∞ with fewer than three feet.
pub fn support_margin(feet: &[Point]) -> f32 {
    let hull = convex_hull(feet);
    if hull.len() < 3 {
        return f32::NEG_INFINITY;
    }
    (0..hull.len())
        .map(|k| {
            let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            // Counter-clockwise hull: the inside is on the left of each edge.
            (ex * -a[1] - ey * -a[0]) / (ex * ex + ey * ey).sqrt()
        })
        .fold(f32::INFINITY, f32::min)
}

/// The convex hull of `points`, counter-clockwise (Andrew's monotone chain).
fn convex_hull(points: &[Point]) -> Vec<Point> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: Point, a: Point, b: Point| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<Point> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let points: Box<dyn Iterator<Item = &Point>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in points {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neutral() -> [Point; LEG_COUNT] {
        neutral_feet(&BodyGeometry::default(), &GaitParams::default())
    }

    #[test]
    fn six_legs_walk_a_tripod() {
        let g = Gait::for_legs([true; LEG_COUNT], &GaitParams::default(), &neutral()).unwrap();
        assert_eq!(g.duty_factor, GaitParams::default().tripod_duty_factor);
        assert_eq!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::R2.index()]);
        assert_eq!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::L3.index()]);
        assert_ne!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::R1.index()]);
        assert!(g.stability_margin_m > 0.02, "{}", g.stability_margin_m);
    }

    #[test]
    fn a_rear_foot_stepping_long_with_the_other_rear_leg_lost_moves_the_back_of_the_support_polygon_forward() {
        let params = GaitParams::default();
        let (l3, reach) = (Leg::L3.index(), params.max_foot_dx_m);
        let mut usable = [true; LEG_COUNT];
        usable[Leg::R3.index()] = false;
        let g = Gait::for_legs(usable, &params, &neutral()).unwrap();
        assert_eq!(
            g.stability_margin_stepping(&neutral(), l3, 0.0, reach),
            g.stability_margin(&neutral())
        );
        let long = g.stability_margin_stepping(&neutral(), l3, 0.045, reach);
        let short = g.stability_margin_stepping(&neutral(), l3, -0.045, reach);
        assert!(long < 0.0, "L3 stepped 45 mm long keeps {long} m");
        // Stepped short, its stance is held at the back of its reach: the polygon only grows.
        assert!(
            short >= g.stability_margin(&neutral()) - 1e-4,
            "L3 stepped short keeps {short} m"
        );
        // A front foot stepping long changes nothing behind.
        let l1_long = g.stability_margin_stepping(&neutral(), Leg::L1.index(), 0.045, reach);
        assert!(
            l1_long >= params.min_stability_margin_m,
            "L1 stepped long keeps {l1_long} m"
        );
    }

    #[test]
    fn any_one_lost_leg_leaves_a_statically_stable_gait() {
        let params = GaitParams::default();
        for lost in Leg::ALL {
            let mut usable = [true; LEG_COUNT];
            usable[lost.index()] = false;
            let g = Gait::for_legs(usable, &params, &neutral()).unwrap_or_else(|| panic!("{lost}: no gait"));
            assert!(g.stability_margin_m >= params.min_stability_margin_m, "{lost}");
            // The tripod's swing time.
            let swing = g.cycle_s * g.swing_fraction();
            let tripod = params.cycle_s * (1.0 - params.tripod_duty_factor);
            assert!((swing - tripod).abs() < 1e-5);
            // At least three feet down throughout.
            for k in 0..100 {
                let clock = k as f64 / 100.0;
                let down = (0..LEG_COUNT)
                    .filter(|&i| usable[i] && g.leg_phase(i, clock) >= g.swing_fraction())
                    .count();
                assert!(down >= 3, "{lost}: {down} feet down at {clock}");
            }
            eprintln!(
                "{lost} lost: {} slots, margin {:.1} mm, body shift {:?} mm, speed {:.0} % of the tripod's",
                (g.cycle_s / (tripod + params.fewer_legs_landing_s)).round(),
                g.stability_margin_m * 1e3,
                g.foot_shift_m.map(|s| (s * 1e3).round()),
                100.0 * (g.stride_m / (g.duty_factor * g.cycle_s))
                    / (params.stride_m / (params.tripod_duty_factor * params.cycle_s))
            );
            // Within the legs' reach.
            assert!(g.foot_shift_m[0].abs() + 0.5 * g.stride_m <= params.max_foot_dx_m + 1e-6);
            assert!(g.foot_shift_m[1].abs() <= params.max_body_shift_m[1] + 1e-6);
        }
    }

    #[test]
    fn a_lost_middle_leg_moves_the_body_away_from_its_side() {
        let mut usable = [true; LEG_COUNT];
        usable[Leg::L2.index()] = false;
        let g = Gait::for_legs(usable, &GaitParams::default(), &neutral()).unwrap();
        // The feet go towards the lost leg's side (left, +y): the body goes right.
        assert!(g.foot_shift_m[1] > 0.0, "{:?}", g.foot_shift_m);
    }

    #[test]
    fn a_leg_lost_on_one_side_gives_the_mirror_image_of_the_gait_for_the_other() {
        let params = GaitParams::default();
        for (left, right) in [(Leg::L1, Leg::R1), (Leg::L2, Leg::R2), (Leg::L3, Leg::R3)] {
            let lose = |l: Leg| {
                let mut usable = [true; LEG_COUNT];
                usable[l.index()] = false;
                Gait::for_legs(usable, &params, &neutral()).unwrap()
            };
            let (a, b) = (lose(left), lose(right));
            assert_eq!(
                a.foot_shift_m,
                [b.foot_shift_m[0], -b.foot_shift_m[1]],
                "{left} {right}"
            );
            assert!((a.stability_margin_m - b.stability_margin_m).abs() < 1e-6);
            for i in 0..LEG_COUNT {
                assert_eq!(
                    a.phase_offset[i],
                    b.phase_offset[(i + 3) % LEG_COUNT],
                    "{left}: leg {i}"
                );
            }
        }
    }

    #[test]
    fn three_legs_or_two_lost_on_one_side_have_no_gait() {
        let params = GaitParams::default();
        let mut usable = [true; LEG_COUNT];
        for l in [Leg::L1, Leg::L2, Leg::L3] {
            usable[l.index()] = false;
        }
        assert!(Gait::for_legs(usable, &params, &neutral()).is_none());
        let mut usable = [true; LEG_COUNT];
        usable[Leg::L1.index()] = false;
        usable[Leg::L3.index()] = false;
        assert!(Gait::for_legs(usable, &params, &neutral()).is_none());
    }

    #[test]
    fn the_support_margin_is_the_distance_to_the_nearest_edge() {
        let square = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];
        assert!((support_margin(&square) - 1.0).abs() < 1e-6);
        let off = [[3.0, 1.0], [1.0, 1.0], [1.0, -1.0], [3.0, -1.0]];
        assert!((support_margin(&off) + 1.0).abs() < 1e-6, "outside by 1");
        assert_eq!(support_margin(&[[1.0, 0.0], [0.0, 1.0]]), f32::NEG_INFINITY);
    }
}
