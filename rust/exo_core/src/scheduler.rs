//! Work sharing for the batch: a function run over the chunks of rows of several mutable slices
//! at once (a batch's environments and its output buffers), on the calling thread together
//! with the other threads of the current rayon pool.
//!
//! [`for_each_chunk`] cuts the rows into chunks and gives each worker (the calling thread is
//! worker 0) a contiguous range of them. A worker takes the chunks of its own range from the
//! front and, once that is empty, helps the others from the back of theirs. So each environment
//! stays with one thread from step to step (and in its caches) unless the work is uneven.
//!
//! The calling thread works too and never sleeps: it waits for the chunks others took by
//! yielding, and not at all for a helper that woke too late to take any (that one finds nothing
//! to do and touches nothing of the call). A rayon call from outside the pool (as from Python)
//! instead hands all the work to the pool and sleeps until it is done, and waking a sleeping
//! thread takes tens of microseconds on a virtual machine: at N = 1024 that hand-off cost about
//! a fifth of a step on two threads.
//!
//! # Safety
//!
//! All the `unsafe` code of the batch is in this module, and it rests on one argument. The
//! workers share the call through a [`Board`]: one atomic `front..back` range of chunk indices
//! per worker, a count of finished chunks, and a type-erased pointer to the [`Task`] (the
//! slices and the function) on the calling thread's stack.
//!
//! 1. **Each chunk is handed out once.** The ranges start as a partition of the chunk indices,
//!    and a worker takes an index only by the compare-and-swap that moves a range's front or
//!    back past it, so no index is taken twice ([`Board::claim`]); on the calling thread alone
//!    the chunks simply run one after the other. Chunk `i` is rows
//!    `i·c .. min((i + 1)·c, rows)`, so the chunks of different indices are disjoint, and every
//!    slice has `rows` rows (checked by [`Split::rows`] before any work starts): the mutable
//!    slices built from them never alias and stay inside their buffers.
//! 2. **No chunk outlives the borrow.** A worker dereferences the task only to run a chunk it
//!    took, and counts the chunk finished (release) after its function returned or panicked
//!    (panics are caught). The call returns only after it has observed (acquire) every chunk
//!    finished, which a guard ensures on every path out, unwinding included: it first takes
//!    every chunk still untaken, so that no worker can take one later. A helper that starts
//!    after that finds every range empty and never touches the task; it holds the board itself
//!    (by `Arc`), so what it does touch stays alive.
//! 3. **Threads.** Chunks are made on the thread that runs them from slices of `T: Send` (so
//!    `Rows<T>` is `Sync`), and the function is called from several threads at once by shared
//!    reference (so it must be `Sync`).
//!
//! The module's tests (`scheduler/tests.rs`) check this under Miri, which reports any
//! aliasing, out-of-bounds access, use after free or data race that their interleavings reach:
//!
//! ```text
//! MIRIFLAGS="-Zmiri-tree-borrows -Zmiri-ignore-leaks" cargo +nightly miri test -p exo_core --lib scheduler
//! MIRIFLAGS="-Zmiri-ignore-leaks -Zmiri-many-seeds=0..64" \
//!     cargo +nightly miri test -p exo_core --lib scheduler::tests::helpers_on_plain_threads
//! ```
//!
//! The first runs every test on rayon's pool under Tree Borrows (rayon's epoch-based memory
//! reclamation breaks the stricter Stacked Borrows rules; `ignore-leaks` because the pool's
//! threads outlive the tests); the second runs the board on plain threads under Stacked
//! Borrows, with 64 different thread schedules.

use std::any::Any;
use std::marker::PhantomData;
use std::ops::Range;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use crate::error::{Error, Result};

/// A mutable slice cut into rows of equal length, to be split into chunks of rows.
pub struct Rows<'a, T> {
    start: *mut T,
    width: usize,
    rows: usize,
    _borrow: PhantomData<&'a mut [T]>,
}

