//! [`CoreWatch`]: a polling worker that finds its core taken by another busy thread moves off it.
//!
//! The worker that holds the poll turn (`turn.rs`) yield-spins on the port (`backoff.rs`) and
//! yields once after each answer. A yield with nothing else runnable on its core returns in
//! about half a microsecond; one that lets another thread run returns only when that thread
//! yields or blocks in turn. When most of the leader's recent yields are long while it is the
//! only worker answering, it shares its core with a busy thread: typically the very client it
//! answers, when the scheduler has put both on one core. Every answer then costs two context
//! switches through the scheduler (about 5 µs on the benchmark host, docs/PERFORMANCE.md,
//! service section) where a client on its own core sees it at once. The worker then narrows its
//! own CPU mask to the CPUs it was allowed at start minus the one it runs on, and the kernel
//! migrates it. A later verdict on the new core moves it again (the earlier core allowed again),
//! at most once per `min_interval`.
//!
//! Concurrency is not sharing: a verdict is only taken over a window in which no other worker
//! answered (with several clients, long yields are expected and the scheduler's own balancing
//! is what spreads the workers). Linux only (`sched_getcpu`, `sched_setaffinity`); elsewhere the
//! watch never moves anything.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tracing::info;

/// Settings of the [`CoreWatch`] of each worker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacementSettings {
    /// Watch and move (default true; nothing happens off Linux or with one allowed CPU).
    pub move_off_shared_core: bool,
    /// A yield that took longer than this let another thread run (default 2 µs; a bare
    /// `sched_yield` is about 0.5 µs on the benchmark host, a switch there and back 2.5-6 µs).
    pub long_yield: Duration,
    /// Yields per verdict (default 64).
    pub window: u32,
    /// Moves when at least this share of a window's yields were long (default 0.75).
    pub long_share: f64,
    /// At least this long between two moves of one worker (default 50 ms).
    pub min_interval: Duration,
}

impl Default for PlacementSettings {
    fn default() -> Self {
        PlacementSettings {
            move_off_shared_core: true,
            long_yield: Duration::from_micros(2),
            window: 64,
            long_share: 0.75,
            min_interval: Duration::from_millis(50),
        }
    }
}

impl PlacementSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.window == 0 {
            return Err("placement: window must be positive".into());
        }
        if !(self.long_share > 0.0 && self.long_share <= 1.0) {
            return Err("placement: long_share must be in (0, 1]".into());
        }
        if self.long_yield.is_zero() {
            return Err("placement: long_yield must be positive".into());
        }
        Ok(())
    }
}

/// Answers counted over all workers, so that a worker can tell whether another one answered
/// during its window.
#[derive(Debug, Default)]
pub(crate) struct AnswerCount(AtomicU64);

