//! The robot's body (DESIGN §4, §5): everything body-sim simulates, as plain types with no IPC.
//!
//! - [`hexapod`]: the rapier3d model of Hannibal (body, six 3-joint legs, ball feet) on the
//!   world's terrain, stepped at 1 kHz;
//! - [`motor`]: the geared DC motor of each joint, driven by a duty cycle;
//! - [`sensors`]: the one sensor pipeline every reading goes through: physical value → gain,
//!   offset, noise → 8-bit count (the place faults are applied);
//! - [`faults`]: the sensor faults of DESIGN §5 (disconnect, stuck, offset, drift, noise);
//! - [`truth`]: ground truth for evaluation (distance, tilt, falls, feet in holes);
//! - [`drive_log`]: a run's drives frame by frame, and their replay with no other process (the
//!   physics bound of the benchmark).

pub mod drive_log;
pub mod faults;
pub mod hexapod;
pub mod motor;
pub mod sensors;
pub mod truth;
