//! Time parameterisation: a joint-space path in, a timed trajectory within joint velocity and
//! acceleration limits out, sampled at a fixed rate.
//!
//! Two steps, after Kunz & Stilman ("Time-optimal trajectory generation for path following with
//! bounded acceleration and velocity", RSS 2012) for the path and Pham & Pham ("A new approach to
//! time-optimal path parameterization based on reachability analysis", T-RO 2018) for the timing:
//! 1. interior waypoints get circular blends of bounded deviation, so that the path is
//!    continuously differentiable and the arm need not stop at every waypoint (with
//!    `blend_tolerance = 0` it stops at each corner instead);
//! 2. TOPP-RA on a grid over the path's arc length: a backward pass computes the controllable
//!    set of squared path speeds at every grid point, a forward pass takes the largest
//!    admissible path acceleration. Velocities are continuous; the trajectory starts and ends at
//!    rest.
//!
//! The blends leave the input polyline by at most `blend_tolerance` (joint-space distance): the
//! caller certifies the sampled output (its straight segments) again, and falls back to
//! `blend_tolerance = 0` when that fails. Samples are checked against the limits; if the grid
//! let one through (the constraints hold exactly at grid points), the grid is refined.

use nalgebra::DVector;

/// Settings of [`parameterize`], with documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingSettings {
    /// Output samples per second (default 100 Hz).
    pub sample_rate: f64,
    /// Largest distance (joint space, radians) of a blend from its corner (default 0.05).
    pub blend_tolerance: f64,
    /// Largest path length between TOPP-RA grid points (radians, default 0.01).
    pub grid_step: f64,
    /// Fraction of the limits the timing plans for, leaving room for discretisation (default 0.99).
    pub limit_margin: f64,
}

impl Default for TimingSettings {
    fn default() -> Self {
        TimingSettings {
            sample_rate: 100.0,
            blend_tolerance: 0.05,
            grid_step: 0.01,
            limit_margin: 0.99,
        }
    }
}

impl TimingSettings {
    pub fn validate(&self) -> Result<(), TimingError> {
        let bad = |what: &str| Err(TimingError::InvalidSettings(what.to_string()));
        if !(self.sample_rate.is_finite() && self.sample_rate > 0.0) {
            return bad("sample_rate must be positive");
        }
        if !(self.blend_tolerance.is_finite() && self.blend_tolerance >= 0.0) {
            return bad("blend_tolerance must be non-negative");
        }
        if !(self.grid_step.is_finite() && self.grid_step > 0.0) {
            return bad("grid_step must be positive");
        }
        if !(self.limit_margin > 0.0 && self.limit_margin <= 1.0) {
            return bad("limit_margin must be in (0, 1]");
        }
        Ok(())
    }
}

/// Why a path could not be timed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TimingError {
    #[error("invalid timing settings: {0}")]
    InvalidSettings(String),
    #[error("path is empty")]
    EmptyPath,
    #[error("waypoint {index} has {got} values, expected {expected}")]
    WrongJointCount {
        index: usize,
        expected: usize,
        got: usize,
    },
    #[error("limit of joint {joint} is not positive and finite: velocity {velocity}, acceleration {acceleration}")]
    BadLimits {
        joint: usize,
        velocity: f64,
        acceleration: f64,
    },
    #[error("waypoint {index} is not finite")]
    NotFinite { index: usize },
    #[error("no admissible timing found (grid refined {refinements} times)")]
    Infeasible { refinements: usize },
}

/// One sample of a timed trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPoint {
    pub time: f64,
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
}

/// A trajectory sampled at a fixed rate (the last sample at the end time).
#[derive(Debug, Clone, PartialEq)]
pub struct TimedTrajectory {
    pub points: Vec<TimedPoint>,
}

impl TimedTrajectory {
    pub fn duration(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time)
    }
}

/// A piece of the geometric path, parameterised by arc length `s` in `[0, length]`.
#[derive(Debug, Clone)]
enum Piece {
    Line {
        start: DVector<f64>,
        dir: DVector<f64>,
        length: f64,
    },
    /// `centre + radius (x cos(s / radius) + y sin(s / radius))`.
    Arc {
        centre: DVector<f64>,
        x: DVector<f64>,
        y: DVector<f64>,
        radius: f64,
        length: f64,
    },
}

