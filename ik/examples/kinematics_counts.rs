//! Calls one kinematics function a fixed number of times on the benchmark's inputs, for
//! instruction counts that do not depend on machine load:
//!
//! ```text
//! cargo build --release -p prophet-ik --example kinematics_counts
//! valgrind --tool=callgrind --toggle-collect='*kinematics_counts*run*' \
//!     target/release/examples/kinematics_counts solve 20000
//! ```
//!
//! Divide the collected instructions by the count. Names: fk, jacobian, roots, solve, solve_into.
//! With a third argument `time`, it instead times batches of `count` calls and prints the
//! fastest and the median batch per call (the fastest batch is the one least disturbed by other
//! work on a shared machine).

use std::hint::black_box;

use nalgebra::Isometry3;
use prophet_ik::{Chain, IkSolver, IkTolerances, RobotModel, Solutions, UrIk};
use rand::{Rng, SeedableRng};

fn configs(chain: &Chain, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            chain
                .joints()
                .iter()
                .map(|j| rng.random_range(j.limits.lower.max(-3.1)..=j.limits.upper.min(3.1)))
                .collect()
        })
        .collect()
}

#[inline(never)]
fn run(
    what: &str,
    n: usize,
    chain: &Chain,
    ik: &UrIk,
    qs: &[Vec<f64>],
    targets: &[Isometry3<f64>],
) {
    let mut frames = chain.new_frames();
    let mut roots = Vec::with_capacity(8);
    let mut solutions = Solutions::with_capacity(6, 8);
    for k in 0..n {
        let i = k % qs.len();
        match what {
            "fk" => {
                chain.frames_into(black_box(&qs[i]), &mut frames);
                black_box(&frames);
            }
            "jacobian" => {
                black_box(chain.tcp_jacobian(black_box(&qs[i])));
            }
            "roots" => {
                roots.clear();
                ik.roots(black_box(&targets[i]), &mut roots);
                black_box(&roots);
            }
            "solve" => {
                black_box(ik.solve(black_box(&targets[i]), None).unwrap());
            }
            "solve_into" => {
                ik.solve_into(black_box(&targets[i]), None, &mut solutions)
                    .unwrap();
                black_box(&solutions);
            }
            other => panic!("unknown function {other:?}"),
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or_else(|| "fk".into());
    let n: usize = args.next().map_or(20_000, |s| s.parse().expect("a count"));
    let path = format!(
        "{}/../scenes/robots/ur10/ur10.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    let chain = RobotModel::from_urdf_file(path)
        .unwrap()
        .chain("base_link", "tool0")
        .unwrap();
    let qs = configs(&chain, 1024, 1);
    let targets: Vec<Isometry3<f64>> = qs.iter().map(|q| chain.tcp_pose(q)).collect();
    let ik = UrIk::new(chain.clone(), IkTolerances::default()).unwrap();
    if args.next().as_deref() == Some("time") {
        let mut per_call: Vec<f64> = (0..200)
            .map(|_| {
                let start = std::time::Instant::now();
                run(&what, n, &chain, &ik, &qs, &targets);
                start.elapsed().as_secs_f64() * 1e9 / n as f64
            })
            .collect();
        per_call.sort_by(f64::total_cmp);
        println!(
            "{what}: fastest batch {:.1} ns per call, median {:.1} ns ({} batches of {n})",
            per_call[0],
            per_call[per_call.len() / 2],
            per_call.len()
        );
    } else {
        run(&what, n, &chain, &ik, &qs, &targets);
    }
}
