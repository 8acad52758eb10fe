//! The main processor (DESIGN §7): plain types, no IPC; `main.rs` moves frames in and out.
//!
//! - [`gait`]: the gait as a parameter (phase offsets and duty factor) derived from the set of
//!   usable legs;
//! - [`walking`]: the one walking behaviour: the step-cycle clock, the rule that the next step
//!   cycle starts only when every stepping leg has ground contact (pauses), re-placing a foot
//!   that stepped in a hole, and stopping at a cliff.

pub mod gait;
pub mod walking;