impl Piece {
    fn length(&self) -> f64 {
        match self {
            Piece::Line { length, .. } | Piece::Arc { length, .. } => *length,
        }
    }
    /// Position, first and second derivative with respect to arc length.
    fn eval(&self, s: f64) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        match self {
            Piece::Line { start, dir, .. } => {
                (start + dir * s, dir.clone(), DVector::zeros(dir.len()))
            }
            Piece::Arc {
                centre,
                x,
                y,
                radius,
                ..
            } => {
                let a = s / radius;
                let (sn, cs) = a.sin_cos();
                (
                    centre + (x * cs + y * sn) * *radius,
                    y * cs - x * sn,
                    -(x * cs + y * sn) / *radius,
                )
            }
        }
    }
}

/// The path: polyline with circular blends at interior waypoints. Also says, per piece start,
/// whether the path's direction jumps there (an unblended corner, where the speed must be zero).
fn build_path(waypoints: &[DVector<f64>], blend_tolerance: f64) -> (Vec<Piece>, Vec<bool>) {
    let n = waypoints.len();
    let mut pieces = Vec::new();
    let mut corner_at_start = Vec::new();
    if n < 2 {
        return (pieces, corner_at_start);
    }
    // Blend of each interior waypoint: (arc start point, arc, arc end point) or None.
    type Blend = (DVector<f64>, Piece, DVector<f64>);
    let mut blends: Vec<Option<Blend>> = vec![None; n];
    for i in 1..n - 1 {
        let (a, b, c) = (&waypoints[i - 1], &waypoints[i], &waypoints[i + 1]);
        let (l1, l2) = ((b - a).norm(), (c - b).norm());
        let (y1, y2) = ((b - a) / l1, (c - b) / l2);
        let cos = y1.dot(&y2).clamp(-1.0, 1.0);
        let angle = cos.acos();
        if angle < 1e-9 || blend_tolerance == 0.0 || angle > std::f64::consts::PI - 1e-6 {
            continue;
        }
        let half = 0.5 * angle;
        // Distance from the corner to the blend's tangent points: bounded by half of each
        // neighbouring segment and by the deviation tolerance (Kunz & Stilman, eq. 3).
        let l = (0.5 * l1)
            .min(0.5 * l2)
            .min(blend_tolerance * half.sin() / (1.0 - half.cos()));
        let radius = l / half.tan();
        let bisector = (&y2 - &y1).normalize();
        let centre = b + bisector * (radius / half.cos());
        let p0 = b - &y1 * l;
        let x = (&p0 - &centre) / radius;
        let arc = Piece::Arc {
            centre,
            x,
            y: y1.clone(),
            radius,
            length: angle * radius,
        };
        blends[i] = Some((p0, arc, b + &y2 * l));
    }
    let mut cursor = waypoints[0].clone();
    for i in 1..n {
        let (end, next_blend) = match &blends[i] {
            Some((p0, arc, p1)) if i < n - 1 => (p0.clone(), Some((arc.clone(), p1.clone()))),
            _ => (waypoints[i].clone(), None),
        };
        let d = &end - &cursor;
        let len = d.norm();
        let corner = pieces.is_empty() || blends[i - 1].is_none();
        if len > 1e-12 {
            pieces.push(Piece::Line {
                start: cursor.clone(),
                dir: d / len,
                length: len,
            });
            corner_at_start.push(corner);
        }
        match next_blend {
            Some((arc, p1)) => {
                pieces.push(arc);
                corner_at_start.push(false);
                cursor = p1;
            }
            None => cursor = end,
        }
    }
    (pieces, corner_at_start)
}