// SAFETY: a `Rows` hands out mutable chunks of its slice, each to one thread (see the module's
// safety argument, point 3), which moves the access to the elements: `T: Send` suffices.
unsafe impl<T: Send> Sync for Rows<'_, T> {}

impl<'a, T> Rows<'a, T> {
    /// `slice` cut into `rows` rows of equal length (an error unless it divides).
    pub fn new(slice: &'a mut [T], rows: usize) -> Result<Self> {
        let width = slice.len().checked_div(rows).unwrap_or(0);
        if width * rows != slice.len() {
            return Err(Error::invalid(
                "buffer",
                format!("{} elements do not make {rows} rows", slice.len()),
            ));
        }
        Ok(Self {
            start: slice.as_mut_ptr(),
            width,
            rows,
            _borrow: PhantomData,
        })
    }
}

/// Mutable slices split together, chunk by chunk of rows: one [`Rows`] or a tuple of them.
///
/// # Safety
///
/// [`Split::chunk`] must give access to the given rows of every slice and to nothing else, so
/// that chunks of disjoint row ranges never alias, and [`Split::rows`] must be the number of
/// rows of every slice.
pub unsafe trait Split<'a>: Sync {
    /// What the function of [`for_each_chunk`] gets: the chunk's rows of every slice.
    type Chunk;

    /// The number of rows, which every slice must share (`None` if they do not).
    fn rows(&self) -> Option<usize>;

    /// Rows `range` of every slice.
    ///
    /// # Safety
    ///
    /// `range` must lie in `0..rows()`, and no other chunk of any of its rows may be alive.
    unsafe fn chunk(&self, range: Range<usize>) -> Self::Chunk;
}

// SAFETY: the chunk is the rows `range` of the one slice.
unsafe impl<'a, T: Send> Split<'a> for Rows<'a, T> {
    type Chunk = &'a mut [T];

    fn rows(&self) -> Option<usize> {
        Some(self.rows)
    }

    unsafe fn chunk(&self, range: Range<usize>) -> &'a mut [T] {
        // SAFETY: the rows lie within the slice and nobody else has them (the caller's
        // contract), and the slice is borrowed for 'a.
        unsafe {
            std::slice::from_raw_parts_mut(
                self.start.add(range.start * self.width),
                range.len() * self.width,
            )
        }
    }
}

macro_rules! split_tuple {
    ($($part:ident),+) => {
        // SAFETY: the chunk is the rows `range` of each slice, and the slices share their
        // number of rows.
        unsafe impl<'a, $($part: Split<'a>),+> Split<'a> for ($($part,)+) {
            type Chunk = ($($part::Chunk,)+);

            #[allow(non_snake_case)]
            fn rows(&self) -> Option<usize> {
                let ($($part,)+) = self;
                let rows = [$($part.rows()?,)+];
                rows.iter().all(|&r| r == rows[0]).then_some(rows[0])
            }

            #[allow(non_snake_case)]
            unsafe fn chunk(&self, range: Range<usize>) -> Self::Chunk {
                let ($($part,)+) = self;
                // SAFETY: the caller's contract, for each slice.
                unsafe { ($($part.chunk(range.clone()),)+) }
            }
        }
    };
}

split_tuple!(A);
split_tuple!(A, B);
split_tuple!(A, B, C);
split_tuple!(A, B, C, D);
split_tuple!(A, B, C, D, E);
split_tuple!(A, B, C, D, E, F);
split_tuple!(A, B, C, D, E, F, G);
split_tuple!(A, B, C, D, E, F, G, H);

/// Which threads [`for_each_chunk`] runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Workers {
    /// The calling thread alone, chunk after chunk, stopping at the first error.
    Caller,
    /// The calling thread and the other threads of the current rayon pool.
    CallerAndPool,
}

/// The process whose calls first used the pool (and so started its threads).
static POOL_PROCESS: OnceLock<u32> = OnceLock::new();

