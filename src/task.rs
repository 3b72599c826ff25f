//! Running synchronous, CPU-bound work (parsing, the reference field, the estimators) from
//! async code without stalling the runtime's worker threads.

use std::any::Any;
use std::time::Duration;

/// Why work handed to [`blocking`] gave no value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BlockingError {
    /// The closure panicked; the panic message when it was a string.
    #[error("worker thread panicked: {0}")]
    Panicked(String),
    /// The task was cancelled before it finished (the runtime is shutting down).
    #[error("worker thread was cancelled (shutting down)")]
    Cancelled,
}

/// Runs `f` on tokio's blocking pool and waits for it; a panic inside `f` or the runtime's
/// cancellation of the task becomes a [`BlockingError`] instead of propagating.
pub async fn blocking<T, F>(f: F) -> Result<T, BlockingError>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    tokio::task::spawn_blocking(f).await.map_err(|e| {
        if e.is_panic() {
            BlockingError::Panicked(panic_message(e.into_panic()))
        } else {
            BlockingError::Cancelled
        }
    })
}

/// Makes tokio's blocking pool start `n` threads now, which then stay idle for the runtime's
/// keep-alive: each of `n` tasks waits (at most a second) until all have started, so none can
/// run two. Used at start-up so that later stages find their threads made, whatever memory is
/// left then. Where fewer threads can be made, it ends after the wait with those.
pub async fn reserve_blocking_threads(n: usize) {
    use std::sync::{Arc, Condvar, Mutex};
    let started = Arc::new((Mutex::new(0_usize), Condvar::new()));
    let tasks: Vec<_> = (0..n)
        .map(|_| {
            let started = started.clone();
            tokio::task::spawn_blocking(move || {
                let (count, all) = &*started;
                let Ok(mut count) = count.lock() else { return };
                *count += 1;
                all.notify_all();
                let _ = all.wait_timeout_while(count, Duration::from_secs(1), |c| *c < n);
            })
        })
        .collect();
    for task in tasks {
        let _ = task.await;
    }
}

/// The message of a panic payload (`panic!("…")` gives a `&str` or a `String`).
fn panic_message(payload: Box<dyn Any + Send>) -> String {
    match payload.downcast::<String>() {
        Ok(s) => *s,
        Err(payload) => payload
            .downcast_ref::<&str>()
            .map_or_else(|| "(no message)".to_string(), |s| (*s).to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn reserving_threads_ends_and_leaves_them_usable() {
        reserve_blocking_threads(0).await;
        reserve_blocking_threads(3).await;
        let t = std::time::Instant::now();
        // Three threads were all started at once, so the wait never ran to its timeout.
        reserve_blocking_threads(3).await;
        assert!(
            t.elapsed() < Duration::from_millis(900),
            "{:?}",
            t.elapsed()
        );
        assert_eq!(blocking(|| 1 + 1).await, Ok(2));
    }

    #[tokio::test]
    async fn returns_the_value_and_maps_a_panic() {
        assert_eq!(blocking(|| 6 * 7).await, Ok(42));
        let err = blocking(|| -> u8 { panic!("bad sample {}", 3) }).await;
        assert_eq!(err, Err(BlockingError::Panicked("bad sample 3".into())));
        let err = blocking(|| -> u8 { std::panic::panic_any("static text") }).await;
        assert_eq!(err, Err(BlockingError::Panicked("static text".into())));
        let err = blocking(|| -> u8 { std::panic::panic_any(7_u32) }).await;
        assert_eq!(err, Err(BlockingError::Panicked("(no message)".into())));
    }
}
