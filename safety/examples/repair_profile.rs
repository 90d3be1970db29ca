//! Fixed-count runs of the UR10 repair benchmark's eight cases, for instruction counts under
//! callgrind and per-case times: `valgrind --tool=callgrind
//! target/release/examples/repair_profile 2` (every case repaired twice; the difference of the
//! counts of 2 and 1 rounds is one round of the eight repairs). The cases are the ones of
//! `benches/repair.rs` ("ur10 20-waypoint window"): the same seeds, scenes and paths. The time
//! budget is 1,000 s instead of 1 s so that the repairs do the same work under callgrind (about
//! 50 times slower) as at full speed, where none comes near 1 s.

use std::time::Instant;

use prophet_safety::repair::{repair, RepairSettings, RepairStatus};

#[allow(dead_code, unused_imports)]
#[path = "../tests/repair_ur10.rs"]
mod repair_ur10;

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let settings = RepairSettings {
        window_padding: 19,
        max_time: std::time::Duration::from_secs(1000),
        ..RepairSettings::default()
    };
    let cases = repair_ur10::ur10_bench_cases(&settings);
    let mut times = vec![Vec::new(); cases.len()];
    for _ in 1..rounds {
        for (k, (_, world, path, _)) in cases.iter().enumerate() {
            let start = Instant::now();
            let result = repair(world, path, repair_ur10::MARGIN, &settings).expect("repair");
            times[k].push(start.elapsed().as_secs_f64() * 1e3);
            assert_eq!(result.status, RepairStatus::Repaired);
        }
    }
    let mut medians = Vec::new();
    for ((seed, ..), t) in cases.iter().zip(&mut times) {
        t.sort_by(f64::total_cmp);
        if let Some(&median) = t.get(t.len() / 2) {
            println!(
                "case seed {seed}: median {median:.3} ms over {} runs",
                t.len()
            );
            medians.push(median);
        }
    }
    medians.sort_by(f64::total_cmp);
    if medians.len() == 8 {
        println!(
            "median over the eight cases (mean of the 4th and 5th): {:.3} ms",
            0.5 * (medians[3] + medians[4])
        );
    }
}
