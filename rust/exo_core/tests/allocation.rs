//! Stepping allocates nothing: a counting global allocator watches 10,000 steps.
//!
//! Only allocations made by the stepping thread while it steps are counted (the test harness's
//! own threads may allocate at any time).

use exo_core::env::{EnvConfig, ForceEnv, ReferenceSpec};
use exo_core::randomize::Randomization;
use exo_core::reference::Reference;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

thread_local! {
    static WATCHED: Cell<bool> = const { Cell::new(false) };
}

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHED.with(|w| w.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_does_not_allocate() {
    let references = [
        ReferenceSpec::Fixed(Reference::knee()),
        ReferenceSpec::Fixed(Reference::table(&[0.0, 0.5, 1.0], &[5.0, 60.0, 5.0], 0.01).unwrap()),
        ReferenceSpec::Multisine {
            components: 6,
            f_low: 0.5,
            f_high: 5.0,
            amplitude: 30.0,
            offset: 40.0,
        },
    ];
    for reference in references {
        let mut config = EnvConfig::default();
        config.reference = reference;
        config.randomization = Randomization::training();
        config.params.bend_amplitude = 0.1;
        config.params.command_latency = 2.0;
        config.episode_seconds = Some(100.0);
        let mut env = ForceEnv::new(config.clone()).unwrap();
        let mut obs = vec![0.0f32; config.observation_dim()];
        env.reset(Some(1), &[], &mut obs).unwrap();
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        WATCHED.with(|w| w.set(true));
        for k in 0..10_000 {
            let action = 0.4 * (k as f64 * 0.003).sin();
            env.step(action, &mut obs).unwrap();
        }
        WATCHED.with(|w| w.set(false));
        assert_eq!(
            ALLOCATIONS.load(Ordering::SeqCst),
            before,
            "{:?}",
            config.reference
        );
    }
}
