//! [`Backoff`]: how a polling side waits for the other. iceoryx2 request-response ports are
//! polled; a port that just saw traffic is polled in a tight loop that gives the core away
//! between short bursts of polls (microsecond reaction, other threads still run), then sleeps
//! in growing steps so that an idle server or a client waiting for a long plan costs no core.
//!
//! Why bursts between the yields: a yield is a system call (1.3 us on the benchmark host, whose
//! kernel runs with the speculative-execution mitigations on; 0.6 us for an empty system call).
//! A waiter that only yields sees the other side's message on average half a yield late, on
//! each side of a round trip. Polling for `burst` after each yield, without a system call,
//! took 0.5-0.8 us off what IPC adds to a plan (docs/PERFORMANCE.md, service section), and a
//! thread sharing the waiter's core still gets it at least once every `burst`.

use std::time::{Duration, Instant};

/// Settings of a [`Backoff`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackoffSettings {
    /// Busy-spin this long after the last activity without giving the core away (default 0:
    /// on a shared machine a waiter that never yields takes the core from the very process
    /// it waits for).
    pub hot: Duration,
    /// Then poll in bursts between yields until this long after the last activity (default
    /// 500 us).
    pub spin: Duration,
    /// How long each burst of polls without a system call lasts, before the next yield
    /// (default 3 us; 0 yields on every poll).
    pub burst: Duration,
    /// Then sleep `first_sleep`, doubling up to `max_sleep` (defaults 20 us, 1 ms).
    pub first_sleep: Duration,
    pub max_sleep: Duration,
}

impl Default for BackoffSettings {
    fn default() -> Self {
        BackoffSettings {
            hot: Duration::ZERO,
            spin: Duration::from_micros(500),
            burst: Duration::from_micros(3),
            first_sleep: Duration::from_micros(20),
            max_sleep: Duration::from_millis(1),
        }
    }
}

impl BackoffSettings {
    pub fn validate(&self) -> Result<(), String> {
        if self.hot > self.spin {
            return Err("backoff: hot must be at most spin".into());
        }
        if self.burst > self.spin {
            return Err("backoff: burst must be at most spin".into());
        }
        if self.first_sleep.is_zero() || self.first_sleep > self.max_sleep {
            return Err("backoff: first_sleep must be positive and at most max_sleep".into());
        }
        Ok(())
    }
}

/// What one [`Backoff::wait`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// A spin-loop hint: poll again at once.
    Spin,
    /// Give the core to another runnable thread, if any.
    Yield,
    Sleep(Duration),
}

/// A waiter that spins, then sleeps longer and longer, until [`Backoff::reset`].
#[derive(Debug)]
pub struct Backoff {
    settings: BackoffSettings,
    idle_since: Option<Instant>,
    /// When the current burst of polls ends (none: the next poll in the spin phase starts one).
    burst_until: Option<Instant>,
    sleep: Duration,
}

impl Backoff {
    pub fn new(settings: BackoffSettings) -> Self {
        Backoff {
            settings,
            idle_since: None,
            burst_until: None,
            sleep: settings.first_sleep,
        }
    }

    /// There was activity: spin again on the next wait.
    pub fn reset(&mut self) {
        self.idle_since = None;
        self.burst_until = None;
        self.sleep = self.settings.first_sleep;
    }

    /// Waits one step.
    pub fn wait(&mut self) {
        match self.step(Instant::now()) {
            Step::Spin => std::hint::spin_loop(),
            Step::Yield => std::thread::yield_now(),
            Step::Sleep(d) => std::thread::sleep(d),
        }
    }

    /// The step of a wait at `now`.
    fn step(&mut self, now: Instant) -> Step {
        let since = *self.idle_since.get_or_insert(now);
        let idle = now.saturating_duration_since(since);
        if idle < self.settings.hot {
            Step::Spin
        } else if idle < self.settings.spin {
            let until = *self
                .burst_until
                .get_or_insert_with(|| now + self.settings.burst);
            if now < until {
                Step::Spin
            } else {
                // The next burst starts after the yield, at the next wait.
                self.burst_until = None;
                Step::Yield
            }
        } else {
            let d = self.sleep;
            self.sleep = (self.sleep * 2).min(self.settings.max_sleep);
            Step::Sleep(d)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: Duration = Duration::from_micros(1);

    /// The steps of waits at the given microseconds after the first one.
    fn steps(settings: BackoffSettings, at_us: &[u64]) -> Vec<Step> {
        let t0 = Instant::now();
        let mut b = Backoff::new(settings);
        at_us.iter().map(|&t| b.step(t0 + t as u32 * US)).collect()
    }

    #[test]
    fn bursts_of_polls_alternate_with_yields_then_sleeps_double_up_to_the_cap() {
        let s = BackoffSettings {
            hot: Duration::ZERO,
            spin: 100 * US,
            burst: 3 * US,
            first_sleep: 20 * US,
            max_sleep: 50 * US,
        };
        use Step::*;
        // 0: a burst until 3; 3: yield; 5: a new burst until 8; 8: yield; 9: burst until 12.
        assert_eq!(
            steps(
                s,
                &[0, 1, 2, 3, 5, 7, 8, 9, 11, 12, 100, 120, 160, 210, 260]
            ),
            [
                Spin,
                Spin,
                Spin,
                Yield,
                Spin,
                Spin,
                Yield,
                Spin,
                Spin,
                Yield,
                Sleep(20 * US),
                Sleep(40 * US),
                Sleep(50 * US),
                Sleep(50 * US),
                Sleep(50 * US),
            ]
        );
    }

    #[test]
    fn without_a_burst_every_poll_yields_and_hot_spins_first() {
        let s = BackoffSettings {
            hot: 10 * US,
            spin: 100 * US,
            burst: Duration::ZERO,
            ..BackoffSettings::default()
        };
        use Step::*;
        assert_eq!(
            steps(s, &[0, 5, 9, 10, 11, 11, 99, 100]),
            [
                Spin,
                Spin,
                Spin,
                Yield,
                Yield,
                Yield,
                Yield,
                Sleep(s.first_sleep)
            ]
        );
    }

    #[test]
    fn a_reset_starts_over_with_a_burst_and_the_first_sleep() {
        let s = BackoffSettings::default();
        let t0 = Instant::now();
        let mut b = Backoff::new(s);
        assert_eq!(b.step(t0), Step::Spin);
        assert_eq!(b.step(t0 + s.spin), Step::Sleep(s.first_sleep));
        assert_eq!(b.step(t0 + s.spin), Step::Sleep(s.first_sleep * 2));
        b.reset();
        let t1 = t0 + 2 * s.spin;
        assert_eq!(b.step(t1), Step::Spin);
        assert_eq!(b.step(t1 + s.burst), Step::Yield);
        assert_eq!(b.step(t1 + s.spin), Step::Sleep(s.first_sleep));
    }

    #[test]
    fn settings_with_a_burst_longer_than_the_spin_phase_are_refused() {
        let s = BackoffSettings {
            burst: BackoffSettings::default().spin + US,
            ..BackoffSettings::default()
        };
        assert!(s.validate().unwrap_err().contains("burst"));
        assert!(BackoffSettings::default().validate().is_ok());
    }
}
