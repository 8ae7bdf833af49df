//! Tests of the scheduler (also run under Miri: see the module's docs).

use super::*;
use std::sync::mpsc;
use std::time::Duration;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// Fills two slices (rows of one and of three elements) chunk by chunk, and checks that
/// every row was written once, by the chunk it belongs to.
fn fill(rows: usize, chunk_rows: usize, workers: Workers) {
    let mut ids = vec![usize::MAX; rows];
    let mut triples = vec![(0, 0); 3 * rows];
    let chunks = rows.div_ceil(chunk_rows);
    let runs: Vec<AtomicUsize> = (0..chunks).map(|_| AtomicUsize::new(0)).collect();
    let parts = (
        Rows::new(&mut ids, rows).unwrap(),
        Rows::new(&mut triples, rows).unwrap(),
    );
    for_each_chunk(parts, chunk_rows, workers, |range, (ids, triples)| {
        assert_eq!(range.start % chunk_rows, 0);
        assert_eq!(range.len(), chunk_rows.min(rows - range.start));
        assert_eq!((ids.len(), triples.len()), (range.len(), 3 * range.len()));
        runs[range.start / chunk_rows].fetch_add(1, Ordering::Relaxed);
        for (k, (id, triple)) in ids.iter_mut().zip(triples.chunks_mut(3)).enumerate() {
            *id = range.start + k;
            triple.fill((range.start / chunk_rows, k));
        }
        Ok(())
    })
    .unwrap();
    assert!(runs.iter().all(|r| r.load(Ordering::Relaxed) == 1));
    assert!(ids.iter().enumerate().all(|(i, &id)| id == i), "{ids:?}");
    for (i, triple) in triples.chunks(3).enumerate() {
        assert!(triple
            .iter()
            .all(|&t| t == (i / chunk_rows, i % chunk_rows)));
    }
}

#[test]
fn every_row_is_run_once_in_its_chunk() {
    let sizes: &[usize] = if cfg!(miri) {
        &[0, 1, 7, 40]
    } else {
        &[0, 1, 7, 100, 1000]
    };
    let threads: &[usize] = if cfg!(miri) { &[1, 3] } else { &[1, 2, 3, 4] };
    for &rows in sizes {
        for chunk_rows in [1, 3, 32] {
            for workers in [Workers::Caller, Workers::CallerAndPool] {
                for &t in threads {
                    pool(t).install(|| fill(rows, chunk_rows, workers));
                }
                // From outside any pool, as from Python: beside the global pool.
                fill(rows, chunk_rows, workers);
            }
        }
    }
}

fn run_on(threads: usize, f: &(dyn Fn(usize) -> Result<()> + Sync)) -> Result<()> {
    let mut rows = vec![0u8; 100];
    pool(threads).install(|| {
        let parts = Rows::new(&mut rows, 100).unwrap();
        for_each_chunk(parts, 1, Workers::CallerAndPool, |range, _| f(range.start))
    })
}

#[test]
fn failures_reach_the_caller_once_every_chunk_has_run() {
    let counts: Vec<AtomicUsize> = (0..100).map(|_| AtomicUsize::new(0)).collect();
    run_on(2, &|i| {
        counts[i].fetch_add(1, Ordering::Relaxed);
        Ok(())
    })
    .unwrap();
    assert!(counts.iter().all(|c| c.load(Ordering::Relaxed) == 1));
    let error = run_on(2, &|i| {
        if i == 37 {
            Err(Error::State("item 37".into()))
        } else {
            Ok(())
        }
    });
    assert!(matches!(error, Err(Error::State(m)) if m == "item 37"));
    // A panic in any chunk, on whichever thread, is raised again in the caller once
    // every chunk has finished (on the calling thread alone, at once).
    for threads in [1, 2] {
        let finished = AtomicUsize::new(0);
        let panic = catch_unwind(AssertUnwindSafe(|| {
            run_on(threads, &|i| {
                assert!(i != 61, "item 61");
                finished.fetch_add(1, Ordering::Relaxed);
                Ok(())
            })
        }))
        .unwrap_err();
        assert_eq!(
            crate::error::panic_message(panic.as_ref()).as_deref(),
            Some("item 61")
        );
        let expected = if threads == 2 { 99 } else { 61 };
        assert_eq!(finished.load(Ordering::Relaxed), expected);
    }
}