/// Whether the pool's threads exist in this process. A child forked after the pool started
/// inherits the pool's state but not its threads: a job handed to it would never run, and never
/// be freed, so there the calling thread does all the work.
fn pool_has_threads() -> bool {
    let id = std::process::id();
    *POOL_PROCESS.get_or_init(|| id) == id
}

/// Runs `f(rows, chunk)` for every chunk of `chunk_rows` rows (the last one may be shorter) of
/// the slices `parts`, where `rows` is the chunk's range of row indices and `chunk` those rows
/// of every slice; on the calling thread alone, or shared out as the module describes.
///
/// Returns the first error of `f` (with [`Workers::CallerAndPool`]: the error of some chunk,
/// after every chunk has run), an error if the slices differ in their number of rows, and
/// raises a panic of `f` again in the calling thread once every chunk has finished.
pub fn for_each_chunk<'a, S, F>(parts: S, chunk_rows: usize, workers: Workers, f: F) -> Result<()>
where
    S: Split<'a>,
    F: Fn(Range<usize>, S::Chunk) -> Result<()> + Sync,
{
    let rows = parts.rows().ok_or_else(|| {
        Error::invalid(
            "buffers",
            "the slices split together differ in their number of rows",
        )
    })?;
    let task = Task {
        parts,
        chunk_rows: chunk_rows.max(1),
        rows,
        f,
    };
    let chunks = rows.div_ceil(task.chunk_rows);
    let helpers = match workers {
        Workers::CallerAndPool if pool_has_threads() => {
            (rayon::current_num_threads() - 1).min(chunks.saturating_sub(1))
        }
        _ => 0,
    };
    // A range is packed in one 64-bit word, 32 bits per end.
    if helpers == 0 || chunks > u32::MAX as usize {
        return (0..chunks).try_for_each(|i| task.run(i));
    }
    share(&task, chunks, helpers, &Pool).0
}

/// Starts the helpers of a call.
trait Spawn {
    /// Runs `job` on another thread, some time later.
    fn spawn(&self, job: impl FnOnce() + Send + 'static);
}

/// The current rayon pool.
struct Pool;

impl Spawn for Pool {
    fn spawn(&self, job: impl FnOnce() + Send + 'static) {
        rayon::spawn(job)
    }
}

/// The work of one call: the slices, the chunk size and the function.
struct Task<S, F> {
    parts: S,
    chunk_rows: usize,
    rows: usize,
    f: F,
}

impl<'a, S, F> Task<S, F>
where
    S: Split<'a>,
    F: Fn(Range<usize>, S::Chunk) -> Result<()> + Sync,
{
    /// Runs chunk `i`, which the calling worker must have taken (and `i < chunks`).
    fn run(&self, i: usize) -> Result<()> {
        let start = i * self.chunk_rows;
        let range = start..(start + self.chunk_rows).min(self.rows);
        // SAFETY: chunk `i` is taken once (point 1 of the module's safety argument), and its
        // rows lie in 0..rows.
        let chunk = unsafe { self.parts.chunk(range.clone()) };
        (self.f)(range, chunk)
    }

    /// [`Task::run`] of the task at `task`, for the board.
    ///
    /// # Safety
    ///
    /// `task` must point to a live `Task<S, F>`, and chunk `i` must have been taken by the
    /// calling worker.
    unsafe fn run_erased(task: *const (), i: usize) -> Result<()> {
        // SAFETY: the caller's contract.
        unsafe { (*task.cast::<Self>()).run(i) }
    }
}

/// What stopped a chunk.
enum Failure {
    Error(Error),
    Panic(Box<dyn Any + Send>),
}

/// The state the workers of one call share.
struct Board {
    /// Each worker's range of chunks, `front << 32 | back`.
    ranges: Vec<AtomicU64>,
    chunks: usize,
    done: AtomicUsize,
    failure: Mutex<Option<Failure>>,
    /// The call's [`Task`], valid while any chunk is untaken (see the module's safety argument).
    task: *const (),
    run: unsafe fn(*const (), usize) -> Result<()>,
}

// SAFETY: the task behind the pointer is `Sync` (both `S: Split` and `F` are), and the workers
// dereference it only as the module's safety argument allows; the rest is atomics and a mutex.
unsafe impl Send for Board {}
unsafe impl Sync for Board {}

impl Board {
    /// Takes the first (or with `last`, the last) chunk of worker `w`'s range.
    fn claim(&self, w: usize, last: bool) -> Option<usize> {
        let range = &self.ranges[w];
        let mut current = range.load(Ordering::Acquire);
        loop {
            let (front, back) = (current >> 32, current & 0xffff_ffff);
            if front >= back {
                return None;
            }
            let (next, item) = if last {
                (front << 32 | (back - 1), back - 1)
            } else {
                ((front + 1) << 32 | back, front)
            };
            match range.compare_exchange_weak(current, next, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => return Some(item as usize),
                Err(actual) => current = actual,
            }
        }
    }

