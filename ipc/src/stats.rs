//! [`ServerStats`]: counters by outcome and a window of recent in-server latencies, shared by
//! the worker threads (the answer to a stats request).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::messages::{Stats, Status};

/// Latencies kept for the percentiles.
pub const LATENCY_WINDOW: usize = 4096;

#[derive(Debug)]
pub struct ServerStats {
    started: Instant,
    requests: AtomicU64,
    solved: AtomicU64,
    no_plan: AtomicU64,
    rejected: AtomicU64,
    updates: AtomicU64,
    internal_errors: AtomicU64,
    /// Ring buffer of microseconds and the next slot.
    latencies: Mutex<(Vec<f64>, usize)>,
    workers: u32,
    scenes: u32,
}

impl ServerStats {
    pub fn new(workers: usize, scenes: usize) -> Self {
        ServerStats {
            started: Instant::now(),
            requests: AtomicU64::new(0),
            solved: AtomicU64::new(0),
            no_plan: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
            updates: AtomicU64::new(0),
            internal_errors: AtomicU64::new(0),
            latencies: Mutex::new((Vec::with_capacity(LATENCY_WINDOW), 0)),
            workers: workers as u32,
            scenes: scenes as u32,
        }
    }

    /// Counts one answered request.
    pub fn record(&self, status: Status, is_update: bool, is_plan: bool, latency: Duration) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        let counter = match status as u32 {
            0 if is_update => Some(&self.updates),
            0 if is_plan => Some(&self.solved),
            0 => None,
            1..=99 => Some(&self.no_plan),
            200.. => Some(&self.internal_errors),
            _ => Some(&self.rejected),
        };
        if let Some(c) = counter {
            c.fetch_add(1, Ordering::Relaxed);
        }
        let us = latency.as_secs_f64() * 1e6;
        let mut l = self.latencies.lock().expect("stats lock");
        let (buf, next) = &mut *l;
        if buf.len() < LATENCY_WINDOW {
            buf.push(us);
        } else {
            buf[*next] = us;
        }
        *next = (*next + 1) % LATENCY_WINDOW;
    }

    /// The counters now.
    pub fn snapshot(&self) -> Stats {
        let mut window = self.latencies.lock().expect("stats lock").0.clone();
        // The p50, p99 and max of the window as a sort would give them, by selection (O(n)
        // rather than sorting 4096 samples per stats request).
        let (p50, p99, max) = percentiles(&mut window);
        Stats {
            requests: self.requests.load(Ordering::Relaxed),
            solved: self.solved.load(Ordering::Relaxed),
            no_plan: self.no_plan.load(Ordering::Relaxed),
            rejected: self.rejected.load(Ordering::Relaxed),
            updates: self.updates.load(Ordering::Relaxed),
            internal_errors: self.internal_errors.load(Ordering::Relaxed),
            workers: self.workers,
            scenes: self.scenes,
            latency_p50_us: p50,
            latency_p99_us: p99,
            latency_max_us: max,
            uptime_s: self.started.elapsed().as_secs_f64(),
        }
    }
}

/// The values at ranks `round((n - 1) p)` for p = 0.5 and 0.99, and the largest, of `v` in
/// ascending order (0 for an empty window); reorders `v`.
pub fn percentiles(v: &mut [f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let rank = |p: f64| ((v.len() - 1) as f64 * p).round() as usize;
    let (i50, i99) = (rank(0.5), rank(0.99));
    let (_, &mut p50, upper) = v.select_nth_unstable_by(i50, f64::total_cmp);
    let (p99, max) = if i99 == i50 {
        (p50, upper.iter().copied().fold(p50, f64::max))
    } else {
        let (_, &mut p99, top) = upper.select_nth_unstable_by(i99 - i50 - 1, f64::total_cmp);
        (p99, top.iter().copied().fold(p99, f64::max))
    };
    (p50, p99, max)
}
