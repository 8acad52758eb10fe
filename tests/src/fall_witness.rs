//! What the feet did at the drops (holes and the cliff) before a fall, from ground truth: which
//! foot came down on a drop's rim (and how far past its edge), and which went into a drop. The
//! `walk_sweep` example names, for each fall, the last such event in the moments before it.

use ipc_types::{LEG_COUNT, Leg};
use robot_model::World;

/// A foot below the ground this far, over a drop, has gone into it (m, its lowest point).
const INTO_DEPTH_M: f32 = 0.01;

/// How long before a fall an event at a drop counts as its cause (s).
pub const CAUSE_WINDOW_S: f64 = 1.5;

/// A drop of the world: a hole (its index in the world file) or the cliff.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropSite {
    Hole(usize),
    Cliff,
}

/// Which edge of a drop, along the walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// The one the walk meets first (a hole's back edge, the cliff's edge).
    Near,
    /// A hole's far edge.
    Far,
}

/// What a foot did at a drop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DropEvent {
    /// It touched down with its centre within a foot's radius of the edge: `past_m` beyond it
    /// (over the drop; negative: short of it, the ball still touching it).
    OnRim { edge: Edge, past_m: f32 },
    /// It went below the ground over the drop, stepped or slid in.
    Into,
}

/// One event, with its time, leg and drop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtDrop {
    pub sim_s: f64,
    pub leg: Leg,
    pub drop: DropSite,
    pub event: DropEvent,
}

impl std::fmt::Display for AtDrop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let drop = match self.drop {
            DropSite::Hole(h) => format!("hole {}", h + 1),
            DropSite::Cliff => "the cliff".to_string(),
        };
        match self.event {
            DropEvent::OnRim { edge, past_m } => {
                let edge = match edge {
                    Edge::Near => "near",
                    Edge::Far => "far",
                };
                write!(
                    f,
                    "{} landed on the {edge} rim of {drop}, {:.1} mm past its edge, at {:.2} s",
                    self.leg,
                    past_m * 1e3,
                    self.sim_s
                )
            }
            DropEvent::Into => write!(f, "{} went into {drop} at {:.2} s", self.leg, self.sim_s),
        }
    }
}

/// Watches every leg's true foot, frame by frame.
#[derive(Debug, Clone)]
pub struct FallWitness {
    world: World,
    foot_radius_m: f32,
    was_in_contact: [bool; LEG_COUNT],
    in_drop: [bool; LEG_COUNT],
    events: Vec<AtDrop>,
}

impl FallWitness {
    pub fn new(world: &World, foot_radius_m: f32) -> Self {
        FallWitness {
            world: world.clone(),
            foot_radius_m,
            was_in_contact: [false; LEG_COUNT],
            in_drop: [false; LEG_COUNT],
            events: Vec::new(),
        }
    }

    /// The drop near the foot centre `(x, y)` and how far past its nearest edge along the walk it
    /// is (m, negative: short of it), if it is within a foot's radius of that edge or over it.
    fn near_drop(&self, x: f32, y: f32) -> Option<(DropSite, Edge, f32)> {
        let r = self.foot_radius_m;
        if let Some(edge) = self.world.cliff_x()
            && x > edge - r
        {
            return Some((DropSite::Cliff, Edge::Near, x - edge));
        }
        self.world.holes.iter().enumerate().find_map(|(h, hole)| {
            let ((back, front), (right, left)) = (hole.x_range(), hole.y_range());
            if y <= right || y >= left || x <= back - r || x >= front + r {
                return None;
            }
            let (near, far) = (x - back, front - x);
            Some(if near <= far {
                (DropSite::Hole(h), Edge::Near, near)
            } else {
                (DropSite::Hole(h), Edge::Far, far)
            })
        })
    }

