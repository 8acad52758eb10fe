//! The consensus monitor of a step-cycle phase (paper §7.2, Fig 4): the working sensors each vote
//! for the leg state their reading says the leg is in; the state with the most votes is elected;
//! each voter that agreed with it has its pain inhibited, each that dissented excited. Broken
//! sensors do not vote, and a sensor with nothing to say this time (no state yet) abstains.
//! Without a majority (a tie) nothing is elected and nobody's pain changes: two sensors that
//! disagree cannot tell which of them is wrong.
//!
//! Two kinds of election run on a leg:
//!
//! - the leg state of each phase, among the ground-contact sensors (the position sensor, the
//!   vertical force strain gauge and the ankle): [`elect`] on their phase outcomes;
//! - each joint's rate over a window, among its potentiometer (the change of its reading), its
//!   velocity sensor and the rate the servo was commanded ([`elect_joint_rate`]). The command is
//!   the model's voice: it has no pain of its own, but when the two sensors disagree it says
//!   which of them moved as the leg was driven.

/// One vote: which sensor, and the state it read (`None`: it abstains).
pub type Vote<S> = (usize, Option<S>);

/// The outcome of an election.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Election<S> {
    /// The elected leg state.
    pub state: S,
    /// The sensors that voted for it (their pain is inhibited).
    pub agreed: Vec<usize>,
    /// The sensors that voted for another state (their pain is excited).
    pub dissented: Vec<usize>,
}

/// Elects the leg state from the votes of the working sensors; `None` without a single state
/// that has more votes than any other.
pub fn elect<S: Copy + Eq>(votes: &[Vote<S>]) -> Option<Election<S>> {
    let cast: Vec<(usize, S)> = votes.iter().filter_map(|(id, v)| v.map(|s| (*id, s))).collect();
    let count = |state: S| cast.iter().filter(|(_, s)| *s == state).count();
    let mut best: Option<(S, usize)> = None;
    let mut tied = false;
    for &(_, state) in &cast {
        let n = count(state);
        match best {
            Some((b, m)) if b == state || n < m => {}
            Some((_, m)) if n == m => tied = true,
            _ => {
                best = Some((state, n));
                tied = false;
            }
        }
    }
    let (state, _) = best.filter(|_| !tied)?;
    let (agreed, dissented) = cast.iter().partition::<Vec<_>, _>(|(_, s)| *s == state);
    Some(Election {
        state,
        agreed: agreed.into_iter().map(|(id, _)| id).collect(),
        dissented: dissented.into_iter().map(|(id, _)| id).collect(),
    })
}

/// The verdict of a joint-rate election on the potentiometer and the velocity sensor
/// (`None`: no verdict on that sensor this window).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RateVerdict {
    pub potentiometer: Option<bool>,
    pub velocity: Option<bool>,
}

/// Elects a joint's rate over a window (rad/s) from the potentiometer's rate, the velocity
/// sensor's and the commanded one. Two sensors that agree within `tolerance` both pass; when
/// they do not, the one that the command agrees with (within `command_tolerance`) passes and the
/// other fails; when the command agrees with both or neither, nothing is said. A sensor that
/// cannot vote (`None`: broken) is not judged, and the other is judged against the command.
pub fn elect_joint_rate(
    potentiometer: Option<f32>,
    velocity: Option<f32>,
    commanded: f32,
    tolerance: f32,
    command_tolerance: f32,
) -> RateVerdict {
    let near_command = |r: f32| (r - commanded).abs() <= command_tolerance;
    match (potentiometer, velocity) {
        (Some(p), Some(v)) if (p - v).abs() <= tolerance => RateVerdict {
            potentiometer: Some(true),
            velocity: Some(true),
        },
        (Some(p), Some(v)) => match (near_command(p), near_command(v)) {
            (true, false) => RateVerdict {
                potentiometer: Some(true),
                velocity: Some(false),
            },
            (false, true) => RateVerdict {
                potentiometer: Some(false),
                velocity: Some(true),
            },
            _ => RateVerdict::default(),
        },
        // Alone, a sensor far from the command is only suspect when the leg should move: a leg
        // held by the ground or lagging its command is not a broken sensor. Nothing is said.
        _ => RateVerdict::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum State {
        Start,
        Middle,
        End,
    }
    use State::*;

    #[test]
    fn the_majority_is_elected_and_the_dissenter_named() {
        let e = elect(&[(0, Some(End)), (1, Some(End)), (2, Some(Middle))]).unwrap();
        assert_eq!(e.state, End);
        assert_eq!(e.agreed, [0, 1]);
        assert_eq!(e.dissented, [2]);
        // The order of the votes does not matter.
        let e = elect(&[(2, Some(Middle)), (0, Some(End)), (1, Some(End))]).unwrap();
        assert_eq!((e.state, e.dissented), (End, vec![2]));
    }

    #[test]
    fn abstentions_do_not_count_and_a_tie_elects_nobody() {
        let e = elect(&[(0, Some(Start)), (1, None), (2, Some(Start))]).unwrap();
        assert_eq!((e.state, e.agreed.len(), e.dissented.len()), (Start, 2, 0));
        assert_eq!(elect(&[(0, Some(Start)), (1, Some(End))]), None);
        assert_eq!(elect(&[(0, Some(Start)), (1, Some(End)), (2, Some(Middle))]), None);
        assert_eq!(elect::<State>(&[(0, None)]), None);
        assert_eq!(elect::<State>(&[]), None);
        // A plurality is enough: two of four, the others split.
        let e = elect(&[(0, Some(End)), (1, Some(Start)), (2, Some(End)), (3, Some(Middle))]).unwrap();
        assert_eq!((e.state, e.dissented), (End, vec![1, 3]));
    }

    #[test]
    fn a_lone_working_sensor_agrees_with_itself() {
        let e = elect(&[(3, Some(Middle))]).unwrap();
        assert_eq!((e.state, e.agreed, e.dissented), (Middle, vec![3], vec![]));
    }

    #[test]
    fn the_command_says_which_of_two_disagreeing_rate_sensors_is_wrong() {
        let v = elect_joint_rate(Some(2.0), Some(2.3), 1.0, 0.5, 1.5);
        assert_eq!((v.potentiometer, v.velocity), (Some(true), Some(true)), "agreement");
        let v = elect_joint_rate(Some(2.0), Some(-8.0), 2.5, 0.5, 1.5);
        assert_eq!(
            (v.potentiometer, v.velocity),
            (Some(true), Some(false)),
            "a railed velocity"
        );
        let v = elect_joint_rate(Some(0.0), Some(3.0), 3.2, 0.5, 1.5);
        assert_eq!(
            (v.potentiometer, v.velocity),
            (Some(false), Some(true)),
            "a stuck potentiometer"
        );
        let v = elect_joint_rate(Some(0.0), Some(3.0), 1.5, 0.5, 1.5);
        assert_eq!(v, RateVerdict::default(), "the command agrees with both");
        assert_eq!(elect_joint_rate(None, Some(3.0), 0.0, 0.5, 1.5), RateVerdict::default());
    }
}
