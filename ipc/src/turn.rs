//! [`PollTurn`]: which of the server's workers polls the port. At most one idle worker polls
//! (yield-spins on `receive`, the leader); the others sleep (followers) until the leader takes a
//! request while more are waiting, or until their own sleep ends and they find a request waiting
//! while nobody holds the turn.
//!
//! Why: with every idle worker yield-spinning, a 2-core machine runs the client and two workers
//! as three spinning threads, so one core always holds two of them, and a hand-off between two
//! threads on one core goes through the scheduler (about 3 µs per switch on the benchmark host:
//! docs/PERFORMANCE.md, service section). With one spinning worker the client and the leader
//! can each have a core, and when they do share one (pinned, or the other core busy) no third
//! spinner runs between them. The two idle workers also no longer take turns at the port's lock
//! on every poll.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// The turn to poll the port, and the followers' wake-up call.
#[derive(Debug, Default)]
pub(crate) struct PollTurn {
    /// Some worker holds the turn (it polls the port).
    held: AtomicBool,
    /// Followers asleep, and whether a wake-up is pending (under the lock: no wake-up is lost).
    sleep: Mutex<Sleepers>,
    wake: Condvar,
}

#[derive(Debug, Default)]
struct Sleepers {
    asleep: usize,
    woken: bool,
}

impl PollTurn {
    /// Takes the turn if nobody holds it.
    pub(crate) fn try_take(&self) -> bool {
        !self.held.load(Ordering::Relaxed)
            && self
                .held
                .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
                .is_ok()
    }

    /// Whether some worker holds the turn.
    pub(crate) fn is_held(&self) -> bool {
        self.held.load(Ordering::Relaxed)
    }

    /// Gives the turn up (the holder took a request, or stops).
    pub(crate) fn give_up(&self) {
        self.held.store(false, Ordering::Release);
    }

    /// Wakes one sleeping follower (requests are waiting and the turn is free); no system call
    /// when no follower sleeps.
    pub(crate) fn wake_one(&self) {
        let mut s = self.sleep.lock().unwrap_or_else(|e| e.into_inner());
        if s.asleep > 0 {
            s.woken = true;
            self.wake.notify_one();
        }
    }

    /// Sleeps up to `at_most`, or until [`PollTurn::wake_one`].
    pub(crate) fn sleep(&self, at_most: Duration) {
        let mut s = self.sleep.lock().unwrap_or_else(|e| e.into_inner());
        s.asleep += 1;
        if !s.woken {
            s = self
                .wake
                .wait_timeout(s, at_most)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        s.woken = false;
        s.asleep -= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn only_one_worker_holds_the_turn_until_it_gives_it_up() {
        let turn = PollTurn::default();
        assert!(turn.try_take());
        assert!(turn.is_held());
        assert!(!turn.try_take());
        turn.give_up();
        assert!(!turn.is_held());
        assert!(turn.try_take());
    }

    #[test]
    fn concurrent_takers_get_the_turn_exactly_once_per_release() {
        let turn = Arc::new(PollTurn::default());
        let taken = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let (turn, taken) = (turn.clone(), taken.clone());
                std::thread::spawn(move || {
                    for _ in 0..10_000 {
                        if turn.try_take() {
                            // Nobody else may hold it now.
                            let before = taken.fetch_add(1, Ordering::SeqCst);
                            assert_eq!(before % 2, 0, "two holders at once");
                            taken.fetch_add(1, Ordering::SeqCst);
                            turn.give_up();
                        }
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        assert!(taken.load(Ordering::SeqCst) > 0);
    }

    #[test]
    fn a_wake_up_ends_a_followers_sleep_early_and_none_is_kept_when_nobody_sleeps() {
        let turn = Arc::new(PollTurn::default());
        // Nobody asleep: nothing is kept for a later sleeper.
        turn.wake_one();
        assert!(!turn.sleep.lock().unwrap().woken);
        let t = turn.clone();
        let sleeper = std::thread::spawn(move || t.sleep(Duration::from_secs(600)));
        // Wake until the sleeper is counted and woken (the 600 s sleep otherwise outlasts the
        // test harness's patience: the join below is the check).
        while !sleeper.is_finished() {
            turn.wake_one();
            std::thread::sleep(Duration::from_millis(1));
        }
        sleeper.join().unwrap();
        let s = turn.sleep.lock().unwrap();
        assert_eq!((s.asleep, s.woken), (0, false));
    }
}
