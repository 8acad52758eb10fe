//! Known holes: the places where a foot found the ground gone (a hole, a perch on a rim, a slip
//! off an edge), kept on the ground in leg odometry's frame. The middle and rear feet walk the
//! front foot's track, so without this memory each hole is met three times, and each meeting
//! may end on its rim. A foot about to step is sent to the foothold that keeps it farthest from
//! every known hole, if its usual one lands near one.
//!
//! A drop that a front foot finds may be an edge across the whole front (a cliff): the other
//! front foot keeps the same distance from it along the walk, whatever the track, so that it
//! does not come down on the edge's rim.

/// At most this many places are kept (the oldest are forgotten first).
const CAPACITY: usize = 32;

/// A place where a foot found the ground gone.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Hole {
    /// On the ground (odometry frame x, y, m).
    place: [f64; 2],
    /// A front foot found it: it may be an edge across the front.
    by_front_foot: bool,
}

/// The holes found so far, on the ground.
#[derive(Debug, Clone, Default)]
pub struct KnownHoles {
    /// Oldest first.
    holes: Vec<Hole>,
}

/// The foot about to step, as the memory needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepper {
    /// It is a front foot, meeting ground no foot has stood on.
    pub front: bool,
    /// The direction of the walk on the ground (a unit vector in the odometry frame).
    pub heading: [f64; 2],
}

impl Stepper {
    /// How far `place` lies ahead of `from` along the walk (m; negative behind it).
    fn ahead_of(&self, from: [f64; 2], place: [f64; 2]) -> f64 {
        (place[0] - from[0]) * self.heading[0] + (place[1] - from[1]) * self.heading[1]
    }
}

impl KnownHoles {
    /// Remembers a place where a foot (a front foot if `by_front_foot`) found the ground gone.
    pub fn remember(&mut self, place: [f64; 2], by_front_foot: bool) {
        if self.holes.len() == CAPACITY {
            self.holes.remove(0);
        }
        self.holes.push(Hole { place, by_front_foot });
    }

    /// Where each known hole was found (odometry frame, m).
    pub fn places(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.holes.iter().map(|h| h.place)
    }

    pub fn len(&self) -> usize {
        self.holes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.holes.is_empty()
    }

