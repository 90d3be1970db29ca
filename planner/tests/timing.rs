//! Time parameterisation against the analytic trapezoidal optimum and, over seeded random paths,
//! against the limits at every sample.

use prophet_planner::timing::{parameterize, TimingError, TimingSettings};
use rand::{Rng, SeedableRng};

/// The time-optimal duration of a rest-to-rest straight move of length `l` with path speed and
/// acceleration bounds `v` and `a`: a trapezoid, or a triangle when `l < v^2 / a`.
fn trapezoid(l: f64, v: f64, a: f64) -> f64 {
    if l >= v * v / a {
        l / v + v / a
    } else {
        2.0 * (l / a).sqrt()
    }
}

#[test]
fn a_straight_segment_takes_the_trapezoidal_optimum() {
    let settings = TimingSettings {
        limit_margin: 1.0,
        grid_step: 0.002,
        ..Default::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for case in 0..50 {
        let dof = 6;
        let a: Vec<f64> = (0..dof).map(|_| rng.random_range(-2.0..2.0)).collect();
        let b: Vec<f64> = (0..dof).map(|_| rng.random_range(-2.0..2.0)).collect();
        let vmax: Vec<f64> = (0..dof).map(|_| rng.random_range(0.5..3.0)).collect();
        let amax: Vec<f64> = (0..dof).map(|_| rng.random_range(0.5..10.0)).collect();
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        let l = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        let sv = d
            .iter()
            .zip(&vmax)
            .map(|(x, v)| v * l / x.abs())
            .fold(f64::INFINITY, f64::min);
        let sa = d
            .iter()
            .zip(&amax)
            .map(|(x, a)| a * l / x.abs())
            .fold(f64::INFINITY, f64::min);
        let expected = trapezoid(l, sv, sa);
        let t = parameterize(&[a.clone(), b.clone()], &vmax, &amax, &settings).unwrap();
        let got = t.duration();
        assert!(
            (got - expected).abs() <= 2e-3 * expected,
            "case {case}: {got} vs {expected}"
        );
        // Ends exactly at the goal, at rest.
        let end = t.points.last().unwrap();
        assert!(end
            .positions
            .iter()
            .zip(&b)
            .all(|(x, y)| (x - y).abs() < 1e-12));
        assert!(end.velocities.iter().all(|v| *v == 0.0));
    }
}

fn distance_to_polyline(p: &[f64], path: &[Vec<f64>]) -> f64 {
    path.windows(2)
        .map(|w| {
            let d: Vec<f64> = w[1].iter().zip(&w[0]).map(|(b, a)| b - a).collect();
            let dd: f64 = d.iter().map(|x| x * x).sum();
            let t = if dd > 0.0 {
                (p.iter()
                    .zip(&w[0])
                    .zip(&d)
                    .map(|((x, a), d)| (x - a) * d)
                    .sum::<f64>()
                    / dd)
                    .clamp(0.0, 1.0)
            } else {
                0.0
            };
            p.iter()
                .zip(&w[0])
                .zip(&d)
                .map(|((x, a), d)| (x - a - t * d).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn random_paths_respect_every_limit_at_every_sample_and_stay_near_the_polyline() {
    let settings = TimingSettings::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    for case in 0..300 {
        let dof = if case % 2 == 0 { 6 } else { 7 };
        let n = rng.random_range(2..8);
        let path: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..dof).map(|_| rng.random_range(-1.5..1.5)).collect())
            .collect();
        let vmax: Vec<f64> = (0..dof).map(|_| rng.random_range(0.5..3.2)).collect();
        let amax: Vec<f64> = (0..dof).map(|_| rng.random_range(1.0..15.0)).collect();
        let t = parameterize(&path, &vmax, &amax, &settings).unwrap();
        let dt = 1.0 / settings.sample_rate;
        assert_eq!(t.points[0].positions, path[0]);
        for (k, p) in t.points.iter().enumerate() {
            for j in 0..dof {
                assert!(
                    p.velocities[j].abs() <= vmax[j] * (1.0 + 1e-9),
                    "case {case} sample {k} joint {j} velocity"
                );
                assert!(
                    p.accelerations[j].abs() <= amax[j] * (1.0 + 1e-9),
                    "case {case} sample {k} joint {j} acceleration"
                );
            }
            assert!(
                distance_to_polyline(&p.positions, &path) <= settings.blend_tolerance + 1e-9,
                "case {case}"
            );
            if k + 1 < t.points.len() {
                let q = &t.points[k + 1];
                let h = q.time - p.time;
                assert!(
                    h > 0.0 && h <= dt + 1e-12,
                    "case {case}: sample spacing {h}"
                );
                // Continuous velocity: it changes no faster than the acceleration limit allows.
                #[allow(clippy::needless_range_loop)] // j names the joint in the message
                for j in 0..dof {
                    assert!(
                        (q.velocities[j] - p.velocities[j]).abs()
                            <= amax[j] * h * (1.0 + 1e-6) + 1e-9,
                        "case {case} joint {j} sample {k}/{}: v {} -> {} in {h}, a {} {}, amax {}",
                        t.points.len(),
                        p.velocities[j],
                        q.velocities[j],
                        p.accelerations[j],
                        q.accelerations[j],
                        amax[j]
                    );
                }
            }
        }
        let end = t.points.last().unwrap();
        assert!(end
            .positions
            .iter()
            .zip(path.last().unwrap())
            .all(|(a, b)| (a - b).abs() < 1e-9));
    }
}

#[test]
fn without_blends_the_arm_stops_at_each_corner() {
    let settings = TimingSettings {
        blend_tolerance: 0.0,
        sample_rate: 1000.0,
        ..Default::default()
    };
    let path = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
    let t = parameterize(&path, &[1.0, 1.0], &[2.0, 2.0], &settings).unwrap();
    // Near the corner the speed tends to zero; the path passes through the corner itself.
    let corner = &path[1];
    let gap = |q: &[f64]| {
        q.iter()
            .zip(corner)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let near = t
        .points
        .iter()
        .min_by(|a, b| gap(&a.positions).total_cmp(&gap(&b.positions)))
        .unwrap();
    assert!(gap(&near.positions) < 1e-3);
    let speed = near.velocities.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 0.1, "speed {speed} at the corner");
    // Two rest-to-rest unit moves with v = 1, a = 2: 1.5 s each.
    assert!(
        (t.duration() - 2.0 * trapezoid(1.0, 1.0, 2.0)).abs() < 0.01 * 3.0,
        "{}",
        t.duration()
    );
    // With blends it is faster.
    let blended =
        parameterize(&path, &[1.0, 1.0], &[2.0, 2.0], &TimingSettings::default()).unwrap();
    assert!(blended.duration() < t.duration());
}

#[test]
fn bad_input_is_a_typed_error() {
    let s = TimingSettings::default();
    assert_eq!(
        parameterize(&[], &[1.0], &[1.0], &s),
        Err(TimingError::EmptyPath)
    );
    assert!(matches!(
        parameterize(&[vec![0.0, 1.0]], &[1.0], &[1.0], &s),
        Err(TimingError::WrongJointCount { .. })
    ));
    assert!(matches!(
        parameterize(&[vec![f64::NAN]], &[1.0], &[1.0], &s),
        Err(TimingError::NotFinite { .. })
    ));
    assert!(matches!(
        parameterize(&[vec![0.0], vec![1.0]], &[0.0], &[1.0], &s),
        Err(TimingError::BadLimits { .. })
    ));
    let bad = TimingSettings {
        sample_rate: 0.0,
        ..Default::default()
    };
    assert!(matches!(
        parameterize(&[vec![0.0]], &[1.0], &[1.0], &bad),
        Err(TimingError::InvalidSettings(_))
    ));
    // A single configuration is a one-point trajectory.
    let t = parameterize(&[vec![0.3, 0.4]], &[1.0, 1.0], &[1.0, 1.0], &s).unwrap();
    assert_eq!(t.points.len(), 1);
    assert_eq!(t.duration(), 0.0);
}
