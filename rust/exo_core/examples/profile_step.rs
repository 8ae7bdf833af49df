//! A plain stepping loop for profilers (perf, valgrind): `profile_step [substeps] [steps]`.
//! Timings for reports come from the criterion benchmark (`cargo bench --bench step`).

use exo_core::env::{EnvConfig, ForceEnv};
fn main() {
    let substeps: u32 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(10);
    let config = EnvConfig {
        episode_seconds: Some(3600.0),
        physics_substeps: substeps,
        ..EnvConfig::default()
    };
    let mut env = ForceEnv::new(config.clone()).unwrap();
    let mut obs = vec![0.0f32; config.observation_dim()];
    env.reset(Some(0), &[], &mut obs).unwrap();
    let t = std::time::Instant::now();
    let n: u64 = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(2_000_000);
    for k in 0..n {
        let action = 0.3 * ((k as f64) * 0.004).sin();
        let out = env.step(action, &mut obs).unwrap();
        if out.terminated || out.truncated {
            env.reset(None, &[], &mut obs).unwrap();
        }
    }
    println!("{:.1} ns/step", t.elapsed().as_nanos() as f64 / n as f64);
}
