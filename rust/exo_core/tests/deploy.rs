//! The real-time controller against the environment it was trained in: fed an episode's
//! readings, it gives the episode's commands and observations to the bit (that a step allocates
//! nothing is in `allocation.rs`).

use exo_core::env::deploy::{RealtimeController, Sample};
use exo_core::env::{EnvConfig, ForceEnv, ValidConfig};
use exo_core::learned::{Activation, Layer, Mlp, Squash};
use exo_core::options::Value;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn config(keywords: &[(&str, Value)], residual: bool) -> ValidConfig {
    let options: Vec<(String, Value)> = keywords
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect();
    EnvConfig::from_keywords(&options, residual).unwrap()
}

fn residual_config() -> ValidConfig {
    residual_config_with(&[])
}

fn residual_config_with(extra: &[(&str, Value)]) -> ValidConfig {
    let mut keywords = vec![
        ("randomize", Value::Bool(true)),
        ("base", Value::Str("dob_ffpd_adaptive_robust".into())),
        ("observe_stiffness", Value::Bool(true)),
        ("observe_friction", Value::Bool(true)),
        ("residual_scale", Value::Float(1.0)),
        ("residual_gate", Value::Float(2.0)),
        ("episode_seconds", Value::Float(3.0)),
    ];
    keywords.retain(|(k, _)| extra.iter().all(|(e, _)| e != k));
    keywords.extend(extra.iter().cloned());
    config(&keywords, true)
}

/// A 64-64 tanh actor with random weights (large enough that its actions matter).
fn actor(inputs: usize, seed: u64) -> Mlp {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut layer = |n_in: usize, n_out: usize, act, scale: f32| {
        let w = (0..n_in * n_out)
            .map(|_| rng.random_range(-scale..scale))
            .collect();
        let b = (0..n_out).map(|_| rng.random_range(-0.1..0.1)).collect();
        Layer::new(w, n_in, b, act).unwrap()
    };
    let layers = vec![
        layer(inputs, 64, Activation::Tanh, 0.5),
        layer(64, 64, Activation::Tanh, 0.3),
        layer(64, 1, Activation::Identity, 0.3),
    ];
    Mlp::new(layers, None, Squash::Clip).unwrap()
}

/// The actions of `mlp`, each held for `repeat` calls (the first taken at the first call).
fn acts(mut mlp: Mlp, repeat: i64) -> impl FnMut(&[f32]) -> f64 {
    let (mut calls, mut action) = (0, 0.0);
    move |obs| {
        if calls % repeat == 0 {
            let mut a = [0.0f32];
            mlp.act_batch(obs, &mut a).unwrap();
            action = f64::from(a[0]);
        }
        calls += 1;
        action
    }
}

fn sample(env: &ForceEnv) -> Sample {
    let info = env.info();
    Sample {
        force: info.force_measured,
        speed: info.speed_measured,
        angle: env.encoder_angle(),
        command: info.command,
    }
}

/// Steps `env` with actions from `act` and `controller` on the same readings; checks that the
/// controller's observation and command are the environment's each step.
fn replay(
    mut env: ForceEnv,
    mut controller: RealtimeController,
    seed: u64,
    mut act: impl FnMut(&[f32]) -> f64,
) -> usize {
    let mut obs = vec![0.0f32; env.layout().dim()];
    env.reset(Some(seed), &[], &mut obs).unwrap();
    let period = env.reference().period().unwrap_or(env.params().gait_period);
    controller
        .set_reference(env.reference().clone(), period)
        .unwrap();
    let mut command = controller.start(&sample(&env)).unwrap();
    let mut steps = 0;
    loop {
        assert_eq!(
            controller.observation(),
            &obs[..],
            "observation at step {steps}"
        );
        let out = env.step(act(&obs), &mut obs).unwrap();
        steps += 1;
        // Without command latency the servo held the command of the step.
        assert_eq!(env.info().command, command, "command at step {steps}");
        if out.terminated || out.truncated {
            return steps;
        }
        command = controller.step(&sample(&env)).unwrap();
    }
}

/// Replays a random actor (seeded by `seed`) in the environment and the controller of
/// `config`; returns the episode's steps.
fn replay_actor(config: &ValidConfig, seed: u64) -> usize {
    let mlp = actor(config.observation_dim(), seed);
    let controller = RealtimeController::learned(mlp.clone(), config.clone()).unwrap();
    let env = ForceEnv::new(config.clone()).unwrap();
    replay(env, controller, seed, acts(mlp, 1))
}

