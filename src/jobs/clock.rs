//! The scheduler's clock: what time it is (UTC) and waiting for an instant.
//!
//! The service uses [`SystemClock`]; tests drive the scheduler with a [`ManualClock`] that
//! only moves when told to, so due times are checked without real waiting.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;

use crate::time::Epoch;

/// A source of UTC instants that can be waited on.
pub trait Clock: Send + Sync + 'static {
    /// The current instant (UTC).
    fn now(&self) -> Epoch;

    /// Completes once the clock reads `deadline` or later.
    fn sleep_until(&self, deadline: Epoch) -> impl Future<Output = ()> + Send;
}

/// The system's wall clock (UTC), waited on with tokio timers.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Epoch {
        crate::store::now()
    }

    fn sleep_until(&self, deadline: Epoch) -> impl Future<Output = ()> + Send {
        let ns = deadline.unix_ns().saturating_sub(self.now().unix_ns());
        let wait = Duration::from_nanos(u64::try_from(ns).unwrap_or(0));
        tokio::time::sleep(wait)
    }
}

/// A clock that moves only when [`set`](Self::set) or [`advance`](Self::advance) is called;
/// a [`sleep_until`](Clock::sleep_until) completes when the clock is moved to or past its
/// deadline. Clones share the same time.
#[derive(Debug, Clone)]
pub struct ManualClock {
    time: Arc<watch::Sender<Epoch>>,
}

impl ManualClock {
    /// A clock that reads `start`.
    pub fn new(start: Epoch) -> Self {
        Self {
            time: Arc::new(watch::Sender::new(start)),
        }
    }

    /// Sets the time (it may also move back, like a stepped wall clock).
    pub fn set(&self, t: Epoch) {
        self.time.send_replace(t);
    }

    /// Moves the time forward by `d` (saturating at the end of the [`Epoch`] range).
    pub fn advance(&self, d: Duration) {
        let ns = i64::try_from(d.as_nanos()).unwrap_or(i64::MAX);
        self.time.send_modify(|t| {
            *t = Epoch::from_unix_ns(t.unix_ns().saturating_add(ns));
        });
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Epoch {
        *self.time.borrow()
    }

    fn sleep_until(&self, deadline: Epoch) -> impl Future<Output = ()> + Send {
        let mut rx = self.time.subscribe();
        async move {
            // The sender lives as long as any clone of the clock; the caller holds one.
            let _ = rx.wait_for(|now| *now >= deadline).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn manual_sleep_completes_only_when_advanced_past_the_deadline() {
        let start = Epoch::from_unix_ns(1_000_000_000_000);
        let clock = ManualClock::new(start);
        let deadline = start.checked_add_ns(60_000_000_000).unwrap();
        let sleeper = tokio::spawn({
            let clock = clock.clone();
            async move { clock.sleep_until(deadline).await }
        });
        clock.advance(Duration::from_secs(59));
        tokio::task::yield_now().await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(!sleeper.is_finished(), "woke before the deadline");
        clock.advance(Duration::from_secs(1));
        tokio::time::timeout(Duration::from_secs(5), sleeper)
            .await
            .expect("did not wake at the deadline")
            .unwrap();
        assert_eq!(clock.now(), deadline);
        // A deadline already passed completes at once.
        tokio::time::timeout(Duration::from_secs(5), clock.sleep_until(start))
            .await
            .unwrap();
    }
}
