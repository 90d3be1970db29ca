//! Bidirectional RRT-Connect (Kuffner & LaValle 2000) over certified segments, then
//! shortcutting: the planner's complete fallback for narrow passages, shelves and bins.
//!
//! Every edge of either tree is a straight joint segment certified by the [`Space`]; a path
//! through the trees is therefore certified edge by edge, and shortcutting only replaces
//! sub-paths by certified segments.

use std::time::Instant;

use rand::{Rng, SeedableRng};

/// What the sampler needs of the world: bounds to sample in and certified checks.
pub trait Space {
    fn dof(&self) -> usize;
    /// Lower and upper sampling bounds per joint.
    fn bounds(&self) -> (&[f64], &[f64]);
    /// Whether configuration `q` is valid.
    fn is_valid(&self, q: &[f64]) -> bool;
    /// CERTIFIED: whether the straight segment `a -> b` is valid throughout.
    fn segment_is_valid(&self, a: &[f64], b: &[f64]) -> bool;
}

/// Settings of [`rrt_connect`], with documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct RrtSettings {
    /// Longest tree edge, Euclidean joint-space distance (radians, default 0.6).
    pub range: f64,
    /// Tree expansions before giving up (default 20,000).
    pub max_iterations: usize,
    /// Shortcut attempts on the found path (default 60).
    pub shortcut_attempts: usize,
    /// Seed of the sampler (default 0).
    pub seed: u64,
}

impl Default for RrtSettings {
    fn default() -> Self {
        RrtSettings {
            range: 0.6,
            max_iterations: 20_000,
            shortcut_attempts: 60,
            seed: 0,
        }
    }
}

impl RrtSettings {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.range.is_finite() && self.range > 0.0) {
            return Err(format!("rrt range must be positive, got {}", self.range));
        }
        if self.max_iterations == 0 {
            return Err("rrt max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

/// How a sampler run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RrtOutcome {
    /// A certified path from the start to one of the goals (index into the goal list).
    Found {
        path: Vec<Vec<f64>>,
        goal: usize,
        iterations: usize,
    },
    /// The iteration budget ran out.
    MaxIterations { iterations: usize },
    /// The deadline passed.
    Timeout { iterations: usize },
}

struct Tree {
    nodes: Vec<Vec<f64>>,
    parent: Vec<usize>,
    /// For the goal tree: which goal each node descends from.
    root: Vec<usize>,
}

impl Tree {
    fn new() -> Self {
        Tree {
            nodes: Vec::new(),
            parent: Vec::new(),
            root: Vec::new(),
        }
    }
    fn add(&mut self, q: Vec<f64>, parent: usize, root: usize) -> usize {
        self.nodes.push(q);
        self.parent.push(parent);
        self.root.push(root);
        self.nodes.len() - 1
    }
    fn nearest(&self, q: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = dist2(n, q);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }
    /// Nodes from the root down to `i`.
    fn branch(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.nodes[i].clone()];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            out.push(self.nodes[i].clone());
        }
        out.reverse();
        out
    }
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

/// Steps from the nearest node of `tree` towards `target` by at most `range`.
fn extend<S: Space + ?Sized>(space: &S, tree: &mut Tree, target: &[f64], range: f64) -> Extend {
    let near = tree.nearest(target);
    let from = &tree.nodes[near];
    let d = dist2(from, target).sqrt();
    let (to, reached) = if d <= range {
        (target.to_vec(), true)
    } else {
        (
            from.iter()
                .zip(target)
                .map(|(a, b)| a + (b - a) * range / d)
                .collect(),
            false,
        )
    };
    if !space.segment_is_valid(from, &to) {
        return Extend::Trapped;
    }
    let root = tree.root[near];
    let i = tree.add(to, near, root);
    if reached {
        Extend::Reached(i)
    } else {
        Extend::Advanced(i)
    }
}

/// Extends repeatedly towards `target` until it is reached, the way is blocked or `deadline`
/// passes (then `Trapped`: the nodes added so far stay in the tree).
fn connect<S: Space + ?Sized>(
    space: &S,
    tree: &mut Tree,
    target: &[f64],
    range: f64,
    deadline: Instant,
) -> Extend {
    loop {
        match extend(space, tree, target, range) {
            Extend::Advanced(_) if Instant::now() < deadline => continue,
            Extend::Advanced(_) => return Extend::Trapped,
            other => return other,
        }
    }
}

