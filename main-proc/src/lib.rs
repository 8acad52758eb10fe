//! The main processor (DESIGN §7): plain types, no IPC; `main.rs` moves frames in and out.
//!
//! - [`gait`]: the gait as a parameter (phase offsets and duty factor) derived from the set of
//!   usable legs;
//! - [`walking`]: the one walking behaviour: the step-cycle clock, the rule that the next step
//!   cycle starts only when every stepping leg has ground contact (pauses), re-placing a foot
//!   that stepped in a hole, and stopping at a cliff.

//! - [`known_holes`]: where the feet found holes, on the ground, so that the feet behind step
//!   clear of them;
//! - [`odometry`]: leg odometry, the body's heading and travel from its planted feet and its
//!   gyro ([`gyro`]), which the walk uses to hold its heading;
//! - [`liveness`]: which leg-procs main-proc hears from (a late status is not a dead leg);
//! - [`lesion`]: each leg's lesion mechanism: a leg-pain level and a leg-injury agent per
//!   critical potentiometer, lesion, retry and reintegration (paper §7.5.3, §7.5.4);
//! - [`observer`]: each leg's sensed foot in the body frame and in a level frame, from the
//!   filtered inclinometer.

pub mod gait;
pub mod gait_change;
pub mod gyro;
pub mod known_holes;
pub mod lesion;
pub mod liveness;
pub mod observer;
pub mod odometry;
pub mod walking;
