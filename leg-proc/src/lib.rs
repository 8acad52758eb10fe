//! A local leg processor (DESIGN §2, §6): everything one leg computes from its own sensors.
//!
//! Each mechanism is a plain type with no IPC in it; `main.rs` is the thin loop that moves frames
//! in and out.
//!
//! - [`sensing`]: decodes a sensor frame's raw counts into the leg's sensed state;
//! - [`servo`]: the joint servo, closed on the *sensed* potentiometer and velocity values;
//! - [`trajectory`]: the foot trajectory of each step phase main-proc commands;
//! - [`virtual_sensors`]: the ground-contact and step-in-hole virtual sensors, with their
//!   per-sensor filters and a decision that uses only the sensors declared working;
//! - [`controller`]: one leg's whole per-frame computation, tying the above together;
//! - [`network`]: the low-level fault-tolerance network (pain and injury agents, consensus
//!   monitors), being built.

pub mod controller;
pub mod main_silence;
pub mod network;
pub mod sensing;
pub mod servo;
pub mod trajectory;
pub mod virtual_sensors;
