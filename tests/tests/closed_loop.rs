//! The whole control loop in one process, without IPC (`system_tests::walk`): guards the
//! mechanics and the gait; the system tests guard the IPC.

use robot_model::{StackConfig, World};
use system_tests::walk;

fn flat() -> World {
    World::parse(include_str!("../../worlds/flat.toml"), "flat.toml").unwrap()
}

#[test]
fn the_tripod_walks_forward_on_flat_ground_without_falling() {
    let o = walk(&flat(), &StackConfig::default(), 20.0, 1);
    eprintln!(
        "20 s: {:.3} m, roll {:.1}°, pitch {:.1}°, cycles {}, pauses {}",
        o.truth.distance_m, o.truth.max_abs_roll_deg, o.truth.max_abs_pitch_deg, o.walker.step_cycles, o.walker.pauses
    );
    assert!(!o.truth.fell);
    assert!(o.truth.distance_m > 0.5, "walked {} m", o.truth.distance_m);
    assert!(o.truth.max_abs_roll_deg < 15.0 && o.truth.max_abs_pitch_deg < 15.0);
}