/// Times a joint-space path within per-joint velocity and acceleration limits (radians per
/// second, per second squared), starting and ending at rest. See the module documentation.
pub fn parameterize(
    path: &[Vec<f64>],
    max_velocity: &[f64],
    max_acceleration: &[f64],
    settings: &TimingSettings,
) -> Result<TimedTrajectory, TimingError> {
    settings.validate()?;
    let dof = max_velocity.len();
    if path.is_empty() {
        return Err(TimingError::EmptyPath);
    }
    for (j, (&v, &a)) in max_velocity.iter().zip(max_acceleration).enumerate() {
        if !(v.is_finite() && v > 0.0 && a.is_finite() && a > 0.0) || max_acceleration.len() != dof
        {
            return Err(TimingError::BadLimits {
                joint: j,
                velocity: v,
                acceleration: a,
            });
        }
    }
    let mut waypoints: Vec<DVector<f64>> = Vec::with_capacity(path.len());
    for (i, q) in path.iter().enumerate() {
        if q.len() != dof {
            return Err(TimingError::WrongJointCount {
                index: i,
                expected: dof,
                got: q.len(),
            });
        }
        if !q.iter().all(|v| v.is_finite()) {
            return Err(TimingError::NotFinite { index: i });
        }
        let v = DVector::from_column_slice(q);
        // Repeated waypoints carry no motion.
        if waypoints
            .last()
            .is_none_or(|w: &DVector<f64>| (w - &v).norm() > 1e-12)
        {
            waypoints.push(v);
        }
    }
    let (pieces, corners) = build_path(&waypoints, settings.blend_tolerance);
    if pieces.is_empty() {
        let q = waypoints[0].as_slice().to_vec();
        return Ok(TimedTrajectory {
            points: vec![TimedPoint {
                time: 0.0,
                positions: q,
                velocities: vec![0.0; dof],
                accelerations: vec![0.0; dof],
            }],
        });
    }
    let mut step = settings.grid_step;
    for refinement in 0..6 {
        let vmax: Vec<f64> = max_velocity
            .iter()
            .map(|v| v * settings.limit_margin)
            .collect();
        let amax: Vec<f64> = max_acceleration
            .iter()
            .map(|a| a * settings.limit_margin)
            .collect();
        if let Some(traj) = topp_ra(&pieces, &corners, &vmax, &amax, step, settings.sample_rate) {
            if within_limits(&traj, max_velocity, max_acceleration) {
                return Ok(traj);
            }
        }
        let _ = refinement;
        step *= 0.5;
    }
    Err(TimingError::Infeasible { refinements: 6 })
}

/// Every sample within the limits, and the mean acceleration between consecutive samples too
/// (what a checker differencing the velocities sees).
fn within_limits(t: &TimedTrajectory, v: &[f64], a: &[f64]) -> bool {
    let samples = t.points.iter().all(|p| {
        p.velocities
            .iter()
            .zip(v)
            .all(|(x, l)| x.abs() <= l * (1.0 + 1e-9))
            && p.accelerations
                .iter()
                .zip(a)
                .all(|(x, l)| x.abs() <= l * (1.0 + 1e-9))
    });
    samples
        && t.points.windows(2).all(|w| {
            let h = w[1].time - w[0].time;
            w[0].velocities
                .iter()
                .zip(&w[1].velocities)
                .zip(a)
                .all(|((x, y), l)| (y - x).abs() <= l * h * (1.0 + 1e-9))
        })
}

/// One interval of the TOPP-RA grid, inside one piece: the path derivatives at both ends.
struct Interval {
    piece: usize,
    s0: f64,
    s1: f64,
    start: (DVector<f64>, DVector<f64>),
    end: (DVector<f64>, DVector<f64>),
}

/// The bounds on path acceleration `u` as lines in `x` (squared path speed): for every joint,
/// `-a <= dq u + ddq x <= a`. Returns (lower lines, upper lines) as (slope, intercept).
fn accel_lines(
    dq: &DVector<f64>,
    ddq: &DVector<f64>,
    amax: &[f64],
    lo: &mut Vec<(f64, f64)>,
    hi: &mut Vec<(f64, f64)>,
) {
    for j in 0..dq.len() {
        let (d, dd, a) = (dq[j], ddq[j], amax[j]);
        if d.abs() < 1e-12 {
            continue; // constrains x only; handled by x_max
        }
        // u in [(-a - dd x) / d, (a - dd x) / d] (swapped when d < 0).
        let (l, h) = ((-dd / d, -a / d), (-dd / d, a / d));
        if d > 0.0 {
            lo.push(l);
            hi.push(h);
        } else {
            lo.push(h);
            hi.push(l);
        }
    }
}

/// Largest squared path speed allowed by the velocity limits (and by joints that must not
/// accelerate where the path's first derivative vanishes).
fn x_max(dq: &DVector<f64>, ddq: &DVector<f64>, vmax: &[f64], amax: &[f64]) -> f64 {
    let mut x = f64::INFINITY;
    for j in 0..dq.len() {
        if dq[j].abs() > 1e-12 {
            x = x.min((vmax[j] / dq[j]).powi(2));
        } else if ddq[j].abs() > 1e-12 {
            x = x.min(amax[j] / ddq[j].abs());
        }
    }
    x
}

