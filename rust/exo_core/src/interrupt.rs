//! Cooperative interruption of long calls.
//!
//! The core's long loops (identification, pre-tensioning, rollouts, a batch's resets and steps)
//! call [`Poll::check`] (or [`check`]) every iteration. Every [`INTERVAL`] of wall-clock time it asks the hook the
//! embedding program installed with [`set_hook`] whether the call should stop (the Python
//! bindings install one that runs Python's pending signal handlers, so that Ctrl-C lands within
//! a fraction of a second); without a hook nothing is ever interrupted. An interrupted call
//! returns [`Error::Interrupted`] and leaves the object it ran on as a failed call would.

use std::cell::Cell;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// How often a long loop asks the hook.
pub const INTERVAL: Duration = Duration::from_millis(20);

/// Iterations between two looks at the clock of [`Poll::new`] (a look costs about 20 ns).
const STRIDE: u32 = 64;

static HOOK: OnceLock<fn() -> bool> = OnceLock::new();

/// Installs the hook (once per process; later calls are ignored). It returns `true` when the
/// running call should stop.
pub fn set_hook(hook: fn() -> bool) {
    let _ = HOOK.set(hook);
}

thread_local! {
    static SHARED: std::cell::RefCell<Poll> = std::cell::RefCell::new(Poll::new());
    static STOPPED: Cell<bool> = const { Cell::new(false) };
}

/// [`Poll::check`] on this thread's poll, for loops whose work is spread over many short calls
/// (a batch resetting its environments one after the other). Once it has stopped a call it
/// keeps failing on this thread until [`clear`], so that the rest of the call's work is
/// skipped rather than done.
pub fn check() -> Result<()> {
    if STOPPED.with(Cell::get) {
        return Err(Error::Interrupted);
    }
    let out = SHARED.with(|p| p.borrow_mut().check());
    if out.is_err() {
        STOPPED.with(|s| s.set(true));
    }
    out
}

/// Forgets an interruption of [`check`] on this thread (at the start of every call).
pub fn clear() {
    STOPPED.with(|s| s.set(false));
}

/// The interruption state of one long call.
#[derive(Debug)]
pub struct Poll {
    next: Instant,
    count: u32,
    stride: u32,
}

impl Default for Poll {
    fn default() -> Self {
        Self::new()
    }
}

impl Poll {
    /// A poll for loops of short iterations (it looks at the clock every 64 checks).
    pub fn new() -> Self {
        Self::every(STRIDE)
    }

    /// A poll that looks at the clock every `stride` checks (1 for loops whose iterations may
    /// each take long).
    pub fn every(stride: u32) -> Self {
        Self {
            next: Instant::now() + INTERVAL,
            count: 0,
            stride: stride.max(1),
        }
    }

    /// `Err(Error::Interrupted)` once the hook asks to stop; cheap between looks.
    pub fn check(&mut self) -> Result<()> {
        self.count += 1;
        if self.count < self.stride {
            return Ok(());
        }
        self.count = 0;
        let now = Instant::now();
        if now < self.next {
            return Ok(());
        }
        self.next = now + INTERVAL;
        match HOOK.get() {
            Some(hook) if hook() => Err(Error::Interrupted),
            _ => Ok(()),
        }
    }
}
