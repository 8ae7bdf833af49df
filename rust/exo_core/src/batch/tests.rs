//! Tests of the batch: batch against single environments, threads, autoreset, errors.

use super::*;
use crate::randomize::Randomization;
use crate::EnvConfig;

fn config() -> EnvConfig {
    EnvConfig {
        randomization: Randomization::training(),
        episode_seconds: Some(0.05),
        ..EnvConfig::default()
    }
}

/// The output buffers of a batch of `n` environments of observation length `dim`.
struct Out {
    obs: Vec<f32>,
    last: Vec<f32>,
    rew: Vec<f64>,
    term: Vec<bool>,
    trunc: Vec<bool>,
}

impl Out {
    fn new(batch: &BatchEnv) -> Self {
        let (n, dim) = (batch.len(), batch.observation_dim());
        Self {
            obs: vec![0.0; n * dim],
            last: vec![0.0; n * dim],
            rew: vec![0.0; n],
            term: vec![false; n],
            trunc: vec![false; n],
        }
    }

    fn step(&mut self, batch: &mut BatchEnv, actions: &[f32]) -> Result<()> {
        let actions: Vec<f64> = actions.iter().map(|&a| f64::from(a)).collect();
        batch.step(
            &actions,
            StepBuffers {
                obs: &mut self.obs,
                rewards: &mut self.rew,
                terminated: &mut self.term,
                truncated: &mut self.trunc,
                final_obs: &mut self.last,
            },
        )
    }
}

fn run(n: usize, threads: usize) -> Vec<f32> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| record(n))
}

/// Observations and rewards of `n` environments over 120 steps with resets, stepped from
/// the current thread (a pool's worker, or outside any pool as from Python).
fn record(n: usize) -> Vec<f32> {
    let mut batch = BatchEnv::new(config(), n).unwrap();
    let mut out = Out::new(&batch);
    batch.reset(Some(9), &mut out.obs).unwrap();
    let mut record = out.obs.clone();
    for k in 0..120 {
        let actions: Vec<f32> = (0..n).map(|i| 0.3 * ((k + i) as f32 * 0.1).sin()).collect();
        out.step(&mut batch, &actions).unwrap();
        record.extend_from_slice(&out.obs);
        record.extend(out.rew.iter().map(|&r| r as f32));
    }
    record
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let one = run(200, 1);
    assert_eq!(one, run(200, 2));
    assert_eq!(one, run(200, 3));
    // Called from outside any pool, as from Python: the caller works beside the global
    // pool's threads.
    assert_eq!(one, record(200));
}

#[test]
fn env_i_matches_a_single_env_seeded_with_seed_plus_i() {
    // 5, 13 and 45 environments: the 8-, 16- and 32-lane kernels, and a batch of a full
    // group of 32 and a remainder of 13.
    for n in [5, 13, 45] {
        let watched = [0, 3, n - 1];
        let mut batch = BatchEnv::new(config(), n).unwrap();
        let dim = batch.observation_dim();
        let mut out = Out::new(&batch);
        batch.reset(Some(100), &mut out.obs).unwrap();
        let mut singles: Vec<(usize, ForceEnv, Vec<f32>)> = watched
            .iter()
            .map(|&i| {
                let mut env = ForceEnv::new(config()).unwrap();
                let mut sobs = vec![0.0; dim];
                env.reset(Some(100 + i as u64), &[], &mut sobs).unwrap();
                assert_eq!(&out.obs[i * dim..(i + 1) * dim], &sobs[..]);
                (i, env, sobs)
            })
            .collect();
        for k in 0..200 {
            let actions: Vec<f32> = (0..n)
                .map(|i| 0.2 * ((k * (i + 1)) as f32 * 0.05).cos())
                .collect();
            out.step(&mut batch, &actions).unwrap();
            let Out {
                obs,
                last,
                rew,
                term,
                trunc,
            } = &out;
            for (i, single, sobs) in singles.iter_mut() {
                let i = *i;
                let r = single.step(actions[i] as f64, sobs).unwrap();
                assert_eq!(rew[i], r.reward);
                assert_eq!((term[i], trunc[i]), (r.terminated, r.truncated));
                if r.terminated || r.truncated {
                    assert_eq!(&last[i * dim..(i + 1) * dim], &sobs[..]);
                    single.reset(None, &[], sobs).unwrap();
                }
                assert_eq!(
                    &obs[i * dim..(i + 1) * dim],
                    &sobs[..],
                    "n {n} env {i} step {k}"
                );
            }
        }
    }
}

