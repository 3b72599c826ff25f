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
    tokio::task::spawn_blocking(f).await.map_err(join_error)
}

/// A blocking task's failure as a [`BlockingError`].
fn join_error(e: tokio::task::JoinError) -> BlockingError {
    if e.is_panic() {
        BlockingError::Panicked(panic_message(e.into_panic()))
    } else {
        BlockingError::Cancelled
    }
}

/// How much lower than the rest of the service the ingest threads are scheduled: a nice
/// value of +4 gives a thread about 40% of the CPU share of one at 0 when both want it.
const INGEST_NICE: i32 = 4;

/// The threads that parse and pack ingested telemetry: one per core, each at nice
/// [`INGEST_NICE`]. Many clients uploading at once then queue their CPU work here instead of
/// each taking a blocking thread of normal priority, so the runtime's threads (short requests
/// such as a job submission or `/healthz`) find a core at once. `None` when the threads
/// cannot be made; [`ingest_cpu`] then uses the blocking pool.
fn ingest_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("magcal-ingest-{i}"))
            .start_handler(|_| lower_this_threads_priority(INGEST_NICE))
            .build()
            .ok()
    })
    .as_ref()
}

/// Raises the calling thread's nice value by `by` (on Linux the nice value is per thread);
/// a refusal leaves the priority as it was, which changes only the latency of others.
fn lower_this_threads_priority(by: i32) {
    #[cfg(target_os = "linux")]
    // SAFETY: `setpriority` with `who = 0` acts on the calling thread and reads no memory.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, by);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = by;
}

/// Ingest work started on the ingest threads (see [`spawn_ingest`]).
pub struct IngestTask<T>(IngestInner<T>);

/// Where the work of an [`IngestTask`] runs.
enum IngestInner<T> {
    /// On the ingest threads; the answer comes on the channel.
    Pool(tokio::sync::oneshot::Receiver<Result<T, String>>),
    /// On the blocking pool, when the ingest threads could not be made.
    Blocking(tokio::task::JoinHandle<T>),
}

impl<T> IngestTask<T> {
    /// Whether the work has ended (its value can be taken without waiting).
    pub fn is_finished(&self) -> bool {
        match &self.0 {
            IngestInner::Pool(answer) => !answer.is_empty(),
            IngestInner::Blocking(task) => task.is_finished(),
        }
    }

    /// Waits for the work's value; a panic inside it is [`BlockingError::Panicked`].
    pub async fn join(self) -> Result<T, BlockingError> {
        match self.0 {
            IngestInner::Pool(answer) => match answer.await {
                Ok(result) => result.map_err(BlockingError::Panicked),
                Err(_) => Err(BlockingError::Cancelled),
            },
            IngestInner::Blocking(task) => task.await.map_err(join_error),
        }
    }
}

/// Starts ingest work (parsing, deduplication, block packing) on the ingest threads at a
/// lower priority at once (pieces of one body run side by side); a panic inside `f` becomes
/// [`BlockingError::Panicked`] when the task is joined.
pub fn spawn_ingest<T, F>(f: F) -> IngestTask<T>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let Some(pool) = ingest_pool() else {
        return IngestTask(IngestInner::Blocking(tokio::task::spawn_blocking(f)));
    };
    let (answer, answered) = tokio::sync::oneshot::channel();
    pool.spawn(move || {
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        let _ = answer.send(result.map_err(panic_message));
    });
    IngestTask(IngestInner::Pool(answered))
}

/// Runs ingest work on the ingest threads (see [`spawn_ingest`]) and waits for it.
pub async fn ingest_cpu<T, F>(f: F) -> Result<T, BlockingError>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    spawn_ingest(f).join().await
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

    #[cfg(target_os = "linux")]
    #[tokio::test]
    async fn ingest_work_runs_at_a_lower_priority_and_maps_a_panic() {
        // SAFETY: `getpriority` with `who = 0` reads the calling thread's nice value.
        let nice = || unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
        let ours = nice();
        let theirs = ingest_cpu(nice).await.unwrap();
        assert_eq!(theirs, (ours + INGEST_NICE).min(19));
        assert_eq!(nice(), ours, "the caller's priority is unchanged");
        assert_eq!(ingest_cpu(|| 6 * 7).await, Ok(42));
        let err = ingest_cpu(|| -> u8 { panic!("bad piece {}", 4) }).await;
        assert_eq!(err, Err(BlockingError::Panicked("bad piece 4".into())));
        assert_eq!(ingest_cpu(|| 1).await, Ok(1), "the pool survives a panic");
    }
}
