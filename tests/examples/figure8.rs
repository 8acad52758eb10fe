//! The paper's Fig 8 on L1: its ground-contact decisions with four sets of working sensors (the
//! others disconnected and declared broken by its network), successes counted against truth and
//! the pauses L1's decisions cause, beside the paper's.
//!
//! `cargo run --release -p system-tests --example figure8 -- [--touch-downs N] [--seed S] [--config FILE]`

use robot_model::StackConfig;
use system_tests::{Fig8Sensors, fig8_row};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |flag: &str| args.iter().position(|a| a == flag).map(|i| args[i + 1].clone());
    let n: u32 = get("--touch-downs")
        .map(|s| s.parse().expect("--touch-downs"))
        .unwrap_or(200);
    let seed: u64 = get("--seed").map(|s| s.parse().expect("--seed")).unwrap_or(1);
    let config =
        StackConfig::load_or_default(get("--config").as_deref().map(std::path::Path::new)).unwrap_or_else(|e| {
            eprintln!("figure8: {e}");
            std::process::exit(2)
        });
    let rows: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = Fig8Sensors::ROWS
            .chunks(2)
            .map(|pair| {
                let config = &config;
                s.spawn(move || pair.iter().map(|r| fig8_row(config, *r, n, seed)).collect::<Vec<_>>())
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    println!(
        "| L1's working sensors | touch-downs | successes | pauses | false findings | paper: successes | paper: pauses |"
    );
    println!("|---|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {} | {} | {} | {} | 200/200 | {} |",
            r.sensors.name(),
            r.touch_downs,
            r.successes,
            r.pauses,
            r.false_findings,
            r.sensors.paper_pauses()
        );
    }
}