#[test]
fn configurations_must_agree_on_the_observation_length() {
    let mut other = config();
    other.preview = vec![0.01];
    let err = BatchEnv::from_configs(vec![config(), other]).unwrap_err();
    assert!(err.to_string().contains("configs[1]"), "{err}");
    assert!(BatchEnv::from_configs(Vec::<EnvConfig>::new()).is_err());
    let mut hip = config();
    hip.reference = crate::env::ReferenceSpec::Fixed(crate::reference::Reference::hip());
    assert_eq!(
        BatchEnv::from_configs(vec![config(), hip]).unwrap().len(),
        2
    );
}

#[test]
fn configurations_with_different_physics_steps_each_step_their_own() {
    let fine = EnvConfig {
        physics_substeps: 20,
        ..config()
    };
    let configs = vec![config(), fine.clone(), config(), fine];
    let mut batch = BatchEnv::from_configs(configs.clone()).unwrap();
    let dim = batch.observation_dim();
    let mut out = Out::new(&batch);
    batch.reset(Some(7), &mut out.obs).unwrap();
    let mut singles: Vec<(ForceEnv, Vec<f32>)> = configs
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            let mut env = ForceEnv::new(c).unwrap();
            let mut sobs = vec![0.0; dim];
            env.reset(Some(7 + i as u64), &[], &mut sobs).unwrap();
            (env, sobs)
        })
        .collect();
    for k in 0..40 {
        let actions = vec![0.3 * (k as f32 * 0.1).sin(); 4];
        out.step(&mut batch, &actions).unwrap();
        for (i, (env, sobs)) in singles.iter_mut().enumerate() {
            let r = env.step(actions[i] as f64, sobs).unwrap();
            if r.terminated || r.truncated {
                env.reset(None, &[], sobs).unwrap();
            }
            assert_eq!(
                &out.obs[i * dim..(i + 1) * dim],
                &sobs[..],
                "env {i} step {k}"
            );
        }
    }
}

#[test]
fn a_bad_action_is_named_and_moves_nothing() {
    let mut batch = BatchEnv::new(config(), 3).unwrap();
    let mut out = Out::new(&batch);
    batch.reset(Some(1), &mut out.obs).unwrap();
    let before = out.obs.clone();
    let err = out.step(&mut batch, &[0.0, f32::NAN, 0.0]).unwrap_err();
    assert!(err.to_string().contains("actions[1]"));
    assert_eq!(out.obs, before);
    assert_eq!(batch.env(0).steps(), 0);
}

#[test]
fn a_run_of_episodes_records_each_up_to_its_own_end_and_then_stops() {
    use crate::control::batch::ControllerBatch;
    let configs: Vec<EnvConfig> = [0.02, 0.05, 0.03]
        .iter()
        .map(|&s| EnvConfig {
            episode_seconds: Some(s),
            ..EnvConfig::default()
        })
        .collect();
    let mut batch = BatchEnv::from_configs(configs).unwrap();
    let layout = batch.env(0).layout().clone();
    let mut policy = ControllerBatch::new("dob_ffpd", 1e-3, Vec::new(), layout, 3).unwrap();
    let mut obs = vec![0.0; 3 * batch.observation_dim()];
    batch.reset(Some(1), &mut obs).unwrap();
    let mut run = EpisodeRun::new(3, batch.observation_dim());
    assert_eq!(
        run.advance(&mut batch, &mut policy, &mut obs, 7).unwrap(),
        7
    );
    assert_eq!(
        run.advance(&mut batch, &mut policy, &mut obs, 1000)
            .unwrap(),
        43
    );
    assert!(run.finished());
    assert_eq!(run.lengths(), &[20, 50, 30]);
    assert_eq!(run.force.len(), 3 * 50);
    assert_eq!(
        run.advance(&mut batch, &mut policy, &mut obs, 10).unwrap(),
        0
    );
    let mut other = BatchEnv::new(EnvConfig::default(), 2).unwrap();
    assert!(run.advance(&mut other, &mut policy, &mut obs, 1).is_err());
}

