//! Criterion benchmark of one control period of the real-time controller: a shipped agent's
//! base plus learned residual (its export in `agents/pretrained`), and its base preset alone,
//! on the readings of a simulated episode (recorded first, replayed in order).

use criterion::{criterion_group, criterion_main, Criterion};
use exo::export::Export;
use exo_core::env::deploy::{RealtimeController, Sample};
use exo_core::env::ForceEnv;
use std::hint::black_box;
use std::path::Path;

const AGENT: &str = "residual_ppo_adaptive";

/// The readings of one episode of the agent's rig under its own controller.
fn readings(export: &Export, mut controller: RealtimeController) -> Vec<Sample> {
    let mut env = ForceEnv::new(export.plant_config(None).unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.layout().dim()];
    env.reset(Some(7), &[], &mut obs).unwrap();
    let sample = |env: &ForceEnv| Sample {
        force: env.info().force_measured,
        speed: env.info().speed_measured,
        angle: env.encoder_angle(),
        command: env.info().command,
    };
    let mut out = vec![sample(&env)];
    let mut command = controller.start(&out[0]).unwrap();
    loop {
        let action = command / exo_core::env::RATED_SPEED;
        let step = env.step(action, &mut obs).unwrap();
        out.push(sample(&env));
        if step.terminated || step.truncated {
            return out;
        }
        command = controller.step(out.last().unwrap()).unwrap();
    }
}

fn bench_controller(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../agents/pretrained")
        .join(AGENT)
        .join("export");
    let export = Export::read(&dir).unwrap();
    let config = export.controller_config(None).unwrap();
    let agent = || RealtimeController::learned(export.mlp.clone(), config.clone()).unwrap();
    let samples = readings(&export, agent());
    let base = config.residual.as_ref().unwrap().base.clone();
    let plain = export.plant_config(None).unwrap();
    let cases: [(String, RealtimeController); 2] = [
        (format!("controller_step/{AGENT}"), agent()),
        (
            format!("controller_step/{base}"),
            RealtimeController::preset(&base, &[], plain).unwrap(),
        ),
    ];
    for (name, mut controller) in cases {
        controller.start(&samples[0]).unwrap();
        let mut k = 1;
        c.bench_function(&name, |b| {
            b.iter(|| {
                if k == samples.len() {
                    controller.start(&samples[0]).unwrap();
                    k = 1;
                }
                let u = controller.step(black_box(&samples[k])).unwrap();
                k += 1;
                black_box(u)
            })
        });
    }
}

criterion_group!(benches, bench_controller);
criterion_main!(benches);
