//! Stopping long work from outside, without a clock.
//!
//! The server gives each piece of office work a budget (docs/security.md). The work runs
//! on a thread of its own; when the budget ends, the server raises that work's
//! [`Cancel`], and the loops here whose cost a client's input decides (placing polygons
//! on a grid, reading a TaskData grid) look at it and stop early with an error nobody
//! reads: the server has already answered 503. The core still touches no clock: it only
//! reads a flag someone else raises.
//!
//! The flag is the calling thread's own ([`Cancel::run`] installs it for the length of a
//! call), so the parsers' signatures need not carry it. Work run outside
//! [`Cancel::run`] is never stopped.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

thread_local! {
    static CURRENT: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// A flag that asks work run under it to stop. Cheap to clone; every clone is the same
/// flag.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A flag not yet raised.
    pub fn new() -> Cancel {
        Cancel::default()
    }

    /// Asks the work under this flag to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// Whether [`Cancel::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }

    /// Runs `f` on this thread under this flag: [`requested`] inside it says whether the
    /// flag is raised. The thread's earlier flag, if any, is back when `f` returns.
    pub fn run<T>(&self, f: impl FnOnce() -> T) -> T {
        let before = CURRENT.with(|c| c.replace(Some(self.0.clone())));
        struct Restore(Option<Arc<AtomicBool>>);
        impl Drop for Restore {
            fn drop(&mut self) {
                CURRENT.with(|c| *c.borrow_mut() = self.0.take());
            }
        }
        let _restore = Restore(before);
        f()
    }
}

/// Whether the work running on this thread has been asked to stop.
pub fn requested() -> bool {
    CURRENT.with(|c| {
        c.borrow()
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Acquire))
    })
}

/// The message of work stopped by its flag; the server answers its own 503 instead.
pub const STOPPED: &str = "the work was stopped: it ran past its budget";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_flag_is_seen_only_by_work_run_under_it() {
        let cancel = Cancel::new();
        assert!(!requested());
        cancel.run(|| {
            assert!(!requested());
            cancel.cancel();
            assert!(requested());
            Cancel::new().run(|| assert!(!requested()));
            assert!(requested(), "the outer flag is back after a nested run");
        });
        assert!(!requested(), "outside every run nothing is stopped");
        assert!(cancel.is_cancelled());
    }
}
