//! Running synchronous, CPU-bound work (parsing, the reference field, the estimators) from
//! async code without stalling the runtime's worker threads.

use std::any::Any;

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