/// The servo commands of an episode of the environment of `config` (seed `seed`) under the
/// actor `mlp`, its actions scaled by `scale`.
fn episode_commands(config: &ValidConfig, mlp: &mut Mlp, seed: u64, scale: f32) -> Vec<f64> {
    let mut env = ForceEnv::new(config.clone()).unwrap();
    let mut obs = vec![0.0f32; env.layout().dim()];
    env.reset(Some(seed), &[], &mut obs).unwrap();
    let mut out = Vec::new();
    loop {
        let mut a = [0.0f32];
        mlp.act_batch(&obs, &mut a).unwrap();
        let step = env.step(f64::from(a[0] * scale), &mut obs).unwrap();
        out.push(env.info().command);
        if step.terminated || step.truncated {
            return out;
        }
    }
}

#[test]
fn the_residual_controller_gives_the_environments_commands_to_the_bit() {
    let config = residual_config();
    for seed in [3, 4] {
        assert_eq!(replay_actor(&config, seed), 3000);
    }
}

#[test]
fn the_supervisor_runs_in_the_controller_as_in_the_environment() {
    // A floor the random actor's errors cross: the residual's share rises from zero during the
    // episode, in the controller on the readings as in the environment.
    let config = residual_config_with(&[
        ("residual_error_floor", Value::Float(3.0)),
        ("residual_error_window", Value::Float(0.2)),
    ]);
    let dim = config.observation_dim();
    for seed in [3, 5] {
        assert_eq!(replay_actor(&config, seed), 3000);
        let mut mlp = actor(dim, seed);
        // The supervisor acted: its episode is neither the unsupervised one nor the base's.
        let mut commands =
            |config: &ValidConfig, scale: f32| episode_commands(config, &mut mlp, seed, scale);
        let supervised = commands(&config, 1.0);
        assert_ne!(supervised, commands(&residual_config(), 1.0));
        assert_ne!(supervised, commands(&config, 0.0));
    }
}

#[test]
fn the_warmup_runs_in_the_controller_as_in_the_environment() {
    // The residual brought in over the first 0.4 s: the controller replays the environment to
    // the bit; the first command is the base's, and the episode is neither the base's nor the
    // one without a warm-up.
    let config = residual_config_with(&[("residual_warmup", Value::Float(0.4))]);
    let dim = config.observation_dim();
    for seed in [4, 6] {
        assert_eq!(replay_actor(&config, seed), 3000);
        let mut mlp = actor(dim, seed);
        let mut commands =
            |config: &ValidConfig, scale: f32| episode_commands(config, &mut mlp, seed, scale);
        let warm = commands(&config, 1.0);
        let base = commands(&config, 0.0);
        let plain = commands(&residual_config(), 1.0);
        assert_eq!(warm[0], base[0]);
        assert_ne!(warm[..400], base[..400]);
        assert_ne!(warm[400..], base[400..]);
        assert_ne!(warm[..400], plain[..400]);
    }
}

#[test]
fn the_harm_monitor_runs_in_the_controller_as_in_the_environment() {
    // The monitor's share starts at zero and moves with the correlation of the readings'
    // errors with the residual's delayed, filtered contributions: the controller replays the
    // environment to the bit; the first command is the base's, and the episode is neither the
    // base's nor the unsupervised one.
    let config = residual_config_with(&[("residual_monitor_rate", Value::Float(5.0))]);
    let dim = config.observation_dim();
    for seed in [3, 7] {
        assert_eq!(replay_actor(&config, seed), 3000);
        let mut mlp = actor(dim, seed);
        let mut commands =
            |config: &ValidConfig, scale: f32| episode_commands(config, &mut mlp, seed, scale);
        let monitored = commands(&config, 1.0);
        let base = commands(&config, 0.0);
        assert_eq!(monitored[0], base[0]);
        assert_ne!(monitored, base);
        assert_ne!(monitored, commands(&residual_config(), 1.0));
    }
}

/// An actor that acts along the measured tracking error, `a = clip(g e / 100 N)`: a residual
/// whose contribution takes both signs.
fn feedback_actor(config: &ValidConfig, g: f32) -> Mlp {
    let names = config.layout().names();
    let index = names.iter().position(|n| n == "tracking_error").unwrap();
    let mut w = vec![0.0f32; names.len()];
    w[index] = g;
    let layer = Layer::new(w, names.len(), vec![0.0], Activation::Identity).unwrap();
    Mlp::new(vec![layer], None, Squash::Clip).unwrap()
}

