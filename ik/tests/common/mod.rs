#![allow(dead_code)]
use prophet_ik::{Chain, RobotModel};
use rand::{Rng, SeedableRng};

pub fn repo_path(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

/// The three shipped robots: (name, urdf, base, tip).
pub const ROBOTS: [(&str, &str, &str, &str); 3] = [
    ("ur10", "scenes/robots/ur10/ur10.urdf", "base_link", "tool0"),
    ("ur5", "scenes/robots/ur5/ur5.urdf", "base_link", "tool0"),
    (
        "panda",
        "scenes/robots/panda/panda.urdf",
        "panda_link0",
        "panda_hand_tcp",
    ),
];

pub fn chain(name: &str) -> Chain {
    let (_, urdf, base, tip) = ROBOTS.iter().find(|r| r.0 == name).expect("known robot");
    RobotModel::from_urdf_file(repo_path(urdf))
        .unwrap()
        .chain(base, tip)
        .unwrap()
}

pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

/// A configuration drawn uniformly within the joint limits.
pub fn random_q(chain: &Chain, rng: &mut impl Rng) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| rng.random_range(j.limits.lower..=j.limits.upper))
        .collect()
}
