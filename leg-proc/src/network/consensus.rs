//! The consensus monitor of a step-cycle phase (paper §7.2, Fig 4): the working sensors each vote
//! for the leg state their reading says the leg is in; the state with the most votes is elected;
//! each voter that agreed with it has its pain inhibited, each that dissented excited. Broken
//! sensors do not vote, and a sensor with nothing to say this time (no state yet) abstains.
//! Without a majority (a tie) nothing is elected and nobody's pain changes: two sensors that
//! disagree cannot tell which of them is wrong.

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
}
