//! A plain stepping loop for profilers (perf, valgrind):
//! `profile_step [substeps] [steps] [batch]` steps one environment, or with `batch` > 1 a
//! randomised batch of that many. Timings for reports come from the criterion benchmarks
//! (`cargo bench --bench step`).

use exo_core::batch::{BatchEnv, StepBuffers};
use exo_core::env::{EnvConfig, ForceEnv};
use exo_core::randomize::Randomization;

fn main() {
    let arg = |i: usize, default: u64| {
        std::env::args()
            .nth(i)
            .map(|s| s.parse().unwrap())
            .unwrap_or(default)
    };
    let substeps = arg(1, 10) as u32;
    let n = arg(2, 2_000_000);
    let batch = arg(3, 1) as usize;
    let start = std::time::Instant::now();
    if batch > 1 {
        let config = EnvConfig {
            physics_substeps: substeps,
            randomization: Randomization::training(),
            ..EnvConfig::default()
        };
        let mut b = BatchEnv::new(config, batch).unwrap();
        let dim = b.observation_dim();
        let mut obs = vec![0.0f32; batch * dim];
        let mut last = obs.clone();
        let (mut rew, mut term, mut trunc) =
            (vec![0.0; batch], vec![false; batch], vec![false; batch]);
        b.reset(Some(0), &mut obs).unwrap();
        let steps = n / batch as u64;
        // With PROFILE_POOL=k the loop runs inside a k-thread pool (as criterion's batch
        // benchmark does) instead of beside the global pool (as calls from Python do).
        let pool = std::env::var("PROFILE_POOL").ok().map(|k| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(k.parse().unwrap())
                .build()
                .unwrap()
        });
        let mut stepping = || {
            for k in 0..steps {
                let actions = vec![f64::from(0.3 * ((k as f32) * 0.004).sin()); batch];
                let out = StepBuffers {
                    obs: &mut obs,
                    rewards: &mut rew,
                    terminated: &mut term,
                    truncated: &mut trunc,
                    final_obs: &mut last,
                };
                b.step(&actions, out).unwrap();
            }
        };
        match &pool {
            Some(p) => p.install(stepping),
            None => stepping(),
        }
        println!(
            "{:.1} ns/env-step",
            start.elapsed().as_nanos() as f64 / (steps * batch as u64) as f64
        );
        return;
    }
    let config = EnvConfig {
        episode_seconds: Some(3600.0),
        physics_substeps: substeps,
        ..EnvConfig::default()
    };
    let mut env = ForceEnv::new(config.clone()).unwrap();
    let mut obs = vec![0.0f32; config.observation_dim()];
    env.reset(Some(0), &[], &mut obs).unwrap();
    for k in 0..n {
        let action = 0.3 * ((k as f64) * 0.004).sin();
        let out = env.step(action, &mut obs).unwrap();
        if out.terminated || out.truncated {
            env.reset(None, &[], &mut obs).unwrap();
        }
    }
    println!(
        "{:.1} ns/step",
        start.elapsed().as_nanos() as f64 / n as f64
    );
}
