//! Criterion benchmark of one control step (1 ms of simulated time at 10 physics substeps).

use criterion::{criterion_group, criterion_main, Criterion};
use exo_core::env::{EnvConfig, ForceEnv};
use exo_core::randomize::Randomization;
use std::hint::black_box;

fn bench_step(c: &mut Criterion) {
    for (name, randomization) in [
        ("control_step/nominal", Randomization::none()),
        ("control_step/randomized", Randomization::training()),
    ] {
        let config = EnvConfig {
            randomization,
            episode_seconds: Some(3600.0),
            ..EnvConfig::default()
        };
        let mut env = ForceEnv::new(config.clone()).unwrap();
        let mut obs = vec![0.0f32; config.observation_dim()];
        env.reset(Some(0), &[], &mut obs).unwrap();
        let mut k = 0u64;
        c.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                // A smooth pull-release command keeps the cable loaded and sliding.
                let action = 0.3 * ((k as f64) * 0.004).sin();
                let out = env.step(black_box(action), &mut obs).unwrap();
                if out.terminated || out.truncated {
                    env.reset(None, &[], &mut obs).unwrap();
                }
                black_box(&obs);
            })
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