#[test]
fn next_step_autoreset_draws_the_same_episodes_a_step_later() {
    // Episodes of 20, 30 and 50 steps (the ends fall on different steps): under next-step
    // autoreset the step that ends an episode returns its final observation, and the next
    // one, whose action is ignored, the new episode's first observation with reward 0; every
    // other step is the same-step batch's, episode for episode.
    let configs = || -> Vec<EnvConfig> {
        [0.02, 0.05, 0.03]
            .iter()
            .map(|&s| EnvConfig {
                episode_seconds: Some(s),
                ..config()
            })
            .collect()
    };
    let (n, steps) = (3, 170);
    // Per environment and mode: (episode, step in it, obs, reward, terminated, truncated).
    type Event = (usize, usize, Vec<f32>, f64, bool, bool);
    let mut events: [Vec<Vec<Event>>; 2] = [vec![Vec::new(); n], vec![Vec::new(); n]];
    for (m, mode) in [Autoreset::SameStep, Autoreset::NextStep]
        .into_iter()
        .enumerate()
    {
        let mut batch = BatchEnv::from_configs(configs()).unwrap();
        batch.set_autoreset(mode);
        let dim = batch.observation_dim();
        let mut out = Out::new(&batch);
        batch.reset(Some(7), &mut out.obs).unwrap();
        let mut at = vec![(0usize, 0usize); n]; // (episode, step in it)
        let mut waiting = vec![false; n];
        for _ in 0..steps {
            let actions: Vec<f32> = (0..n)
                .map(|i| 0.3 * ((at[i].1 * (i + 2) + 7 * at[i].0) as f32 * 0.09).sin())
                .collect();
            out.step(&mut batch, &actions).unwrap();
            for i in 0..n {
                let row = out.obs[i * dim..(i + 1) * dim].to_vec();
                let (rew, term, trunc) = (out.rew[i], out.term[i], out.trunc[i]);
                if waiting[i] {
                    // The reset step: the first observation of the next episode, nothing else.
                    assert_eq!((rew, term, trunc), (0.0, false, false));
                    assert!(!batch.awaits_reset(i));
                    waiting[i] = false;
                    events[m][i].push((at[i].0, usize::MAX, row, rew, term, trunc));
                    continue;
                }
                let ended = term || trunc;
                if ended && mode == Autoreset::NextStep {
                    assert_eq!(&row[..], &out.last[i * dim..(i + 1) * dim]);
                    assert!(batch.awaits_reset(i));
                    waiting[i] = true;
                }
                let (e, t) = at[i];
                if ended && mode == Autoreset::SameStep {
                    // The final observation, then (as the next-step reset step) the new first.
                    let last = out.last[i * dim..(i + 1) * dim].to_vec();
                    events[m][i].push((e, t, last, rew, term, trunc));
                    events[m][i].push((e + 1, usize::MAX, row, 0.0, false, false));
                } else {
                    events[m][i].push((e, t, row, rew, term, trunc));
                }
                at[i] = if ended { (e + 1, 0) } else { (e, t + 1) };
            }
        }
    }
    let [same_step, next_step] = &events;
    for (i, (same, next)) in same_step.iter().zip(next_step).enumerate() {
        assert!(next.len() > 100 && next.iter().filter(|e| e.1 == usize::MAX).count() >= 2);
        // The same-step record runs ahead by one step an episode: compare what both have.
        assert_eq!(&same[..next.len()], &next[..], "environment {i}");
    }
}

#[test]
fn a_run_of_episodes_records_the_same_under_either_autoreset_and_keeps_the_batchs() {
    use crate::control::batch::ControllerBatch;
    // Episodes of 20, 50 and 30 steps: the record goes on past the shorter ones' ends, where
    // the batch's own next-step autoreset would leave its mark.
    let record = |mode: Autoreset| {
        let configs: Vec<EnvConfig> = [0.02, 0.05, 0.03]
            .iter()
            .map(|&s| EnvConfig {
                episode_seconds: Some(s),
                ..config()
            })
            .collect();
        let mut batch = BatchEnv::from_configs(configs).unwrap();
        batch.set_autoreset(mode);
        let layout = batch.env(0).layout().clone();
        let mut policy = ControllerBatch::new("pd", 1e-3, Vec::new(), layout, 3).unwrap();
        let mut obs = vec![0.0; 3 * batch.observation_dim()];
        batch.reset(Some(3), &mut obs).unwrap();
        let mut run = EpisodeRun::new(3, batch.observation_dim());
        run.advance(&mut batch, &mut policy, &mut obs, 1000)
            .unwrap();
        assert_eq!(batch.autoreset(), mode);
        (run.lengths().to_vec(), run.force)
    };
    assert_eq!(record(Autoreset::SameStep), record(Autoreset::NextStep));
    // A batch with an environment waiting for its next-step reset is no start for a run.
    let mut batch = BatchEnv::new(config(), 2).unwrap();
    batch.set_autoreset(Autoreset::NextStep);
    let mut out = Out::new(&batch);
    batch.reset(Some(3), &mut out.obs).unwrap();
    while !batch.awaits_reset(0) {
        out.step(&mut batch, &[0.0, 0.0]).unwrap();
    }
    let layout = batch.env(0).layout().clone();
    let mut policy = ControllerBatch::new("pd", 1e-3, Vec::new(), layout, 2).unwrap();
    let err = EpisodeRun::new(2, batch.observation_dim())
        .advance(&mut batch, &mut policy, &mut out.obs, 1)
        .unwrap_err();
    assert!(err
        .to_string()
        .contains("environment 0 waits for its next-step reset"));
}
