//! Kinematics benchmarks: `cargo bench -p prophet-ik --bench kinematics`.
//! Inputs are seeded random configurations within the limits; each iteration cycles through them.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Isometry3;
use prophet_ik::{
    Chain, IkSolver, IkTolerances, NumericIk, NumericIkSettings, RobotModel, Solutions, UrIk,
};
use rand::{Rng, SeedableRng};

fn chain(urdf: &str, base: &str, tip: &str) -> Chain {
    let path = format!("{}/../scenes/robots/{urdf}", env!("CARGO_MANIFEST_DIR"));
    RobotModel::from_urdf_file(path)
        .unwrap()
        .chain(base, tip)
        .unwrap()
}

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

fn kinematics(c: &mut Criterion) {
    let ur10 = chain("ur10/ur10.urdf", "base_link", "tool0");
    let panda = chain("panda/panda.urdf", "panda_link0", "panda_hand_tcp");
    let qs = configs(&ur10, 1024, 1);
    let mut frames = ur10.new_frames();
    let mut i = 0;
    c.bench_function("ur10 fk all links", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            ur10.frames_into(black_box(&qs[i]), &mut frames);
            black_box(&frames);
        })
    });
    c.bench_function("ur10 tcp jacobian", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            black_box(ur10.tcp_jacobian(black_box(&qs[i])))
        })
    });

    let targets: Vec<Isometry3<f64>> = qs.iter().map(|q| ur10.tcp_pose(q)).collect();
    let ur_ik = UrIk::new(ur10.clone(), IkTolerances::default()).unwrap();
    let mut roots = Vec::with_capacity(8);
    c.bench_function("ur10 analytic ik, 8 roots", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            roots.clear();
            ur_ik.roots(black_box(&targets[i]), &mut roots);
            black_box(&roots);
        })
    });
    c.bench_function(
        "ur10 analytic ik, all solutions (up to 8, nearest 2pi branches, limits, sorted)",
        |b| {
            b.iter(|| {
                i = (i + 1) % targets.len();
                black_box(ur_ik.solve(black_box(&targets[i]), None).unwrap())
            })
        },
    );

    let mut solutions = Solutions::with_capacity(6, 8);
    c.bench_function(
        "ur10 analytic ik, all solutions into a reused buffer (solve_into)",
        |b| {
            b.iter(|| {
                i = (i + 1) % targets.len();
                ur_ik
                    .solve_into(black_box(&targets[i]), None, &mut solutions)
                    .unwrap();
                black_box(&solutions);
            })
        },
    );

    let num = NumericIk::new(ur10.clone(), NumericIkSettings::default()).unwrap();
    c.bench_function("ur10 numerical ik, first solution", |b| {
        b.iter(|| {
            i = (i + 1) % targets.len();
            black_box(num.solve(black_box(&targets[i]), None).ok())
        })
    });
    let pq = configs(&panda, 1024, 2);
    let ptargets: Vec<Isometry3<f64>> = pq.iter().map(|q| panda.tcp_pose(q)).collect();
    let pnum = NumericIk::new(panda.clone(), NumericIkSettings::default()).unwrap();
    c.bench_function("panda numerical ik, first solution", |b| {
        b.iter(|| {
            i = (i + 1) % ptargets.len();
            black_box(pnum.solve(black_box(&ptargets[i]), None).ok())
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