/// RRT-Connect from `start` to any of `goals` (all assumed valid), within `deadline`.
/// `branches[g]` (may be empty) is a certified chain leading into goal `g`, farthest first
/// (an approach path): it seeds the goal tree, so that the start tree needs to reach only its
/// first node.
pub fn rrt_connect<S: Space + ?Sized>(
    space: &S,
    start: &[f64],
    goals: &[Vec<f64>],
    branches: &[Vec<Vec<f64>>],
    settings: &RrtSettings,
    deadline: Instant,
) -> RrtOutcome {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed);
    let mut a = Tree::new();
    a.add(start.to_vec(), usize::MAX, 0);
    let mut b = Tree::new();
    for (g, q) in goals.iter().enumerate() {
        let mut parent = b.add(q.clone(), usize::MAX, g);
        for node in branches.get(g).into_iter().flatten().rev() {
            parent = b.add(node.clone(), parent, g);
        }
    }
    let (lo, hi) = space.bounds();
    let mut a_is_start = true;
    let mut sample = vec![0.0; space.dof()];
    for it in 0..settings.max_iterations {
        if Instant::now() >= deadline {
            return RrtOutcome::Timeout { iterations: it };
        }
        for (s, (l, h)) in sample.iter_mut().zip(lo.iter().zip(hi)) {
            *s = rng.random_range(*l..=*h);
        }
        if !space.is_valid(&sample) {
            continue;
        }
        let new = match extend(space, &mut a, &sample, settings.range) {
            Extend::Trapped => None,
            Extend::Reached(i) | Extend::Advanced(i) => Some(i),
        };
        if let Some(i) = new {
            let q = a.nodes[i].clone();
            if let Extend::Reached(j) = connect(space, &mut b, &q, settings.range, deadline) {
                let (s_tree, s_node, g_tree, g_node) = if a_is_start {
                    (&a, i, &b, j)
                } else {
                    (&b, j, &a, i)
                };
                let mut path = s_tree.branch(s_node);
                let mut tail = g_tree.branch(g_node);
                tail.reverse();
                path.extend(tail.into_iter().skip(1)); // the meeting node appears in both
                let goal = g_tree.root[g_node];
                return RrtOutcome::Found {
                    path,
                    goal,
                    iterations: it + 1,
                };
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    RrtOutcome::MaxIterations {
        iterations: settings.max_iterations,
    }
}

/// Random shortcutting: replaces sub-paths by certified straight segments.
pub fn shortcut<S: Space + ?Sized>(
    space: &S,
    path: &mut Vec<Vec<f64>>,
    attempts: usize,
    seed: u64,
    deadline: Instant,
) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5c0f);
    for _ in 0..attempts {
        if path.len() < 3 || Instant::now() >= deadline {
            return;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if space.segment_is_valid(&path[i], &path[j]) {
            path.drain(i + 1..j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-D square world with a wall x = 0.5 that has a gap at y in [0.45, 0.55]: a narrow
    /// passage. Segments are certified analytically (a segment is valid when it does not cross
    /// the wall outside the gap).
    struct Wall {
        lo: Vec<f64>,
        hi: Vec<f64>,
    }

    impl Space for Wall {
        fn dof(&self) -> usize {
            2
        }
        fn bounds(&self) -> (&[f64], &[f64]) {
            (&self.lo, &self.hi)
        }
        fn is_valid(&self, q: &[f64]) -> bool {
            let in_wall = (q[0] - 0.5).abs() < 0.01 && !(0.45..=0.55).contains(&q[1]);
            !in_wall
        }
        fn segment_is_valid(&self, a: &[f64], b: &[f64]) -> bool {
            // Sweep of the wall slab |x - 0.5| < 0.01 along the segment, exactly.
            let (x0, x1) = (a[0], b[0]);
            let (t0, t1) = if (x1 - x0).abs() < 1e-15 {
                if (x0 - 0.5).abs() < 0.01 {
                    (0.0, 1.0)
                } else {
                    return true;
                }
            } else {
                let ta = (0.49 - x0) / (x1 - x0);
                let tb = (0.51 - x0) / (x1 - x0);
                (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
            };
            if t0 > t1 {
                return true;
            }
            let y = |t: f64| a[1] + t * (b[1] - a[1]);
            (0.45..=0.55).contains(&y(t0)) && (0.45..=0.55).contains(&y(t1))
        }
    }

    #[test]
    fn rrt_connect_finds_a_certified_path_through_a_narrow_gap() {
        let w = Wall {
            lo: vec![0.0, 0.0],
            hi: vec![1.0, 1.0],
        };
        let deadline = Instant::now() + std::time::Duration::from_secs(10);
        for seed in 0..20 {
            let settings = RrtSettings {
                range: 0.1,
                seed,
                ..Default::default()
            };
            let goals = vec![vec![0.9, 0.1], vec![0.9, 0.9]];
            match rrt_connect(&w, &[0.1, 0.1], &goals, &[], &settings, deadline) {
                RrtOutcome::Found { mut path, goal, .. } => {
                    assert_eq!(path[0], vec![0.1, 0.1]);
                    assert_eq!(path.last().unwrap(), &goals[goal]);
                    assert!(path.windows(2).all(|s| w.segment_is_valid(&s[0], &s[1])));
                    let before = path.len();
                    shortcut(&w, &mut path, 100, seed, deadline);
                    assert!(path.len() <= before);
                    assert!(path.windows(2).all(|s| w.segment_is_valid(&s[0], &s[1])));
                }
                other => panic!("seed {seed}: {other:?}"),
            }
        }
    }

    #[test]
    fn a_goal_branch_through_the_gap_is_joined_by_the_start_tree() {
        let w = Wall {
            lo: vec![0.0, 0.0],
            hi: vec![1.0, 1.0],
        };
        // The chain leads from in front of the gap, through it, to the goal.
        let branch = vec![vec![0.3, 0.5], vec![0.45, 0.5], vec![0.6, 0.5]];
        let goals = vec![vec![0.9, 0.5]];
        let settings = RrtSettings {
            range: 0.1,
            max_iterations: 200,
            ..Default::default()
        };
        let deadline = Instant::now() + std::time::Duration::from_secs(10);
        match rrt_connect(
            &w,
            &[0.1, 0.1],
            &goals,
            std::slice::from_ref(&branch),
            &settings,
            deadline,
        ) {
            RrtOutcome::Found { path, goal, .. } => {
                assert_eq!(goal, 0);
                assert_eq!(path.last().unwrap(), &goals[0]);
                // The path ends with the branch, in order.
                let n = path.len();
                assert_eq!(&path[n - 4..n - 1], &branch[..]);
                assert!(path.windows(2).all(|s| w.segment_is_valid(&s[0], &s[1])));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn rrt_connect_reports_the_budget_when_the_goal_is_walled_off() {
        struct Closed;
        impl Space for Closed {
            fn dof(&self) -> usize {
                1
            }
            fn bounds(&self) -> (&[f64], &[f64]) {
                (&[0.0], &[1.0])
            }
            fn is_valid(&self, q: &[f64]) -> bool {
                (q[0] - 0.5).abs() > 0.1
            }
            fn segment_is_valid(&self, a: &[f64], b: &[f64]) -> bool {
                (a[0] < 0.4 && b[0] < 0.4) || (a[0] > 0.6 && b[0] > 0.6)
            }
        }
        let settings = RrtSettings {
            max_iterations: 500,
            ..Default::default()
        };
        let far = Instant::now() + std::time::Duration::from_secs(10);
        assert_eq!(
            rrt_connect(&Closed, &[0.1], &[vec![0.9]], &[], &settings, far),
            RrtOutcome::MaxIterations { iterations: 500 }
        );
        let past = Instant::now();
        assert!(matches!(
            rrt_connect(&Closed, &[0.1], &[vec![0.9]], &[], &settings, past),
            RrtOutcome::Timeout { .. }
        ));
    }
}
