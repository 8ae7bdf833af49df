//! Fingerprints of whole trajectories, to the bit: a change of the model that is meant to leave
//! the default physics alone (a new parameter defaulting to "off", a faster kernel) must leave
//! these hashes alone too. The expected values were recorded from the code as it was before the
//! change they guard; a change that is meant to alter the trajectories updates them and says so.

use exo_core::batch::{BatchEnv, StepBuffers};
use exo_core::env::{EnvConfig, ForceEnv};
use exo_core::randomize::Randomization;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn add(&mut self, v: f64) {
        for b in v.to_bits().to_le_bytes() {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn add_obs(&mut self, obs: &[f32]) {
        for &v in obs {
            self.add(f64::from(v));
        }
    }
}

fn add_env(h: &mut Fnv, env: &ForceEnv) {
    let plant = env.plant();
    for v in [
        env.info().force,
        env.info().force_measured,
        plant.cable.tension_motor,
        plant.cable.friction,
        plant.servo.angle,
        plant.servo.speed,
        plant.motor_work(),
        plant.stored_energy(),
    ] {
        h.add(v);
    }
}

/// Single environments: the default rig and randomised rigs at several physics rates, with and
/// without the fast-forwarded pre-tension, under random actions.
fn single_env_fingerprint() -> u64 {
    let mut h = Fnv::new();
    for (randomized, substeps, fast_forward) in [
        (false, 10, true),
        (true, 10, true),
        (true, 37, false),
        (true, 1, true),
    ] {
        let mut config = EnvConfig::default();
        if randomized {
            config.randomization = Randomization::training();
        }
        config.physics_substeps = substeps;
        config.episode_seconds = Some(0.6);
        if let Some(p) = config.pretension.as_mut() {
            p.fast_forward = fast_forward;
            p.timeout = 5.0;
        }
        let mut env = ForceEnv::new(config.clone()).unwrap();
        let mut obs = vec![0.0f32; config.observation_dim()];
        let mut actions = ChaCha8Rng::seed_from_u64(u64::from(substeps));
        env.reset(Some(11), &[], &mut obs).unwrap();
        h.add_obs(&obs);
        add_env(&mut h, &env);
        for _ in 0..1500 {
            let a: f64 = actions.random_range(-1.0..=1.0);
            let out = env.step(a, &mut obs).unwrap();
            h.add_obs(&obs);
            h.add(out.reward);
            add_env(&mut h, &env);
            if out.terminated || out.truncated {
                env.reset(None, &[], &mut obs).unwrap();
                h.add_obs(&obs);
            }
        }
    }
    h.0
}

/// A randomised batch (the lockstep lanes).
fn batch_fingerprint() -> u64 {
    let mut h = Fnv::new();
    // 40: a pass of 32 lanes and one of 8.
    let n = 40;
    let config = EnvConfig {
        randomization: Randomization::training(),
        episode_seconds: Some(0.4),
        ..EnvConfig::default()
    };
    let mut b = BatchEnv::new(config, n).unwrap();
    let dim = b.observation_dim();
    let mut obs = vec![0.0f32; n * dim];
    let mut last = obs.clone();
    let (mut rew, mut term, mut trunc) = (vec![0.0; n], vec![false; n], vec![false; n]);
    b.reset(Some(5), &mut obs).unwrap();
    h.add_obs(&obs);
    let mut actions = ChaCha8Rng::seed_from_u64(99);
    for _ in 0..900 {
        // Drawn in float32, as the batch took them before it took float64.
        let a: Vec<f64> = (0..n)
            .map(|_| f64::from(actions.random_range(-1.0f32..=1.0)))
            .collect();
        let out = StepBuffers {
            obs: &mut obs,
            rewards: &mut rew,
            terminated: &mut term,
            truncated: &mut trunc,
            final_obs: &mut last,
        };
        b.step(&a, out).unwrap();
        h.add_obs(&obs);
        h.add_obs(&last);
        for &r in &rew {
            h.add(r);
        }
        for i in 0..n {
            add_env(&mut h, b.env(i));
        }
    }
    h.0
}

#[test]
fn single_environment_trajectories_are_unchanged() {
    let got = single_env_fingerprint();
    println!("single-environment fingerprint {got:#018x}");
    assert_eq!(got, 0xc3b0_34ad_050e_44b5);
}

#[test]
fn batch_trajectories_are_unchanged() {
    let got = batch_fingerprint();
    println!("batch fingerprint {got:#018x}");
    assert_eq!(got, 0xdf8c_e2cf_0d39_b11a);
}
