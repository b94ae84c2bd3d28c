//! Cooperative interruption of long calls (Ctrl-C in Python).
//!
//! The core knows nothing of signals. A caller that wants its long calls to stop early installs
//! a hook with [`with_hook`] on its own thread; the long loops of the core ([`poll`] between
//! units of work: simulation steps, rollout steps, trim points, controller schedules, riders)
//! ask it at most every [`INTERVAL`] and return [`Error::Interrupted`] once it says stop.
//!
//! Work spread over a thread pool goes through [`install`]: the calling thread, instead of
//! blocking until the pool is done, keeps asking its hook, and the pool's threads see its
//! answer through the [`Carrier`] they run each item under (their [`poll`] reads the caller's
//! stop flag: one atomic load). Threads with neither a hook nor a carrier (plain Rust callers)
//! poll nothing, at the cost of one thread-local read.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// How often the hook is asked at most: well inside the half second a person waits for Ctrl-C.
pub const INTERVAL: Duration = Duration::from_millis(50);

/// The hook: `true` means stop.
pub type Hook = Box<dyn FnMut() -> bool>;

struct Installed {
    hook: Option<Hook>,
    last: Instant,
    /// Set once the hook has said stop; the pool threads of [`install`] read it.
    stop: Arc<AtomicBool>,
}

thread_local! {
    static INSTALLED: RefCell<Option<Installed>> = const { RefCell::new(None) };
    /// The stop flag of the hook whose work this (pool) thread is doing, if any.
    static CARRIED: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// Runs `f` with `hook` asked by every [`poll`] on this thread (the previous hook, if any, is
/// restored afterwards, so calls nest).
pub fn with_hook<R>(hook: Hook, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Installed>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let previous = self.0.take();
            INSTALLED.with(|i| *i.borrow_mut() = previous);
        }
    }
    let installed = Installed {
        hook: Some(hook),
        last: Instant::now(),
        stop: Arc::default(),
    };
    let _restore = Restore(INSTALLED.with(|i| i.borrow_mut().replace(installed)));
    f()
}

/// `Err(Error::Interrupted)` once this thread's hook (or the hook of the thread whose work it
/// carries) has said stop; `Ok` otherwise, and always on a thread with neither. Cheap enough
/// for every unit of work: the hook itself runs at most every [`INTERVAL`].
pub fn poll() -> Result<()> {
    // The hook runs outside the borrow: it may call back into code that polls.
    let due = INSTALLED.with(|i| match i.borrow_mut().as_mut() {
        None => Err(()),
        Some(s) if s.stop.load(Ordering::Relaxed) => Ok(Err(Error::Interrupted)),
        Some(s) if s.last.elapsed() < INTERVAL => Ok(Ok(None)),
        Some(s) => Ok(Ok(s.hook.take())),
    });
    let due = match due {
        Ok(due) => due?,
        Err(()) => return carried_stop(),
    };
    let Some(mut hook) = due else { return Ok(()) };
    let stop = hook();
    INSTALLED.with(|i| {
        if let Some(s) = i.borrow_mut().as_mut() {
            s.hook = Some(hook);
            s.last = Instant::now();
            if stop {
                s.stop.store(true, Ordering::Relaxed);
            }
        }
    });
    if stop {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}

/// A pool thread's poll: whether the hook of the work it carries has said stop.
fn carried_stop() -> Result<()> {
    CARRIED.with(|c| match c.borrow().as_deref() {
        Some(stop) if stop.load(Ordering::Relaxed) => Err(Error::Interrupted),
        _ => Ok(()),
    })
}

/// What a pool thread needs to see the caller's stop: hand it to the items of a parallel
/// iterator and run each under [`Carrier::run`].
#[derive(Clone, Default)]
pub struct Carrier(Option<Arc<AtomicBool>>);

impl Carrier {
    /// This thread's: its hook's stop flag, or the one it carries (none without either).
    pub fn here() -> Carrier {
        let own = INSTALLED.with(|i| i.borrow().as_ref().map(|s| s.stop.clone()));
        Carrier(own.or_else(|| CARRIED.with(|c| c.borrow().clone())))
    }

    /// Runs `f` with [`poll`] on this thread reading the carried stop flag (the previous one is
    /// restored afterwards: a pool thread may pick up other work while it waits).
    pub fn run<R>(&self, f: impl FnOnce() -> R) -> R {
        let Some(stop) = &self.0 else { return f() };
        struct Restore(Option<Arc<AtomicBool>>);
        impl Drop for Restore {
            fn drop(&mut self) {
                let previous = self.0.take();
                CARRIED.with(|c| *c.borrow_mut() = previous);
            }
        }
        let _restore = Restore(CARRIED.with(|c| c.borrow_mut().replace(stop.clone())));
        f()
    }
}

/// Runs `f` on `pool` (rayon's current pool when `None`), its parallel items run under the
/// [`Carrier`] it is given, so that their polls see a stop. On a thread with a hook, the thread
/// does not block in the pool meanwhile: it asks its hook every [`INTERVAL`] until `f` is done
/// (which, once the hook says stop, is at the next poll of every item). Elsewhere (on a pool
/// thread carrying a caller's flag, or without a hook) it is `pool.install(f)`.
pub fn install<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce(&Carrier) -> R + Send) -> R {
    let carrier = Carrier::here();
    let hooked = INSTALLED.with(|i| i.borrow().is_some());
    if !hooked {
        return match pool {
            Some(pool) => pool.install(|| f(&carrier)),
            None => f(&carrier),
        };
    }
    let done = AtomicBool::new(false);
    let mut out = None;
    match pool {
        Some(pool) => pool.in_place_scope(|scope| wait_for(scope, &done, &mut out, &carrier, f)),
        None => rayon::in_place_scope(|scope| wait_for(scope, &done, &mut out, &carrier, f)),
    }
    out.expect("the scope ran the work")
}

