//! Office work that costs CPU, run where it cannot delay a bridge.
//!
//! Parsing and checking an upload, placing polygons on a grid, drawing a big page or an
//! export, replaying a job's log: none of it may hold an async worker, which the bridges'
//! sockets share, nor compete on equal terms with the log writer. [`Offload`] runs such
//! work on a few threads of its own at the lowest CPU priority (niceness 19, the
//! batch policy), so under load the operating system gives the live path the cores
//! first and the office what is left. At most [`WORKERS`] jobs run at once and at most
//! [`QUEUE`] wait, each for at most [`WAIT`]; past that the request is answered 503 with
//! `Retry-After`, never queued without end.
//!
//! Each job has [`BUDGET`] to finish. Past it the request is answered 503 at once, and
//! the job itself is stopped where it can be: the log connection a replay opens on its
//! thread interrupts its statements once the budget is spent
//! ([`crate::db::log::LogDb::reader_for`]), so a replay or export over a huge log gives
//! its thread back. Work without SQL is bounded by the input limits instead (a plot's
//! ticks, an upload's lines).

use crate::error::{AppError, AppResult};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::{Semaphore, oneshot};

/// Threads that run office work.
pub(crate) const WORKERS: usize = 2;
/// Office jobs that may wait for a thread.
pub(crate) const QUEUE: usize = 32;
/// How long one waits before it is answered 503.
pub(crate) const WAIT: Duration = Duration::from_secs(20);
/// How long one job may run, well inside the request timeout.
pub(crate) const BUDGET: Duration = Duration::from_secs(30);

type Work = Box<dyn FnOnce() + Send>;

/// The office work threads. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Offload {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    running: Semaphore,
    waiting: AtomicUsize,
    work: flume::Sender<Work>,
}

impl Offload {
    /// Starts the threads.
    pub fn start() -> anyhow::Result<Offload> {
        let (work, queue) = flume::unbounded::<Work>();
        for i in 0..WORKERS {
            let queue = queue.clone();
            std::thread::Builder::new()
                .name(format!("office-{i}"))
                .spawn(move || {
                    lower_priority();
                    while let Ok(job) = queue.recv() {
                        job();
                    }
                })?;
        }
        Ok(Offload {
            inner: Arc::new(Inner {
                running: Semaphore::new(WORKERS),
                waiting: AtomicUsize::new(0),
                work,
            }),
        })
    }

    /// Runs `f` on an office thread and answers its result; 503 when too much office
    /// work is already waiting, or when `f` takes more than its [`BUDGET`].
    pub async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> AppResult<T> {
        self.run_within(BUDGET, f).await
    }

    /// [`Offload::run`] with a budget of `budget`.
    pub(crate) async fn run_within<T: Send + 'static>(
        &self,
        budget: Duration,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> AppResult<T> {
        let inner = &self.inner;
        if inner.waiting.fetch_add(1, Ordering::AcqRel) >= QUEUE {
            inner.waiting.fetch_sub(1, Ordering::AcqRel);
            return Err(busy());
        }
        let permit = tokio::time::timeout(WAIT, inner.running.acquire()).await;
        inner.waiting.fetch_sub(1, Ordering::AcqRel);
        let _permit = match permit {
            Ok(Ok(p)) => p,
            _ => return Err(busy()),
        };
        let (tx, rx) = oneshot::channel();
        let work: Box<dyn FnOnce() + Send> = Box::new(move || {
            let _ = tx.send(f());
        });
        inner
            .work
            .send(work)
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the office threads have stopped")))?;
        match tokio::time::timeout(budget, rx).await {
            Ok(result) => {
                result.map_err(|_| AppError::Internal(anyhow::anyhow!("office work panicked")))
            }
            Err(_) => Err(over_budget(budget)),
        }
    }
}

/// The answer for office work that took longer than its budget.
pub(crate) fn over_budget(budget: Duration) -> AppError {
    tracing::warn!(
        budget_s = budget.as_secs_f64(),
        "office work ran out of time"
    );
    AppError::Busy(format!(
        "this needs more than the {} s of work the server gives one request: ask for less, \
         or try again when the server is less busy",
        budget.as_secs_f64()
    ))
}

fn busy() -> AppError {
    AppError::Busy("the server is busy with other office work; try again in a moment".to_string())
}

/// Lowers the calling thread to the least CPU priority a process may give itself.
/// Failing is harmless (some systems refuse), so it is only logged.
fn lower_priority() {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let policy = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Batch);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, policy)
    {
        tracing::debug!(error = ?e, "could not lower the office threads' priority");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn work_past_its_budget_is_answered_at_its_budget() {
        let offload = Offload::start().expect("threads");
        let started = std::time::Instant::now();
        let slow = offload
            .run_within(Duration::from_millis(200), || {
                std::thread::sleep(Duration::from_millis(600))
            })
            .await;
        assert!(
            matches!(&slow, Err(AppError::Busy(m)) if m.contains("0.2 s")),
            "{slow:?}"
        );
        assert!(started.elapsed() < Duration::from_millis(550));
    }

    #[tokio::test]
    async fn work_runs_and_too_much_waiting_is_refused() {
        let offload = Offload::start().expect("threads");
        assert_eq!(offload.run(|| 6 * 7).await.expect("runs"), 42);
        // Hold both threads, fill the queue, and the next one is turned away at once.
        let (release, gate) = std::sync::mpsc::channel::<()>();
        let gate = Arc::new(std::sync::Mutex::new(gate));
        let mut held = Vec::new();
        for _ in 0..WORKERS + QUEUE {
            let gate = gate.clone();
            let o = offload.clone();
            held.push(tokio::spawn(async move {
                o.run(move || {
                    let _ = gate.lock().map(|g| g.recv());
                })
                .await
            }));
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
        let started = std::time::Instant::now();
        let refused = offload.run(|| ()).await;
        assert!(matches!(refused, Err(AppError::Busy(_))), "{refused:?}");
        assert!(started.elapsed() < Duration::from_millis(100));
        for _ in 0..WORKERS + QUEUE {
            let _ = release.send(());
        }
        for h in held {
            assert!(h.await.expect("joined").is_ok());
        }
    }
}
