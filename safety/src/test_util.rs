//! Helpers shared by the crate's unit tests.

use parry3d_f64::math::Vector;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A direction uniform on the unit sphere (rejection sampling in the unit ball, away from the
/// centre).
pub fn random_dir(rng: &mut ChaCha8Rng) -> Vector {
    loop {
        let v = random_point(rng);
        if v.length() > 0.1 && v.length() < 1.0 {
            return v.normalize();
        }
    }
}

/// A point uniform in the cube [-1, 1]^3.
pub fn random_point(rng: &mut ChaCha8Rng) -> Vector {
    Vector::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
}
