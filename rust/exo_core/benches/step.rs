//! Criterion benchmark of one control step (1 ms of simulated time at 10 physics substeps).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use exo_core::batch::{BatchEnv, StepBuffers};
use exo_core::env::{EnvConfig, ForceEnv};
use exo_core::randomize::Randomization;
use std::hint::black_box;
use std::time::Instant;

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

/// A batch of 1024 environments with autoreset (default episodes, so resets and
/// pre-tensioning are included), on one thread and on all, in control steps per second:
/// `batch_1024` with the training ranges' randomised parameters, `batch_1024_nominal` with the
/// default (nominal) ones of `exo_env/BowdenForce-v0`.
/// `BENCH_EPISODE=3600` sets hour-long episodes to time stepping alone.
///
/// The loop calls the batch as Python does: from a thread outside the pool, which works beside
/// the global pool's threads (`threads_N`, all cores); `threads_1` runs the loop inside a
/// one-thread pool, where the batch steps on the calling thread alone.
fn bench_batch(c: &mut Criterion) {
    for (name, randomization) in [
        ("batch_1024", Randomization::training()),
        ("batch_1024_nominal", Randomization::none()),
    ] {
        bench_batch_of(c, name, randomization);
    }
}

fn bench_batch_of(c: &mut Criterion, name: &str, randomization: Randomization) {
    let n = 1024;
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(n as u64));
    let all = std::thread::available_parallelism().map_or(1, |p| p.get());
    // The global pool has one thread per core (it may already exist, with that default).
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(all)
        .build_global();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for threads in [1, all] {
        let config = EnvConfig {
            randomization: randomization.clone(),
            episode_seconds: std::env::var("BENCH_EPISODE")
                .ok()
                .and_then(|v| v.parse().ok()),
            ..EnvConfig::default()
        };
        let mut batch = BatchEnv::new(config, n).unwrap();
        let dim = batch.observation_dim();
        let mut obs = vec![0.0f32; n * dim];
        let mut last = vec![0.0f32; n * dim];
        let (mut rew, mut term, mut trunc) = (vec![0.0; n], vec![false; n], vec![false; n]);
        batch.reset(Some(0), &mut obs).unwrap();
        let mut k = 0u64;
        let mut actions = vec![0.0f64; n];
        let mut run = |iters: u64| {
            let start = Instant::now();
            for _ in 0..iters {
                k += 1;
                actions.fill(f64::from(0.3 * ((k as f32) * 0.004).sin()));
                batch
                    .step(
                        &actions,
                        StepBuffers {
                            obs: &mut obs,
                            rewards: &mut rew,
                            terminated: &mut term,
                            truncated: &mut trunc,
                            final_obs: &mut last,
                        },
                    )
                    .unwrap();
                black_box(&obs);
            }
            start.elapsed()
        };
        group.bench_function(format!("threads_{threads}"), |b| {
            b.iter_custom(|iters| {
                if threads == 1 {
                    one.install(|| run(iters))
                } else {
                    run(iters)
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step, bench_batch);
criterion_main!(benches);