impl AnswerCount {
    pub(crate) fn add(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// What one worker has seen of its yields since its last verdict.
#[derive(Debug)]
pub(crate) struct CoreWatch {
    settings: PlacementSettings,
    /// The CPUs this worker may run on, as when it started; `None`: it never moves.
    allowed: Option<os::CpuMask>,
    yields: u32,
    long: u32,
    /// All workers' answers, and this worker's, at the start of the window.
    answers_at_start: u64,
    mine: u64,
    last_move: Option<Instant>,
    moves: u64,
}

impl CoreWatch {
    pub(crate) fn new(settings: PlacementSettings) -> CoreWatch {
        let allowed = if settings.move_off_shared_core {
            os::allowed().filter(|m| m.count() >= 2)
        } else {
            None
        };
        CoreWatch {
            settings,
            allowed,
            yields: 0,
            long: 0,
            answers_at_start: 0,
            mine: 0,
            last_move: None,
            moves: 0,
        }
    }

    /// This worker answered a request (call after `AnswerCount::add`).
    pub(crate) fn answered(&mut self) {
        self.mine += 1;
    }

    /// One yield took `took`; at the end of a window, moves off the core if it was shared.
    /// Returns the CPU it left when it moved.
    pub(crate) fn yielded(&mut self, took: Duration, all: &AnswerCount) -> Option<usize> {
        self.allowed.as_ref()?;
        if self.yields == 0 {
            self.answers_at_start = all.get() - self.mine;
        }
        self.yields += 1;
        self.long += u32::from(took > self.settings.long_yield);
        if self.yields < self.settings.window {
            return None;
        }
        let others_answered = all.get() - self.mine != self.answers_at_start;
        let shared = f64::from(self.long) >= self.settings.long_share * f64::from(self.yields);
        self.yields = 0;
        self.long = 0;
        let due = self
            .last_move
            .is_none_or(|t| t.elapsed() >= self.settings.min_interval);
        if !shared || others_answered || !due {
            return None;
        }
        let from = os::current_cpu()?;
        let allowed = self.allowed.as_ref()?;
        if !os::restrict(allowed, from) {
            return None;
        }
        self.last_move = Some(Instant::now());
        self.moves += 1;
        info!(
            from_cpu = from,
            moves = self.moves,
            "prophet serve: polling worker moved off a shared core"
        );
        Some(from)
    }
}

#[cfg(target_os = "linux")]
mod os {
    use nix::sched::{sched_getaffinity, sched_getcpu, sched_setaffinity, CpuSet};
    use nix::unistd::Pid;

    /// The CPUs a thread may run on.
    #[derive(Debug, Clone)]
    pub(super) struct CpuMask(CpuSet);

    impl CpuMask {
        pub(super) fn count(&self) -> usize {
            (0..CpuSet::count()).filter(|&c| self.contains(c)).count()
        }

        pub(super) fn contains(&self, cpu: usize) -> bool {
            self.0.is_set(cpu).unwrap_or(false)
        }
    }

    /// The calling thread's CPU mask.
    pub(super) fn allowed() -> Option<CpuMask> {
        sched_getaffinity(Pid::from_raw(0)).ok().map(CpuMask)
    }

    pub(super) fn current_cpu() -> Option<usize> {
        sched_getcpu().ok()
    }

    /// Lets the calling thread run on `allowed` except `cpu`; false when that leaves nothing or
    /// the kernel refuses.
    pub(super) fn restrict(allowed: &CpuMask, cpu: usize) -> bool {
        let mut mask = allowed.0;
        if mask.unset(cpu).is_err() || (CpuMask(mask)).count() == 0 {
            return false;
        }
        sched_setaffinity(Pid::from_raw(0), &mask).is_ok()
    }
}

#[cfg(not(target_os = "linux"))]
mod os {
    /// No CPU masks off Linux: the watch never moves.
    #[derive(Debug, Clone)]
    pub(super) struct CpuMask;

    impl CpuMask {
        pub(super) fn count(&self) -> usize {
            0
        }
    }

    pub(super) fn allowed() -> Option<CpuMask> {
        None
    }

    pub(super) fn current_cpu() -> Option<usize> {
        None
    }

    pub(super) fn restrict(_: &CpuMask, _: usize) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch(window: u32) -> CoreWatch {
        CoreWatch::new(PlacementSettings {
            window,
            min_interval: Duration::ZERO,
            ..Default::default()
        })
    }

    #[test]
    fn default_settings_are_valid_and_bad_ones_are_named() {
        assert!(PlacementSettings::default().validate().is_ok());
        let bad = PlacementSettings {
            long_share: 1.5,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().contains("long_share"));
        let bad = PlacementSettings {
            window: 0,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().contains("window"));
    }

    #[test]
    fn short_yields_never_move_a_worker() {
        let all = AnswerCount::default();
        let mut w = watch(8);
        for _ in 0..1000 {
            assert_eq!(w.yielded(Duration::from_nanos(500), &all), None);
        }
        assert_eq!(w.moves, 0);
    }

    #[test]
    fn long_yields_while_other_workers_answer_are_concurrency_not_sharing() {
        let all = AnswerCount::default();
        let mut w = watch(8);
        for _ in 0..100 {
            // Another worker answers within every window.
            all.add();
            assert_eq!(w.yielded(Duration::from_micros(30), &all), None);
        }
        assert_eq!(w.moves, 0);
    }

    /// Runs in a thread of its own, whose CPU mask it narrows.
    #[cfg(target_os = "linux")]
    #[test]
    fn long_yields_of_a_lone_worker_move_it_off_its_cpu() {
        std::thread::spawn(|| {
            let Some(before) = os::allowed() else {
                return;
            };
            if before.count() < 2 {
                // One allowed CPU: nowhere to go, and the watch is off.
                let mut w = watch(4);
                let all = AnswerCount::default();
                for _ in 0..8 {
                    assert_eq!(w.yielded(Duration::from_micros(30), &all), None);
                }
                return;
            }
            let all = AnswerCount::default();
            let mut w = watch(4);
            // This worker's own answers do not count as concurrency.
            all.add();
            w.answered();
            let mut left = None;
            for _ in 0..4 {
                left = left.or(w.yielded(Duration::from_micros(30), &all));
            }
            let cpu = left.expect("a window of long yields moves the worker");
            let after = os::allowed().unwrap();
            assert_eq!(after.count(), before.count() - 1);
            assert!(!after.contains(cpu));
            // The next move is from wherever it runs now, with the first CPU allowed again.
            std::thread::yield_now();
            let mut again = None;
            for _ in 0..4 {
                again = again.or(w.yielded(Duration::from_micros(30), &all));
            }
            let now = os::allowed().unwrap();
            assert_eq!(now.count(), before.count() - 1);
            assert!(!now.contains(again.unwrap()));
            assert_eq!(w.moves, 2);
        })
        .join()
        .unwrap();
    }
}
