//! Time for the services: wall-clock seconds, or a simulated clock running `speed` times
//! faster than real time (the demo and the tests), shared by every component of one run.
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// A clock in seconds.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    origin: Instant,
    base: f64,
    speed: f64,
}

impl Clock {
    /// Unix time in seconds.
    pub fn system() -> Self {
        let base = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        Self {
            origin: Instant::now(),
            base,
            speed: 1.0,
        }
    }

    /// Simulated seconds from 0, `speed` (> 0) simulated seconds per real second.
    pub fn simulated(speed: f64) -> Self {
        Self {
            origin: Instant::now(),
            base: 0.0,
            speed: if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            },
        }
    }

    /// Now, in this clock's seconds.
    pub fn now(&self) -> f64 {
        self.base + self.origin.elapsed().as_secs_f64() * self.speed
    }

    /// Simulated seconds per real second.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The real duration of `s` clock seconds.
    pub fn real(&self, s: f64) -> Duration {
        Duration::from_secs_f64((s / self.speed).max(0.0))
    }

    /// Sleeps `s` clock seconds.
    pub async fn sleep(&self, s: f64) {
        tokio::time::sleep(self.real(s)).await;
    }
}
