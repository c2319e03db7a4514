//! SIGINT / SIGTERM turn into a flag the run loops poll between ticks, so
//! that they stop at a tick boundary and save their state first (a vehicle
//! told to stop by its service manager must not lose a parameter just set).
//! A loop thread that sleeps until its next tick registers itself
//! ([`Shutdown::wake_this_thread`]) and is woken by the signal, so that the
//! stop never waits for a tick however slow the pacing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::Thread;

#[derive(Debug, Default)]
struct Inner {
    requested: AtomicBool,
    /// The thread to unpark when a stop is requested.
    sleeper: Mutex<Option<Thread>>,
}

#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<Inner>);

impl Shutdown {
    /// Listen for SIGINT and SIGTERM (must be called inside a tokio runtime).
    pub fn listen() -> Self {
        let s = Shutdown::default();
        let on_signal = s.clone();
        tokio::spawn(async move {
            wait_for_signal().await;
            on_signal.request();
        });
        s
    }

    /// Ask the loops to stop, and wake the registered thread.
    pub fn request(&self) {
        self.0.requested.store(true, Ordering::SeqCst);
        if let Ok(sleeper) = self.0.sleeper.lock() {
            if let Some(t) = sleeper.as_ref() {
                t.unpark();
            }
        }
    }

    pub fn requested(&self) -> bool {
        self.0.requested.load(Ordering::SeqCst)
    }

    /// The calling thread parks between ticks (`std::thread::park_timeout`):
    /// unpark it when a stop is requested.
    pub fn wake_this_thread(&self) {
        if let Ok(mut sleeper) = self.0.sleeper.lock() {
            let me = std::thread::current();
            if sleeper.as_ref().is_none_or(|t| t.id() != me.id()) {
                *sleeper = Some(me);
            }
        }
    }
}

#[cfg(unix)]
async fn wait_for_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    match signal(SignalKind::terminate()) {
        Ok(mut term) => {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        Err(e) => {
            tracing::warn!("cannot listen for SIGTERM: {e}");
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

#[cfg(not(unix))]
async fn wait_for_signal() {
    let _ = tokio::signal::ctrl_c().await;
}
