//! Walks a world in closed loop (no IPC: the same controllers as the processes) once per seed,
//! two seeds at a time, and prints a line per run and the totals: how far, whether it fell, how
//! the walk ended, pauses, findings (and how many truth disagrees with), heading (true, by the
//! walker's odometry, and by the same odometry on the true joints).
//!
//! `cargo run --release -p system-tests --example walk_sweep -- [--world FILE] [--seconds S]
//! [--seeds A-B] [--noise COUNTS] [--config FILE]`

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use robot_model::{StackConfig, World};
use system_tests::{Outcome, walk};

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |flag: &str| args.iter().position(|a| a == flag).map(|i| args[i + 1].clone());
    let world = World::load_or_default(get("--world").as_deref().map(std::path::Path::new)).expect("world");
    let mut config =
        StackConfig::load_or_default(get("--config").as_deref().map(std::path::Path::new)).expect("config");
    if let Some(n) = get("--noise") {
        config.sensors.noise_counts = n.parse().expect("--noise");
    }
    let seconds: f64 = get("--seconds").map(|s| s.parse().expect("--seconds")).unwrap_or(120.0);
    let (a, b) = get("--seeds")
        .map(|s| {
            let (a, b) = s.split_once('-').unwrap_or((&s, &s));
            (a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap())
        })
        .unwrap_or((1, 8));
    let next = Arc::new(AtomicU64::new(a));
    let results: Arc<Mutex<Vec<(u64, Outcome)>>> = Arc::default();
    let threads: Vec<_> = (0..2)
        .map(|_| {
            let (next, results, world, config) = (next.clone(), results.clone(), world.clone(), config.clone());
            std::thread::spawn(move || {
                loop {
                    let seed = next.fetch_add(1, Ordering::SeqCst);
                    if seed > b {
                        break;
                    }
                    let o = walk(&world, &config, seconds, seed);
                    let false_findings = o.false_findings().count();
                    println!(
                        "seed {seed:3}: x {:5.2} y {:5.2} yaw {:6.1}° (odometry {:6.1}°, from true joints {:6.1}°) {:>16} fell {:5} cycles {:3} pauses {:3} holes {:2} findings {:2} false {:2} early-contact {}/{} in-hole {:.2} s roll {:.1} pitch {:.1} fell-at {:?}",
                        o.body_position[0],
                        o.body_position[1],
                        o.yaw_deg,
                        o.walker.odometry().heading.to_degrees(),
                        o.true_joint_odometry_deg,
                        o.walker.state().name(),
                        o.truth.fell,
                        o.walker.step_cycles,
                        o.walker.pauses,
                        o.walker.hole_replacements,
                        o.findings.len(),
                        false_findings,
                        o.early_touch_downs,
                        o.touch_downs,
                        o.truth.max_foot_in_hole_s,
                        o.truth.max_abs_roll_deg,
                        o.truth.max_abs_pitch_deg,
                        o.truth.fell_at_s,
                    );
                    let verbose = std::env::var_os("VERBOSE").is_some();
                    for f in &o.findings {
                        if verbose || f.false_alarm {
                            let what = if f.false_alarm { "false" } else { "real " };
                            println!("    {what} {} {} at {:.2} s, foot {:?}", f.finding, f.leg, f.sim_s, f.foot_world);
                        }
                    }
                    results.lock().unwrap().push((seed, o));
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let r = results.lock().unwrap();
    let n = r.len();
    let fell = r.iter().filter(|(_, o)| o.truth.fell).count();
    let cliff = r
        .iter()
        .filter(|(_, o)| o.walker.state() == ipc_types::WalkState::StoppedAtCliff)
        .count();
    let false_total: usize = r.iter().map(|(_, o)| o.false_findings().count()).sum();
    let pauses: u64 = r.iter().map(|(_, o)| o.walker.pauses).sum();
    let cycles: u64 = r.iter().map(|(_, o)| o.walker.step_cycles).sum();
    println!(
        "{n} runs: {fell} fell, {cliff} stopped at the cliff, {false_total} false findings ({:.2} a run), {pauses} pauses in {cycles} step cycles",
        false_total as f64 / n as f64
    );
}