/// [`install`]'s wait: `f` spawned on the scope's pool, this thread asking its hook meanwhile.
fn wait_for<'s, R: Send>(
    scope: &rayon::Scope<'s>,
    done: &'s AtomicBool,
    out: &'s mut Option<R>,
    carrier: &'s Carrier,
    f: impl FnOnce(&Carrier) -> R + Send + 's,
) {
    /// Marks the work done even when it panics (the scope then re-raises the panic here).
    struct Done<'a>(&'a AtomicBool, std::thread::Thread);
    impl Drop for Done<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Release);
            self.1.unpark();
        }
    }
    let waiter = std::thread::current();
    scope.spawn(move |_| {
        let _done = Done(done, waiter);
        *out = Some(f(carrier));
    });
    // A stop lands in the flag that the items read; the error is theirs to return.
    let _ = poll();
    while !done.load(Ordering::Acquire) {
        std::thread::park_timeout(INTERVAL);
        let _ = poll();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;
    use std::rc::Rc;

    #[test]
    fn without_a_hook_nothing_stops() {
        for _ in 0..1000 {
            poll().unwrap();
        }
    }

    #[test]
    fn the_hook_is_asked_at_most_every_interval_and_stops_for_good() {
        let asked = Rc::new(Cell::new(0));
        let counter = asked.clone();
        let hook: Hook = Box::new(move || {
            counter.set(counter.get() + 1);
            counter.get() >= 2
        });
        let result: Result<()> = with_hook(hook, || {
            let start = Instant::now();
            // Thousands of polls within one interval ask the hook at most once.
            while start.elapsed() < INTERVAL / 2 {
                poll()?;
            }
            assert!(asked.get() <= 1);
            loop {
                poll()?;
            }
        });
        assert_eq!(result, Err(Error::Interrupted));
        assert_eq!(asked.get(), 2);
        // The hook is gone with its scope.
        poll().unwrap();
    }

    #[test]
    fn pool_threads_see_the_callers_stop() {
        use rayon::prelude::*;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let start = Instant::now();
        // Items that poll until told to stop (or give up after 10 s, failing the test).
        let items = |c: &Carrier| {
            (0..4).into_par_iter().try_for_each(|_| {
                c.run(|| {
                    while start.elapsed() < Duration::from_secs(10) {
                        poll()?;
                    }
                    Ok(())
                })
            })
        };
        let result = with_hook(Box::new(|| true), || install(Some(&pool), items));
        assert_eq!(result, Err(Error::Interrupted));
        assert!(start.elapsed() < Duration::from_secs(5), "{:?}", start.elapsed());
        // Without a hook, the same items run to their end: nothing stops them.
        let quick = |c: &Carrier| c.run(poll);
        assert_eq!(install(Some(&pool), quick), Ok(()));
        assert_eq!(install(None, quick), Ok(()));
    }

    #[test]
    fn hooks_nest() {
        let outer: Hook = Box::new(|| false);
        with_hook(outer, || {
            let inner: Hook = Box::new(|| true);
            let stopped = with_hook(inner, || {
                std::thread::sleep(INTERVAL);
                poll()
            });
            assert_eq!(stopped, Err(Error::Interrupted));
            std::thread::sleep(INTERVAL);
            poll().unwrap();
        });
    }
}
