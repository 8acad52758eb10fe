//! The gait as a parameter (paper §6: one walking behaviour whose gait changes by a parameter,
//! not a switch among hard-coded gaits).
//!
//! A gait is a duty factor β (the fraction of the step cycle a leg spends in stance) and a phase
//! offset per leg. With all six legs: the tripod (β = 1/2, L1 R2 L3 against R1 L2 R3). With fewer
//! usable legs: a wave over them, back to front, one leg in the air at a time (β = 1 − 1/n), so
//! the others always support the body.

use ipc_types::{LEG_COUNT, Leg};

/// Phase offsets and duty factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Fraction of the cycle each leg is in stance.
    pub duty_factor: f32,
    /// Per leg: where in the cycle its swing begins (0..1).
    pub phase_offset: [f32; LEG_COUNT],
    /// Per leg: true if the leg takes part.
    pub usable: [bool; LEG_COUNT],
}

/// The wave order, rear to front, alternating sides.
const WAVE_ORDER: [Leg; LEG_COUNT] = [Leg::R3, Leg::L3, Leg::R2, Leg::L2, Leg::R1, Leg::L1];

impl Gait {
    /// The gait for a set of usable legs; `tripod_duty_factor` is the six-legged duty factor.
    pub fn for_legs(usable: [bool; LEG_COUNT], tripod_duty_factor: f32) -> Self {
        let n = usable.iter().filter(|u| **u).count();
        let mut phase_offset = [0.0; LEG_COUNT];
        if n == LEG_COUNT {
            for leg in Leg::ALL {
                let group_b = matches!(leg, Leg::R1 | Leg::L2 | Leg::R3);
                phase_offset[leg.index()] = if group_b { 0.5 } else { 0.0 };
            }
            return Gait {
                duty_factor: tripod_duty_factor,
                phase_offset,
                usable,
            };
        }
        let mut slot = 0;
        for leg in WAVE_ORDER {
            if usable[leg.index()] {
                phase_offset[leg.index()] = slot as f32 / n.max(1) as f32;
                slot += 1;
            }
        }
        let duty_factor = if n > 1 { 1.0 - 1.0 / n as f32 } else { 1.0 };
        Gait {
            duty_factor,
            phase_offset,
            usable,
        }
    }

    /// Where leg `i` is in its own step cycle at cycle clock `clock` (0..1; swing first).
    pub fn leg_phase(&self, i: usize, clock: f64) -> f32 {
        (clock - self.phase_offset[i] as f64).rem_euclid(1.0) as f32
    }

    /// The fraction of the cycle a leg is in the air.
    pub fn swing_fraction(&self) -> f32 {
        1.0 - self.duty_factor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn six_legs_walk_a_tripod() {
        let g = Gait::for_legs([true; LEG_COUNT], 0.5);
        assert_eq!(g.duty_factor, 0.5);
        assert_eq!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::R2.index()]);
        assert_eq!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::L3.index()]);
        assert_ne!(g.phase_offset[Leg::L1.index()], g.phase_offset[Leg::R1.index()]);
    }

    #[test]
    fn five_legs_swing_one_at_a_time() {
        let mut usable = [true; LEG_COUNT];
        usable[Leg::L2.index()] = false;
        let g = Gait::for_legs(usable, 0.5);
        assert!((g.duty_factor - 0.8).abs() < 1e-6);
        for k in 0..100 {
            let clock = k as f64 / 100.0;
            let in_air = (0..LEG_COUNT)
                .filter(|&i| usable[i] && g.leg_phase(i, clock) < g.swing_fraction())
                .count();
            assert!(in_air <= 1, "{in_air} legs in the air at {clock}");
        }
    }
}