    /// One leg's frame: its true foot centre (world, m) and whether it touches the ground.
    pub fn observe(&mut self, sim_s: f64, leg: Leg, foot: [f32; 3], contact: bool) {
        let i = leg.index();
        let near = self.near_drop(foot[0], foot[1]);
        if contact
            && !self.was_in_contact[i]
            && let Some((drop, edge, past_m)) = near
            && past_m < self.foot_radius_m
        {
            self.events.push(AtDrop {
                sim_s,
                leg,
                drop,
                event: DropEvent::OnRim { edge, past_m },
            });
        }
        self.was_in_contact[i] = contact;
        let into =
            near.is_some() && self.world.is_hole(foot[0], foot[1]) && foot[2] - self.foot_radius_m < -INTO_DEPTH_M;
        if into
            && !self.in_drop[i]
            && let Some((drop, _, _)) = near
        {
            self.events.push(AtDrop {
                sim_s,
                leg,
                drop,
                event: DropEvent::Into,
            });
        }
        self.in_drop[i] = into;
    }

    /// Every event so far, in time order.
    pub fn events(&self) -> &[AtDrop] {
        &self.events
    }

    /// The last event within [`CAUSE_WINDOW_S`] before (or at) `fell_at_s`, and the rim landing
    /// of the same foot at the same drop before it, if any.
    pub fn cause(&self, fell_at_s: f64) -> Option<(AtDrop, Option<AtDrop>)> {
        let before = |t: f64| t <= fell_at_s + 1e-9 && fell_at_s - t <= CAUSE_WINDOW_S;
        let (k, last) = self.events.iter().enumerate().rev().find(|(_, e)| before(e.sim_s))?;
        let landing = matches!(last.event, DropEvent::Into)
            .then(|| {
                self.events[..k]
                    .iter()
                    .rev()
                    .find(|e| e.leg == last.leg && e.drop == last.drop && matches!(e.event, DropEvent::OnRim { .. }))
            })
            .flatten()
            .filter(|e| before(e.sim_s))
            .copied();
        Some((*last, landing))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f32 = 0.01;

    fn witness() -> FallWitness {
        FallWitness::new(&World::builtin_default(), R)
    }

    #[test]
    fn a_foot_landing_on_a_holes_rim_and_sliding_in_is_the_cause_of_the_fall() {
        let world = World::builtin_default();
        let hole = &world.holes[0];
        let (back, _) = hole.x_range();
        let mut w = witness();
        // L3 comes down 4 mm past the hole's back edge, then slides in.
        w.observe(10.0, Leg::L3, [back + 0.004, hole.y, 0.012], false);
        w.observe(10.005, Leg::L3, [back + 0.004, hole.y, 0.009], true);
        w.observe(10.3, Leg::L3, [back + 0.006, hole.y, -0.005], true);
        // A foot on open ground is nothing.
        w.observe(10.3, Leg::R1, [0.3, -0.18, 0.01], true);
        let (last, landing) = w.cause(10.5).expect("a cause");
        assert_eq!(last.leg, Leg::L3);
        assert_eq!(last.drop, DropSite::Hole(0));
        assert_eq!(last.event, DropEvent::Into);
        let landing = landing.expect("the rim landing before it");
        assert!(
            matches!(landing.event, DropEvent::OnRim { edge: Edge::Near, past_m } if (past_m - 0.004).abs() < 1e-4),
            "{landing:?}"
        );
        assert!(landing.to_string().contains("near rim of hole 1"), "{landing}");
        assert_eq!(w.cause(13.0), None, "too long before");
    }

    #[test]
    fn a_front_foot_stepping_past_the_cliff_edge_goes_into_it() {
        let world = World::builtin_default();
        let edge = world.cliff_x().unwrap();
        let mut w = witness();
        w.observe(30.0, Leg::R1, [edge + 0.04, -0.18, 0.005], false);
        w.observe(30.1, Leg::R1, [edge + 0.04, -0.18, -0.02], false);
        let (last, landing) = w.cause(30.4).unwrap();
        assert_eq!(
            (last.leg, last.drop, last.event),
            (Leg::R1, DropSite::Cliff, DropEvent::Into)
        );
        assert_eq!(landing, None);
        assert_eq!(w.events().len(), 1);
    }
}
