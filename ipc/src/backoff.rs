//! [`Backoff`]: how a polling side waits for the other. iceoryx2 request-response ports are
//! polled; a port that just saw traffic yields the core in a tight loop (microsecond reaction,
//! other threads still run), then sleeps in growing steps so that an idle server or a client
//! waiting for a long plan costs no core.

use std::time::{Duration, Instant};

/// Settings of a [`Backoff`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackoffSettings {
    /// Busy-spin this long after the last activity without giving the core away (default 0:
    /// on a shared machine a waiter that never yields takes the core from the very process
    /// it waits for).
    pub hot: Duration,
    /// Then yield-spin until this long after the last activity (default 500 us).
    pub spin: Duration,
    /// Then sleep `first_sleep`, doubling up to `max_sleep` (defaults 20 us, 1 ms).
    pub first_sleep: Duration,
    pub max_sleep: Duration,
}

impl Default for BackoffSettings {
    fn default() -> Self {
        BackoffSettings {
            hot: Duration::ZERO,
            spin: Duration::from_micros(500),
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
        if self.first_sleep.is_zero() || self.first_sleep > self.max_sleep {
            return Err("backoff: first_sleep must be positive and at most max_sleep".into());
        }
        Ok(())
    }
}

/// A waiter that spins, then sleeps longer and longer, until [`Backoff::reset`].
#[derive(Debug)]
pub struct Backoff {
    settings: BackoffSettings,
    idle_since: Option<Instant>,
    sleep: Duration,
}

impl Backoff {
    pub fn new(settings: BackoffSettings) -> Self {
        Backoff {
            settings,
            idle_since: None,
            sleep: settings.first_sleep,
        }
    }

    /// There was activity: spin again on the next wait.
    pub fn reset(&mut self) {
        self.idle_since = None;
        self.sleep = self.settings.first_sleep;
    }

    /// Waits one step.
    pub fn wait(&mut self) {
        let since = *self.idle_since.get_or_insert_with(Instant::now);
        let idle = since.elapsed();
        if idle < self.settings.hot {
            std::hint::spin_loop();
        } else if idle < self.settings.spin {
            std::thread::yield_now();
        } else {
            std::thread::sleep(self.sleep);
            self.sleep = (self.sleep * 2).min(self.settings.max_sleep);
        }
    }
}