    /// Distance from `place` to the nearest known hole (m), for the foot `stepper`: for a front
    /// foot, a hole a front foot found counts by its distance along the walk alone. Infinite if
    /// no hole is known.
    pub fn clearance(&self, place: [f64; 2], stepper: Stepper) -> f64 {
        self.holes
            .iter()
            .map(|h| {
                if stepper.front && h.by_front_foot {
                    stepper.ahead_of(h.place, place).abs()
                } else {
                    (h.place[0] - place[0]).hypot(h.place[1] - place[1])
                }
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// True if `place` lies ahead of a drop a front foot found, along the walk and by less than
    /// `within_m`, for a front foot `stepper`: if that drop is an edge across the front, the foot
    /// there is already over it.
    pub fn beyond_front_edge(&self, place: [f64; 2], stepper: Stepper, within_m: f32) -> bool {
        stepper.front
            && self.holes.iter().filter(|h| h.by_front_foot).any(|h| {
                let ahead = stepper.ahead_of(h.place, place);
                ahead > 0.0 && ahead < within_m as f64
            })
    }

    /// True if `place` is at least `keep_out_m` from every known hole, for the foot `stepper`.
    pub fn is_clear(&self, place: [f64; 2], stepper: Stepper, keep_out_m: f32) -> bool {
        self.clearance(place, stepper) >= keep_out_m as f64
    }

    /// The foothold offset for a step: 0 if the usual foothold (`landing(0.0)`, on the ground)
    /// is farther than `keep_out_m` from every known hole, else the one of `offsets` whose
    /// landing place is farthest from them.
    pub fn foothold_offset(
        &self,
        stepper: Stepper,
        keep_out_m: f32,
        offsets: &[f32],
        landing: impl Fn(f32) -> [f64; 2],
    ) -> f32 {
        let usual = self.clearance(landing(0.0), stepper);
        if usual >= keep_out_m as f64 {
            return 0.0;
        }
        offsets
            .iter()
            .map(|&dx| (dx, self.clearance(landing(dx), stepper)))
            .fold((0.0, usual), |best, c| if c.1 > best.1 { c } else { best })
            .0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A foot that lands at x = 1.0 + dx on the track y = 0.18.
    fn landing(dx: f32) -> [f64; 2] {
        [1.0 + dx as f64, 0.18]
    }

    const OFFSETS: [f32; 2] = [-0.045, 0.045];

    const MIDDLE: Stepper = Stepper {
        front: false,
        heading: [1.0, 0.0],
    };
    const FRONT: Stepper = Stepper {
        front: true,
        heading: [1.0, 0.0],
    };

    #[test]
    fn with_no_hole_known_every_foot_steps_where_it_always_does() {
        assert_eq!(
            KnownHoles::default().foothold_offset(MIDDLE, 0.045, &OFFSETS, landing),
            0.0
        );
    }

    #[test]
    fn a_foot_bound_for_a_known_hole_steps_to_the_far_side_of_it() {
        let mut holes = KnownHoles::default();
        // The hole a little ahead of the usual foothold: step short of it.
        holes.remember([1.01, 0.18], true);
        assert_eq!(holes.foothold_offset(MIDDLE, 0.045, &OFFSETS, landing), -0.045);
        // A little behind: step beyond it.
        let mut holes = KnownHoles::default();
        holes.remember([0.99, 0.185], false);
        assert_eq!(holes.foothold_offset(MIDDLE, 0.045, &OFFSETS, landing), 0.045);
    }

    #[test]
    fn a_hole_on_another_track_or_well_clear_changes_nothing() {
        let mut holes = KnownHoles::default();
        holes.remember([1.0, -0.18], false);
        holes.remember([1.08, 0.18], false);
        assert_eq!(holes.foothold_offset(MIDDLE, 0.045, &OFFSETS, landing), 0.0);
        assert_eq!(holes.foothold_offset(FRONT, 0.045, &OFFSETS, landing), 0.0);
    }

    #[test]
    fn a_drop_one_front_foot_found_keeps_the_other_front_foot_off_its_line() {
        let mut holes = KnownHoles::default();
        // The right front foot found a drop at x = 1.01 on its track; the left one, on the other
        // track, steps short of that line; a middle foot there does not care.
        holes.remember([1.01, -0.18], true);
        assert_eq!(holes.foothold_offset(FRONT, 0.045, &OFFSETS, landing), -0.045);
        assert_eq!(holes.foothold_offset(MIDDLE, 0.045, &OFFSETS, landing), 0.0);
        // A hole a middle foot found is only a hole, even for a front foot.
        let mut holes = KnownHoles::default();
        holes.remember([1.01, -0.18], false);
        assert_eq!(holes.foothold_offset(FRONT, 0.045, &OFFSETS, landing), 0.0);
    }

    #[test]
    fn a_front_foot_ahead_of_a_drop_a_front_foot_found_is_beyond_its_edge() {
        let mut holes = KnownHoles::default();
        holes.remember([1.01, -0.18], true);
        // On the other track, ahead of the drop's line: over it if it is an edge.
        assert!(holes.beyond_front_edge([1.04, 0.18], FRONT, 0.045));
        // Behind the line, or far past it (that ground was walked on), or a middle foot: not.
        assert!(!holes.beyond_front_edge([0.99, 0.18], FRONT, 0.045));
        assert!(!holes.beyond_front_edge([1.2, 0.18], FRONT, 0.045));
        assert!(!holes.beyond_front_edge([1.04, 0.18], MIDDLE, 0.045));
        // A hole a middle foot found is no edge.
        let mut holes = KnownHoles::default();
        holes.remember([1.01, -0.18], false);
        assert!(!holes.beyond_front_edge([1.04, 0.18], FRONT, 0.045));
    }

    #[test]
    fn only_the_latest_places_are_kept() {
        let mut holes = KnownHoles::default();
        for k in 0..(CAPACITY + 5) {
            holes.remember([k as f64, 0.0], false);
        }
        assert_eq!(holes.len(), CAPACITY);
        assert_eq!(holes.clearance([0.0, 0.0], MIDDLE), 5.0);
    }
}
