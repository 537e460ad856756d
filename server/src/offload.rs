//! Office work that costs CPU, run where it cannot delay a bridge.
//!
//! Parsing and checking an upload, placing polygons on a grid, drawing a big page or an
//! export, replaying a job's log: none of it may hold an async worker, which the bridges'
//! sockets share, nor compete on equal terms with the log writer. [`Offload`] runs such
//! work on a few threads of its own at the lowest CPU priority (the idle policy,
//! `SCHED_IDLE`), so under load the operating system gives the live path the cores
//! first and the office what is left. At most [`WORKERS`] jobs run at once and at most
//! [`QUEUE`] wait, each for at most [`WAIT`]; past that the request is answered 503 with
//! `Retry-After`, never queued without end.
//!
//! Each job has [`BUDGET`] to finish. Past it the request is answered 503 at once, and
//! the job itself is stopped where it can be: its [`Cancel`] flag is raised, which the
//! core's costly loops (placing polygons, reading a TaskData grid) look at and stop on,
//! and the log connection a replay opens on its thread interrupts its statements once the
//! budget is spent ([`crate::db::log::LogDb::reader_for`]), so a replay or export over a
//! huge log gives its thread back. Work without either is bounded by the input limits
//! (a plot's ticks, an upload's lines). A job keeps its turn until it has really ended,
//! stopped or not: later work waits for a free thread (at most [`WAIT`], then 503), never
//! queues behind work that is still running after its answer went out.
//!
//! Password hashing has threads of its own ([`Offload::start_named`]), so office work at
//! its budget never turns the right password away.

use crate::error::{AppError, AppResult};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::{Semaphore, oneshot};
use wheelgrid_core::cancel::Cancel;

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
    /// One permit a thread: a job holds it from before it is sent until it has ended.
    running: Arc<Semaphore>,
    waiting: AtomicUsize,
    /// Jobs answered 503 since the start.
    refused: AtomicU64,
    workers: usize,
    work: flume::Sender<Work>,
}

/// How much office work waits and runs, for `/metrics`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Depth {
    /// Jobs waiting for a thread.
    pub waiting: usize,
    /// Jobs on a thread.
    pub running: usize,
    /// Jobs answered 503 since the start.
    pub refused: u64,
}

impl Offload {
    /// Starts the office threads.
    pub fn start() -> anyhow::Result<Offload> {
        Offload::start_named("office", WORKERS)
    }

    /// Starts `workers` threads named `name-0`, `name-1`, ... at the lowest priority.
    pub fn start_named(name: &str, workers: usize) -> anyhow::Result<Offload> {
        let (work, queue) = flume::unbounded::<Work>();
        for i in 0..workers {
            let queue = queue.clone();
            std::thread::Builder::new()
                .name(format!("{name}-{i}"))
                .spawn(move || {
                    crate::worlds::lower_priority();
                    while let Ok(job) = queue.recv() {
                        job();
                    }
                })?;
        }
        Ok(Offload {
            inner: Arc::new(Inner {
                running: Arc::new(Semaphore::new(workers)),
                waiting: AtomicUsize::new(0),
                refused: AtomicU64::new(0),
                workers,
                work,
            }),
        })
    }

    /// How much office work waits and runs.
    pub(crate) fn depth(&self) -> Depth {
        let inner = &self.inner;
        Depth {
            waiting: inner.waiting.load(Ordering::Relaxed),
            running: inner.workers - inner.running.available_permits(),
            refused: inner.refused.load(Ordering::Relaxed),
        }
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
            inner.refused.fetch_add(1, Ordering::Relaxed);
            return Err(busy());
        }
        let permit = tokio::time::timeout(WAIT, inner.running.clone().acquire_owned()).await;
        inner.waiting.fetch_sub(1, Ordering::AcqRel);
        let permit = match permit {
            Ok(Ok(p)) => p,
            _ => {
                inner.refused.fetch_add(1, Ordering::Relaxed);
                return Err(busy());
            }
        };
        let cancel = Cancel::new();
        let (tx, rx) = oneshot::channel();
        let flag = cancel.clone();
        // A page rendered here reads in the request's language.
        let lang = crate::i18n::current();
        let work: Work = Box::new(move || {
            let answer = crate::i18n::within(lang, || flag.run(f));
            // The turn ends with the work, not with the answer: a job past its budget
            // still holds its thread until it returns.
            drop(permit);
            let _ = tx.send(answer);
        });
        inner
            .work
            .send(work)
            .map_err(|_| AppError::Internal(anyhow::anyhow!("the office threads have stopped")))?;
        match tokio::time::timeout(budget, rx).await {
            // Work that saw the flag raised may have stopped half-way: its answer is not
            // one, whatever it says.
            Ok(_) if cancel.is_cancelled() => Err(over_budget(budget)),
            Ok(result) => {
                result.map_err(|_| AppError::Internal(anyhow::anyhow!("office work panicked")))
            }
            Err(_) => {
                cancel.cancel();
                Err(over_budget(budget))
            }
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
    async fn work_past_its_budget_is_asked_to_stop_and_keeps_its_thread_until_it_does() {
        let offload = Offload::start().expect("threads");
        let (release, gate) = std::sync::mpsc::channel::<()>();
        let stopped = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let seen = stopped.clone();
        let answer = offload
            .run_within(Duration::from_millis(100), move || {
                // Work that ignores the flag until it is let go, then looks at it.
                let _ = gate.recv();
                seen.store(wheelgrid_core::cancel::requested(), Ordering::Release);
            })
            .await;
        assert!(matches!(answer, Err(AppError::Busy(_))), "{answer:?}");
        assert_eq!(
            offload.inner.running.available_permits(),
            WORKERS - 1,
            "the answer went out, but the work still runs and holds its thread"
        );
        release.send(()).expect("the work waits");
        for _ in 0..500 {
            if offload.inner.running.available_permits() == WORKERS {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        assert_eq!(offload.inner.running.available_permits(), WORKERS);
        assert!(
            stopped.load(Ordering::Acquire),
            "the work saw its flag raised"
        );
        // And work within its budget is never asked to stop.
        let calm = offload.run(wheelgrid_core::cancel::requested).await;
        assert!(!calm.expect("runs"));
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
