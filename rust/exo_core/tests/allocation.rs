//! Stepping allocates nothing, nor does a real-time controller period: a counting global
//! allocator watches them.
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

#[test]
fn a_real_time_controller_period_of_base_plus_residual_does_not_allocate() {
    use exo_core::env::deploy::{RealtimeController, Sample};
    use exo_core::learned::{Activation, Layer, Mlp, Squash};
    use exo_core::options::Value;
    let keywords = [
        ("base", Value::Str("dob_ffpd_adaptive_robust".into())),
        ("observe_stiffness", Value::Bool(true)),
        ("observe_friction", Value::Bool(true)),
        ("residual_gate", Value::Float(2.0)),
    ]
    .map(|(k, v)| (k.to_string(), v));
    let config = EnvConfig::from_keywords(&keywords, true).unwrap();
    let dim = config.observation_dim();
    let layer = |n_in: usize, n_out: usize, act| {
        Layer::new(vec![0.05; n_in * n_out], n_in, vec![0.0; n_out], act).unwrap()
    };
    let layers = vec![
        layer(dim, 64, Activation::Tanh),
        layer(64, 64, Activation::Tanh),
        layer(64, 1, Activation::Identity),
    ];
    let mlp = Mlp::new(layers, None, Squash::Clip).unwrap();
    let mut controller = RealtimeController::learned(mlp, config).unwrap();
    let mut s = Sample {
        force: 5.0,
        ..Sample::default()
    };
    controller.start(&s).unwrap();
    controller.step(&s).unwrap();
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    WATCHED.with(|w| w.set(true));
    for i in 0..20_000 {
        s.force = 5.0 + 40.0 * (i as f64 * 1e-3).sin().abs();
        s.angle += 1e-4;
        s.speed = 0.1;
        s.command = controller.step(&s).unwrap();
    }
    WATCHED.with(|w| w.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), before);
}