    /// Worker `w`: runs its own chunks from the front, then the others' from the back, until
    /// none is left.
    fn work(&self, w: usize) {
        let workers = self.ranges.len();
        for k in 0..workers {
            let owner = (w + k) % workers;
            while let Some(i) = self.claim(owner, k > 0) {
                // SAFETY: this worker took chunk `i`, so the call has not returned and its
                // task is alive (point 2 of the module's safety argument).
                let outcome =
                    catch_unwind(AssertUnwindSafe(|| unsafe { (self.run)(self.task, i) }));
                let failure = match outcome {
                    Ok(Ok(())) => None,
                    Ok(Err(e)) => Some(Failure::Error(e)),
                    Err(payload) => Some(Failure::Panic(payload)),
                };
                if let Some(f) = failure {
                    let mut first = self.failure.lock().unwrap_or_else(|e| e.into_inner());
                    first.get_or_insert(f);
                }
                self.done.fetch_add(1, Ordering::Release);
            }
        }
    }
}

/// Waits, when dropped, until every chunk is finished, after taking those still untaken (so
/// that no worker can start one after the call returns, even when it unwinds).
struct Finish<'b>(&'b Board);

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        let board = self.0;
        for w in 0..board.ranges.len() {
            while board.claim(w, true).is_some() {
                board.done.fetch_add(1, Ordering::Release);
            }
        }
        while board.done.load(Ordering::Acquire) < board.chunks {
            std::thread::yield_now();
        }
    }
}

/// Runs the `chunks` chunks of `task` on the calling thread and `helpers` threads started by
/// `spawner`; returns the outcome and the board (which late helpers may still hold).
fn share<'a, S, F>(
    task: &Task<S, F>,
    chunks: usize,
    helpers: usize,
    spawner: &impl Spawn,
) -> (Result<()>, Arc<Board>)
where
    S: Split<'a>,
    F: Fn(Range<usize>, S::Chunk) -> Result<()> + Sync,
{
    let workers = helpers + 1;
    let bound = |w: usize| (chunks * w / workers) as u64;
    let board = Arc::new(Board {
        ranges: (0..workers)
            .map(|w| AtomicU64::new(bound(w) << 32 | bound(w + 1)))
            .collect(),
        chunks,
        done: AtomicUsize::new(0),
        failure: Mutex::new(None),
        task: (task as *const Task<S, F>).cast(),
        run: Task::<S, F>::run_erased,
    });
    {
        let _finish = Finish(&board);
        for w in 1..workers {
            let board = Arc::clone(&board);
            spawner.spawn(move || board.work(w));
        }
        board.work(0);
    }
    let failure = board
        .failure
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take();
    let outcome = match failure {
        None => Ok(()),
        Some(Failure::Error(e)) => Err(e),
        Some(Failure::Panic(payload)) => resume_unwind(payload),
    };
    (outcome, board)
}

#[cfg(test)]
mod tests;
