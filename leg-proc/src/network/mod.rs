//! The low-level fault-tolerance network of one leg (DESIGN §6, paper §7.1 to §7.4, Fig 2), one
//! module per mechanism:
//!
//! - [`pain`]: each sensor's pain and its injury agent (broken above a threshold, working again,
//!   reintegrated, once the pain has fallen back);
//! - [`consensus`]: the consensus monitor of a step-cycle phase, a majority election among the
//!   working sensors whose outcome excites the dissenters' pain and inhibits the agreers'.
//!
//! The sensor-state processes, the sensor model and its monitors, recalibration and the network
//! that the leg controller calls come next; these are their building blocks.

pub mod consensus;
pub mod pain;
