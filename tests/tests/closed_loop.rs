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

/// The default world with the sensor noise at `noise_counts` (the rest of the model at its
/// defaults), the first four seeds (four robots, each with its own calibration and noise), 120 s
/// each: every run stops at the cliff without a fall, no foot stays in a hole longer than 0.5 s,
/// and at most one finding a run on average is false against truth.
fn the_default_world_holds_on_the_first_seeds(noise_counts: f32) {
    let world = World::parse(include_str!("../../worlds/default.toml"), "default.toml").unwrap();
    let mut config = StackConfig::default();
    config.sensors.noise_counts = noise_counts;
    let seeds = [1u64, 2, 3, 4];
    let runs = seeds.len();
    let outcomes: Vec<_> = std::thread::scope(|s| {
        let (world, config) = (&world, &config);
        let handles: Vec<_> = seeds
            .into_iter()
            .map(|seed| s.spawn(move || (seed, walk(world, config, 120.0, seed))))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut false_findings = 0;
    for (seed, o) in &outcomes {
        eprintln!(
            "noise {noise_counts} counts, seed {seed}: x {:.2} m, {:?}, in a hole at most {:.2} s, {} findings, {} false",
            o.body_position[0],
            o.walker.state(),
            o.truth.max_foot_in_hole_s,
            o.findings.len(),
            o.false_findings().count()
        );
        assert!(!o.truth.fell, "seed {seed} fell at {:?}", o.truth.fell_at_s);
        assert_eq!(o.walker.state(), ipc_types::WalkState::StoppedAtCliff, "seed {seed}");
        assert!(o.truth.max_foot_in_hole_s <= 0.5, "seed {seed}");
        false_findings += o.false_findings().count();
    }
    assert!(false_findings <= runs, "{false_findings} false findings in {runs} runs");
}

/// The short version of the README's sweep at the default sensor model.
#[test]
fn the_default_world_at_the_default_noise_holds_on_the_first_seeds() {
    the_default_world_holds_on_the_first_seeds(StackConfig::default().sensors.noise_counts);
}

/// ... and at twice its noise: a touch-down that looks perched on its first frames is looked at
/// again before its foot is re-placed (before the second look, these four runs made 7 false
/// findings, 4 of them on seed 1).
#[test]
fn the_default_world_at_twice_the_default_noise_holds_on_the_first_seeds() {
    the_default_world_holds_on_the_first_seeds(2.0 * StackConfig::default().sensors.noise_counts);
}

/// Seed 14 at twice the default noise: L1 slides off the cliff's edge while R1 steps down beyond
/// it, already below the ground. Sent back to its safe spot, R1 met the edge's wall from below,
/// hung on the rim and slid off, and the robot fell over the cliff at 31 s. Now it comes straight
/// down, finds no ground, and the robot backs off from the cliff.
#[test]
fn a_front_foot_caught_in_the_drop_beyond_the_cliff_edge_finds_the_cliff_instead_of_hanging_on_its_rim() {
    let world = World::parse(include_str!("../../worlds/default.toml"), "default.toml").unwrap();
    let mut config = StackConfig::default();
    config.sensors.noise_counts *= 2.0;
    let o = walk(&world, &config, 40.0, 14);
    assert!(!o.truth.fell, "fell at {:?}", o.truth.fell_at_s);
    assert_eq!(o.walker.state(), ipc_types::WalkState::StoppedAtCliff);
}

/// How far the heading swings within a step and while the correction turns the body back (°).
const HEADING_SWING_DEG: f32 = 1.0;

/// The short version of the flat-ground walk (paper Fig 8, first row: 3 pauses in 200 trials with
/// every sensor working): four seeds, 60 s each, at most 3 pauses per 200 step cycles and no false
/// finding; and the heading held within 5° per 20 m walked (the README's 320 s runs), plus the
/// degree it swings through within a step and while the correction turns the body back, which
/// does not shrink with the distance.
#[test]
fn pauses_are_rare_and_the_heading_is_held_on_flat_ground_with_every_sensor_working() {
    let world = flat();
    let outcomes: Vec<_> = std::thread::scope(|s| {
        let world = &world;
        let handles: Vec<_> = (1u64..=4)
            .map(|seed| s.spawn(move || (seed, walk(world, &StackConfig::default(), 60.0, seed))))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (mut cycles, mut pauses) = (0, 0);
    for (seed, o) in &outcomes {
        eprintln!(
            "seed {seed}: {:.2} m, {} step cycles, {} pauses, {} findings, heading {:.2}° (the walker's {:.2}°)",
            o.truth.distance_m,
            o.walker.step_cycles,
            o.walker.pauses,
            o.findings.len(),
            o.yaw_deg,
            o.walker.odometry().heading.to_degrees()
        );
        assert!(!o.truth.fell, "seed {seed} fell at {:?}", o.truth.fell_at_s);
        assert_eq!(o.false_findings().count(), 0, "seed {seed}");
        let allowed_deg = 5.0 * o.truth.distance_m / 20.0 + HEADING_SWING_DEG;
        assert!(
            o.yaw_deg.abs() <= allowed_deg,
            "seed {seed}: heading {:.2}° after {:.2} m (allowed {allowed_deg:.2}°)",
            o.yaw_deg,
            o.truth.distance_m
        );
        cycles += o.walker.step_cycles;
        pauses += o.walker.pauses;
    }
    assert!(cycles >= 200, "{cycles} step cycles");
    assert!(pauses * 200 <= 3 * cycles, "{pauses} pauses in {cycles} step cycles");
}