#[test]
fn the_split_harm_monitor_runs_in_the_controller_as_in_the_environment() {
    // Pulls and releases judged apart, for a residual that does both: the controller replays
    // the environment to the bit, and the episode is neither the base's nor the one factor's.
    let options = [("residual_monitor_rate", Value::Float(5.0))];
    let whole = residual_config_with(&options);
    let config = residual_config_with(&[
        options[0].clone(),
        ("residual_monitor_split", Value::Bool(true)),
    ]);
    for (seed, g) in [(3, 2.0), (7, -2.0)] {
        let mut mlp = feedback_actor(&config, g);
        let controller = RealtimeController::learned(mlp.clone(), config.clone()).unwrap();
        let env = ForceEnv::new(config.clone()).unwrap();
        let steps = replay(env, controller, seed, acts(mlp.clone(), 1));
        assert_eq!(steps, 3000);
        let mut commands =
            |config: &ValidConfig, scale: f32| episode_commands(config, &mut mlp, seed, scale);
        let split = commands(&config, 1.0);
        let base = commands(&config, 0.0);
        assert_eq!(split[0], base[0]);
        assert_ne!(split, base);
        assert_ne!(split, commands(&whole, 1.0));
    }
}

#[test]
fn the_latched_gate_runs_in_the_controller_as_in_the_environment() {
    // A gate at 10 N, which the knee gait's 5 N troughs cross every cycle, latched: the
    // controller replays the environment to the bit, and the episode is neither the base's nor
    // the one with the gate judging each reading alone.
    let gate = [("residual_gate", Value::Float(10.0))];
    let plain = residual_config_with(&gate);
    let config =
        residual_config_with(&[gate[0].clone(), ("residual_gate_latch", Value::Bool(true))]);
    for (seed, g) in [(3, 2.0), (7, -2.0)] {
        let mut mlp = feedback_actor(&config, g);
        let controller = RealtimeController::learned(mlp.clone(), config.clone()).unwrap();
        let env = ForceEnv::new(config.clone()).unwrap();
        assert_eq!(replay(env, controller, seed, acts(mlp.clone(), 1)), 3000);
        let mut commands =
            |config: &ValidConfig, scale: f32| episode_commands(config, &mut mlp, seed, scale);
        let latched = commands(&config, 1.0);
        assert_ne!(latched, commands(&config, 0.0));
        assert_ne!(latched, commands(&plain, 1.0));
    }
}

#[test]
fn a_pure_agent_and_a_preset_also_replay_to_the_bit() {
    let plain = config(
        &[
            ("randomize", Value::Bool(true)),
            ("observe_travel", Value::Bool(true)),
            ("episode_seconds", Value::Float(2.0)),
        ],
        false,
    );
    let mlp = actor(plain.observation_dim(), 9);
    let controller = RealtimeController::learned(mlp.clone(), plain.clone()).unwrap();
    replay(
        ForceEnv::new(plain.clone()).unwrap(),
        controller,
        9,
        acts(mlp, 1),
    );
    let controller = RealtimeController::preset("dob_ffpd", &[], plain.clone()).unwrap();
    let mut policy = exo_core::control::preset::build("dob_ffpd", 1e-3, &[]).unwrap();
    let layout = plain.layout().clone();
    policy.reset();
    replay(ForceEnv::new(plain).unwrap(), controller, 11, |obs| {
        f64::from(policy.action(&layout.decode(obs)) as f32)
    });
}

#[test]
fn the_payout_limit_holds_a_paying_out_agent_and_replays_to_the_bit() {
    let keywords = |limit: Option<f64>| {
        let mut k = vec![
            ("randomize", Value::Bool(true)),
            ("observe_travel", Value::Bool(true)),
            ("episode_seconds", Value::Float(1.0)),
        ];
        if let Some(l) = limit {
            k.push(("payout_limit", Value::Float(l)));
        }
        config(&k, false)
    };
    // An actor that always pays out at 0.6 of the rated speed.
    let pay_out = |dim: usize| {
        let layer = Layer::new(vec![0.0; dim], dim, vec![-0.6], Activation::Identity).unwrap();
        Mlp::new(vec![layer], None, Squash::Clip).unwrap()
    };
    let least_travel = |config: ValidConfig| {
        let mut env = ForceEnv::new(config).unwrap();
        let mut obs = vec![0.0f32; env.layout().dim()];
        env.reset(Some(5), &[], &mut obs).unwrap();
        let origin = env.encoder_angle();
        let mut least = f64::INFINITY;
        loop {
            let out = env.step(-0.6, &mut obs).unwrap();
            least = least.min(env.encoder_angle() - origin);
            if out.terminated || out.truncated {
                return least;
            }
        }
    };
    let limit = 0.05;
    let free = least_travel(keywords(None));
    let held = least_travel(keywords(Some(limit)));
    assert!(
        free < -10.0 * limit,
        "without the limit the cable pays out: {free}"
    );
    // Past the limit by at most the servo's stopping distance: 20 ms at the paying-out speed
    // (the 5 ms delay and the loop's time constant, 1/b̂ ≈ 5 ms, with margin).
    let stopping = 0.6 * exo_core::observation::RATED_SPEED * 0.02;
    assert!(
        held <= -limit && held > -limit - stopping,
        "the travel stops at the limit: {held} (free {free})"
    );
    let limited = keywords(Some(limit));
    let mlp = pay_out(limited.observation_dim());
    let controller = RealtimeController::learned(mlp.clone(), limited.clone()).unwrap();
    replay(ForceEnv::new(limited).unwrap(), controller, 5, acts(mlp, 1));
}

