//! The robot model every Hannibal process shares.
//!
//! - [`config`]: the one typed configuration (rates, geometry, motors, sensors, gains,
//!   thresholds), with defaults and loadable from a TOML file;
//! - [`kinematics`]: a leg's forward and inverse kinematics and the joint loads of a foot force;
//! - [`calibration`]: how each channel's physical value maps to raw 8-bit counts;
//! - [`world`]: the terrain (flat ground, holes, a cliff edge) from a data file;
//! - [`schedule`]: the fault timeline of a run (DESIGN §9.2), from a data file.

pub mod calibration;
pub mod config;
pub mod kinematics;
pub mod schedule;
pub mod world;

pub use config::StackConfig;
pub use world::World;