#[test]
fn slices_that_do_not_split_alike_are_an_error() {
    let (mut a, mut b) = (vec![0; 6], vec![0; 8]);
    assert!(Rows::new(&mut a, 4).is_err());
    assert!(Rows::new(&mut a, 0).is_err());
    let parts = (Rows::new(&mut a, 3).unwrap(), Rows::new(&mut b, 4).unwrap());
    let called = AtomicUsize::new(0);
    let outcome = for_each_chunk(parts, 1, Workers::CallerAndPool, |_, _| {
        called.fetch_add(1, Ordering::Relaxed);
        Ok(())
    });
    assert!(matches!(outcome, Err(Error::Invalid { .. })));
    assert_eq!(called.load(Ordering::Relaxed), 0);
}

/// Starts helpers as plain threads, and keeps them to be joined.
#[derive(Default)]
struct Threads(Mutex<Vec<std::thread::JoinHandle<()>>>);

impl Spawn for Threads {
    fn spawn(&self, job: impl FnOnce() + Send + 'static) {
        self.0.lock().unwrap().push(std::thread::spawn(job));
    }
}

#[test]
fn helpers_on_plain_threads_share_out_the_chunks() {
    // The board alone, without rayon's pool (whose epoch-based memory reclamation Miri's
    // stricter Stacked Borrows model rejects): under Miri this runs with either model.
    for (rows, helpers) in [(1, 1), (10, 2), (33, 3)] {
        let mut ids = vec![usize::MAX; rows];
        let mut pairs = vec![0.0f64; 2 * rows];
        let task = Task {
            parts: (
                Rows::new(&mut ids, rows).unwrap(),
                Rows::new(&mut pairs, rows).unwrap(),
            ),
            chunk_rows: 2,
            rows,
            f: |range: Range<usize>, (ids, pairs): (&mut [usize], &mut [f64])| {
                for (k, id) in ids.iter_mut().enumerate() {
                    *id = range.start + k;
                }
                pairs.fill(range.start as f64);
                if range.start == 4 {
                    Err(Error::State("chunk at 4".into()))
                } else {
                    Ok(())
                }
            },
        };
        let threads = Threads::default();
        let chunks = rows.div_ceil(2);
        let (outcome, board) = share(&task, chunks, helpers, &threads);
        assert_eq!(outcome.is_err(), rows > 4);
        assert!(ids.iter().enumerate().all(|(i, &id)| id == i));
        assert!(pairs
            .iter()
            .enumerate()
            .all(|(j, &p)| p == (j / 4 * 2) as f64));
        for t in threads.0.into_inner().unwrap() {
            t.join().unwrap();
        }
        assert_eq!(Arc::strong_count(&board), 1);
    }
}

#[test]
fn the_caller_does_not_wait_for_a_late_helper_which_touches_nothing_of_the_call() {
    // A two-thread pool with one thread held busy: the call's helper cannot start, so the
    // calling thread runs every chunk and returns without it.
    let pool = pool(2);
    let (started, busy) = mpsc::channel();
    let (release, held) = mpsc::channel::<()>();
    pool.spawn(move || {
        started.send(()).unwrap();
        // Released once the call has returned; a caller that waited would wait this out.
        let _ = held.recv_timeout(Duration::from_secs(if cfg!(miri) { 600 } else { 30 }));
    });
    busy.recv().unwrap();
    let board = pool.install(|| {
        let caller = std::thread::current().id();
        let mut rows = vec![0u32; 64];
        let threads = Mutex::new(Vec::new());
        let task = Task {
            parts: Rows::new(&mut rows, 64).unwrap(),
            chunk_rows: 4,
            rows: 64,
            f: |range: Range<usize>, chunk: &mut [u32]| {
                threads.lock().unwrap().push(std::thread::current().id());
                chunk.fill(range.start as u32);
                Ok(())
            },
        };
        let (outcome, board) = share(&task, 16, 1, &Pool);
        outcome.unwrap();
        let threads = threads.into_inner().unwrap();
        assert_eq!(threads.len(), 16);
        assert!(threads.iter().all(|&t| t == caller));
        assert!(rows
            .chunks(4)
            .enumerate()
            .all(|(i, c)| c == [4 * i as u32; 4]));
        board
        // The task and the rows are gone here, before the helper has started.
    });
    release.send(()).unwrap();
    // The helper starts now, finds every range empty and lets the board go.
    while Arc::strong_count(&board) > 1 {
        std::thread::yield_now();
    }
    assert_eq!(board.done.load(Ordering::Acquire), 16);
}