#[test]
fn what_cannot_run_on_a_rig_is_refused_with_the_reason() {
    let plain = config(&[], false);
    let err = RealtimeController::preset("dob_ffpd_oracle", &[], plain.clone()).unwrap_err();
    assert!(err.to_string().contains("oracle"), "{err}");
    let err = RealtimeController::learned(actor(3, 0), plain.clone()).unwrap_err();
    assert!(err.to_string().contains("observations"), "{err}");
    let mut c = RealtimeController::preset("pd", &[], plain).unwrap();
    assert!(c.step(&Sample::default()).is_err(), "step before start");
    let bad = Sample {
        force: f64::NAN,
        ..Sample::default()
    };
    let err = c.start(&bad).unwrap_err();
    assert!(err.to_string().contains("sample.force"), "{err}");
}

#[test]
fn an_agent_that_holds_its_action_for_several_periods_replays_to_the_bit() {
    // The environment at `action_repeat` N steps, period by period, what the environment at 1
    // steps with the agent's action held for N steps (only the rewards differ: checked on the
    // commands and forces at the ends of the agent's steps); so the controller made for N,
    // fed every period's readings, must give the latter's commands and observations.
    let monitored = [
        ("residual_monitor_rate", Value::Float(2.0)),
        ("residual_monitor_split", Value::Bool(true)),
        ("residual_error_floor", Value::Float(0.5)),
    ];
    for repeat in [2i64, 3] {
        let with_repeat = |mut keywords: Vec<(&'static str, Value)>| {
            keywords.push(("action_repeat", Value::Int(repeat)));
            keywords
        };
        let every = residual_config_with(&monitored);
        let held = residual_config_with(&with_repeat(monitored.to_vec()));
        let mlp = actor(every.observation_dim(), 21);
        // The equivalence the replay rests on.
        let (mut a, mut b) = (
            ForceEnv::new(every.clone()).unwrap(),
            ForceEnv::new(held.clone()).unwrap(),
        );
        let (mut obs_a, mut obs_b) = (
            vec![0.0f32; a.layout().dim()],
            vec![0.0f32; b.layout().dim()],
        );
        a.reset(Some(21), &[], &mut obs_a).unwrap();
        b.reset(Some(21), &[], &mut obs_b).unwrap();
        let (mut act_a, mut act_b) = (acts(mlp.clone(), repeat), acts(mlp.clone(), 1));
        let mut agent_steps = 0;
        'episode: loop {
            let action = act_b(&obs_b);
            for _ in 0..repeat {
                assert_eq!(act_a(&obs_a), action);
                if a.step(action, &mut obs_a).unwrap().truncated {
                    break 'episode;
                }
            }
            let out = b.step(action, &mut obs_b).unwrap();
            agent_steps += 1;
            assert_eq!(
                a.info().command,
                b.info().command,
                "agent step {agent_steps}"
            );
            assert_eq!(a.info().force, b.info().force, "agent step {agent_steps}");
            assert_eq!(obs_a, obs_b, "agent step {agent_steps}");
            if out.terminated || out.truncated {
                break;
            }
        }
        assert!(agent_steps > 100, "{agent_steps}");
        let controller = RealtimeController::learned(mlp.clone(), held).unwrap();
        replay(
            ForceEnv::new(every).unwrap(),
            controller,
            21,
            acts(mlp, repeat),
        );

        // A pure agent, and a preset served as a policy that holds its action.
        let plain = |keywords: Vec<(&'static str, Value)>| config(&keywords, false);
        let base = vec![
            ("randomize", Value::Bool(true)),
            ("observe_travel", Value::Bool(true)),
            ("episode_seconds", Value::Float(2.0)),
        ];
        let every = plain(base.clone());
        let held = plain(with_repeat(base));
        let mlp = actor(every.observation_dim(), 23);
        let controller = RealtimeController::learned(mlp.clone(), held.clone()).unwrap();
        replay(
            ForceEnv::new(every.clone()).unwrap(),
            controller,
            23,
            acts(mlp, repeat),
        );
        let controller = RealtimeController::preset("dob_ffpd", &[], held).unwrap();
        let mut policy = exo_core::control::preset::build("dob_ffpd", 1e-3, &[]).unwrap();
        let layout = every.layout().clone();
        policy.reset();
        let (mut calls, mut action) = (0, 0.0);
        replay(ForceEnv::new(every).unwrap(), controller, 29, move |obs| {
            if calls % repeat == 0 {
                action = f64::from(policy.action(&layout.decode(obs)) as f32);
            }
            calls += 1;
            action
        });
    }
}
