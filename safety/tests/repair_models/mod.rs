//! Analytic models for the repair tests: a point robot in joint space among balls, whose
//! distances and gradients are exact and whose segment check is certified by conservative
//! advancement with the exact Lipschitz constant 1 (a point of joint space moves by |dq|).

#![allow(dead_code)]

use prophet_safety::repair::RepairModel;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A ball obstacle in joint space.
#[derive(Debug, Clone)]
pub struct Ball {
    pub center: Vec<f64>,
    pub radius: f64,
}

/// A point robot whose configuration is its position, among ball obstacles.
#[derive(Debug, Clone)]
pub struct PointRobot {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub balls: Vec<Ball>,
}

pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl PointRobot {
    fn ball_distance(ball: &Ball, q: &[f64]) -> (f64, Vec<f64>) {
        let diff: Vec<f64> = q.iter().zip(&ball.center).map(|(a, c)| a - c).collect();
        let len = norm(&diff);
        let gradient = if len > 0.0 {
            diff.iter().map(|d| d / len).collect()
        } else {
            let mut g = vec![0.0; q.len()];
            g[0] = 1.0;
            g
        };
        (len - ball.radius, gradient)
    }

    /// Signed distance of configuration `q` to the closest ball.
    pub fn clearance(&self, q: &[f64]) -> f64 {
        self.balls
            .iter()
            .map(|b| Self::ball_distance(b, q).0)
            .fold(f64::INFINITY, f64::min)
    }

    /// Exact (closed-form) smallest signed distance over the segment qa -> qb: the
    /// point-to-segment distance of every ball centre minus its radius. Independent of the
    /// conservative advancement in `segment_is_safe`.
    pub fn exact_segment_clearance(&self, qa: &[f64], qb: &[f64]) -> f64 {
        let ab: Vec<f64> = qb.iter().zip(qa).map(|(b, a)| b - a).collect();
        let len2: f64 = ab.iter().map(|x| x * x).sum();
        self.balls
            .iter()
            .map(|ball| {
                let ac: Vec<f64> = ball.center.iter().zip(qa).map(|(c, a)| c - a).collect();
                let t = if len2 > 0.0 {
                    (ac.iter().zip(&ab).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let closest: Vec<f64> = ac.iter().zip(&ab).map(|(c, d)| c - t * d).collect();
                norm(&closest) - ball.radius
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl RepairModel for PointRobot {
    fn dof(&self) -> usize {
        self.lower.len()
    }

    fn joint_limits(&self) -> (Vec<f64>, Vec<f64>) {
        (self.lower.clone(), self.upper.clone())
    }

    fn active_constraints(&self, q: &[f64], activation: f64, out: &mut Vec<(f64, Vec<f64>)>) {
        out.clear();
        for ball in &self.balls {
            let (d, g) = Self::ball_distance(ball, q);
            if d < activation {
                out.push((d, g));
            }
        }
    }

    /// Conservative advancement: the clearance is 1-Lipschitz in q, so from parameter t with
    /// clearance d the segment (length L) is safe up to t + (d - margin) / L.
    fn segment_is_safe(&self, qa: &[f64], qb: &[f64], margin: f64) -> bool {
        let length = norm(&qb.iter().zip(qa).map(|(b, a)| b - a).collect::<Vec<_>>());
        let mut t = 0.0;
        let mut q = qa.to_vec();
        for _ in 0..100_000 {
            for ((x, a), b) in q.iter_mut().zip(qa).zip(qb) {
                *x = a + t * (b - a);
            }
            let d = self.clearance(&q);
            if d < margin {
                return false;
            }
            if length == 0.0 || t >= 1.0 {
                return true;
            }
            let advance = (d - margin) / length;
            if advance < 1e-12 {
                // Touching the margin: cannot advance, report unsafe (conservative).
                return false;
            }
            t = (t + advance).min(1.0);
        }
        false
    }
}

/// A scene that is solvable by construction: disjoint balls separated by `gap`, all at least
/// `wall` from the joint limits, so the free space of a point robot is connected.
pub fn solvable_scene(rng: &mut ChaCha8Rng, dim: usize, balls: usize) -> PointRobot {
    let half = std::f64::consts::PI;
    let gap = 0.3;
    let wall = 0.4;
    let mut placed: Vec<Ball> = Vec::new();
    let mut attempts = 0;
    while placed.len() < balls && attempts < 10_000 {
        attempts += 1;
        let radius = rng.random_range(0.3..0.8);
        let reach = half - radius - wall;
        let center: Vec<f64> = (0..dim).map(|_| rng.random_range(-reach..reach)).collect();
        let clear = placed.iter().all(|b| {
            let d = norm(
                &b.center
                    .iter()
                    .zip(&center)
                    .map(|(a, c)| a - c)
                    .collect::<Vec<_>>(),
            );
            d >= b.radius + radius + gap
        });
        if clear {
            placed.push(Ball { center, radius });
        }
    }
    PointRobot {
        lower: vec![-half; dim],
        upper: vec![half; dim],
        balls: placed,
    }
}

/// A straight path of `waypoints` evenly spaced waypoints between two configurations with
/// clearance >= 0.1 whose segment cuts at least 0.05 deep into a ball.
pub fn unsafe_straight_path(
    rng: &mut ChaCha8Rng,
    robot: &PointRobot,
    waypoints: usize,
) -> Option<Vec<Vec<f64>>> {
    let dim = robot.lower.len();
    for _ in 0..10_000 {
        let sample = |rng: &mut ChaCha8Rng| -> Vec<f64> {
            (0..dim)
                .map(|j| rng.random_range(robot.lower[j]..robot.upper[j]))
                .collect()
        };
        let a = sample(rng);
        let b = sample(rng);
        if robot.clearance(&a) < 0.1 || robot.clearance(&b) < 0.1 {
            continue;
        }
        if robot.exact_segment_clearance(&a, &b) > -0.05 {
            continue;
        }
        let path = (0..waypoints)
            .map(|i| {
                let t = i as f64 / (waypoints - 1) as f64;
                a.iter().zip(&b).map(|(x, y)| x + t * (y - x)).collect()
            })
            .collect();
        return Some(path);
    }
    None
}

pub fn seeded(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