/// The acceleration bounds at an interval's end, written in the interval's (x, u): there the
/// squared speed is `x + 2 delta u`, so `-a <= (dq + 2 delta ddq) u + ddq x <= a`.
fn accel_lines_at_end(
    dq: &DVector<f64>,
    ddq: &DVector<f64>,
    delta: f64,
    amax: &[f64],
    lo: &mut Vec<(f64, f64)>,
    hi: &mut Vec<(f64, f64)>,
) {
    let shifted = dq + ddq * (2.0 * delta);
    accel_lines(&shifted, ddq, amax, lo, hi);
}

fn eval_lines(lines: &[(f64, f64)], x: f64, max: bool) -> f64 {
    let it = lines.iter().map(|(m, c)| m * x + c);
    if max {
        it.fold(f64::NEG_INFINITY, f64::max)
    } else {
        it.fold(f64::INFINITY, f64::min)
    }
}

fn topp_ra(
    pieces: &[Piece],
    corners: &[bool],
    vmax: &[f64],
    amax: &[f64],
    step: f64,
    rate: f64,
) -> Option<TimedTrajectory> {
    // Grid: every piece split evenly; grid point i is the start of interval i.
    let mut intervals: Vec<Interval> = Vec::new();
    let mut stops = Vec::new(); // per grid point: speed forced to zero
    for (k, piece) in pieces.iter().enumerate() {
        let m = (piece.length() / step).ceil().max(1.0) as usize;
        for i in 0..m {
            let s0 = piece.length() * i as f64 / m as f64;
            let s1 = piece.length() * (i + 1) as f64 / m as f64;
            let (_, dq0, ddq0) = piece.eval(s0);
            let (_, dq1, ddq1) = piece.eval(s1);
            stops.push(i == 0 && (k == 0 || corners[k]));
            intervals.push(Interval {
                piece: k,
                s0,
                s1,
                start: (dq0, ddq0),
                end: (dq1, ddq1),
            });
        }
    }
    stops.push(true);
    let last = pieces.len() - 1;
    let n = intervals.len() + 1;
    let offsets: Vec<f64> = pieces
        .iter()
        .scan(0.0, |acc, p| {
            let o = *acc;
            *acc += p.length();
            Some(o)
        })
        .collect();
    let mut svals: Vec<f64> = intervals
        .iter()
        .map(|iv| offsets[iv.piece] + iv.s0)
        .collect();
    svals.push(offsets[last] + pieces[last].length());
    let mut xmax = vec![f64::INFINITY; n];
    for (i, iv) in intervals.iter().enumerate() {
        xmax[i] = xmax[i].min(x_max(&iv.start.0, &iv.start.1, vmax, amax));
        xmax[i + 1] = xmax[i + 1].min(x_max(&iv.end.0, &iv.end.1, vmax, amax));
    }
    for (x, &stop) in xmax.iter_mut().zip(&stops) {
        if stop {
            *x = 0.0;
        }
    }

    // Backward pass: the controllable set [lo[i], hi[i]] of squared path speeds at each grid
    // point (the end is at rest).
    let mut lo = vec![0.0; n];
    let mut hi = vec![0.0; n];
    let mut lines_lo = Vec::new();
    let mut lines_hi = Vec::new();
    let constraints = |i: usize, lines_lo: &mut Vec<(f64, f64)>, lines_hi: &mut Vec<(f64, f64)>| {
        lines_lo.clear();
        lines_hi.clear();
        let iv = &intervals[i];
        accel_lines(&iv.start.0, &iv.start.1, amax, lines_lo, lines_hi);
        let (start_lo, start_hi) = (lines_lo.len(), lines_hi.len());
        accel_lines_at_end(
            &iv.end.0,
            &iv.end.1,
            iv.s1 - iv.s0,
            amax,
            lines_lo,
            lines_hi,
        );
        // On a straight piece the end's lines repeat the start's bit for bit; the bounds are
        // minima and maxima over the lines, so dropping the copies changes no value.
        if lines_lo[start_lo..] == lines_lo[..start_lo]
            && lines_hi[start_hi..] == lines_hi[..start_hi]
        {
            lines_lo.truncate(start_lo);
            lines_hi.truncate(start_hi);
        }
    };
    for i in (0..n - 1).rev() {
        let delta = svals[i + 1] - svals[i];
        constraints(i, &mut lines_lo, &mut lines_hi);
        // Reaching [lo, hi] of the next point: u in [(lo' - x) / 2d, (hi' - x) / 2d].
        lines_lo.push((-1.0 / (2.0 * delta), lo[i + 1] / (2.0 * delta)));
        lines_hi.push((-1.0 / (2.0 * delta), hi[i + 1] / (2.0 * delta)));
        let top = xmax[i];
        // {x : every lower line <= every upper line}: one linear inequality per pair, so the
        // controllable set is an interval computed exactly.
        let (mut a, mut b): (f64, f64) = (0.0, top);
        for &(ml, cl) in &lines_lo {
            for &(mh, ch) in &lines_hi {
                let (k, r) = (ml - mh, ch - cl);
                if k.abs() < 1e-15 {
                    if r < -1e-12 {
                        return None;
                    }
                } else if k > 0.0 {
                    b = b.min(r / k);
                } else {
                    a = a.max(r / k);
                }
            }
        }
        if a > b + 1e-12 {
            return None;
        }
        (lo[i], hi[i]) = (a, b.max(a));
    }
    if lo[0] > 1e-12 {
        return None;
    }

    // Forward pass: greedy largest path acceleration.
    let mut x = vec![0.0; n];
    let mut u = vec![0.0; n];
    for i in 0..n - 1 {
        let delta = svals[i + 1] - svals[i];
        constraints(i, &mut lines_lo, &mut lines_hi);
        let umax = eval_lines(&lines_hi, x[i], false).min((hi[i + 1] - x[i]) / (2.0 * delta));
        let umin = eval_lines(&lines_lo, x[i], true).max((lo[i + 1] - x[i]) / (2.0 * delta));
        u[i] = umax.max(umin.min(umax));
        x[i + 1] = (x[i] + 2.0 * delta * u[i])
            .clamp(lo[i + 1], hi[i + 1])
            .max(0.0);
        u[i] = (x[i + 1] - x[i]) / (2.0 * delta);
    }

    // Times of the grid points, then samples.
    let mut times = vec![0.0; n];
    for i in 0..n - 1 {
        let (v0, v1) = (x[i].sqrt(), x[i + 1].sqrt());
        let delta = svals[i + 1] - svals[i];
        times[i + 1] = times[i]
            + if v0 + v1 > 0.0 {
                2.0 * delta / (v0 + v1)
            } else {
                return None;
            };
    }
    let total = times[n - 1];
    let count = (total * rate).floor() as usize;
    let mut sample_times: Vec<f64> = (0..=count).map(|k| k as f64 / rate).collect();
    if total - sample_times.last().copied().unwrap_or(0.0) > 1e-9 {
        sample_times.push(total);
    }
    let mut points = Vec::with_capacity(sample_times.len());
    let mut i = 0;
    for &t in &sample_times {
        while i + 1 < n - 1 && times[i + 1] <= t {
            i += 1;
        }
        let tau = (t - times[i]).max(0.0);
        let v0 = x[i].sqrt();
        let ds = (v0 * tau + 0.5 * u[i] * tau * tau).clamp(0.0, svals[i + 1] - svals[i]);
        // Interval i uses path acceleration u[i] throughout.
        let sdot = (x[i] + 2.0 * u[i] * ds).max(0.0).sqrt();
        let iv = &intervals[i];
        let (q, dq, ddq) = pieces[iv.piece].eval((iv.s0 + ds).min(iv.s1));
        let vel = &dq * sdot;
        let acc = &dq * u[i] + &ddq * (sdot * sdot);
        // `+ 0.0` turns -0.0 into 0.0 (tidier output for people).
        points.push(TimedPoint {
            time: t,
            positions: q.as_slice().to_vec(),
            velocities: vel.iter().map(|v| v + 0.0).collect(),
            accelerations: acc.iter().map(|a| a + 0.0).collect(),
        });
    }
    // Exact end point, at rest.
    if let Some(p) = points.last_mut() {
        let (q, _, _) = pieces[last].eval(pieces[last].length());
        p.positions = q.as_slice().to_vec();
        p.velocities.iter_mut().for_each(|v| *v = 0.0);
    }
    Some(TimedTrajectory { points })
}
