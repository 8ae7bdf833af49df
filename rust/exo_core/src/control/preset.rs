//! The named controller presets, with the gains they use unless overridden.
//!
//! Each preset was tuned once on the nominal rig (default parameters, knee reference, seed 0)
//! by the grid search `python -m baselines.tune`, and then frozen; the tuned values and the
//! search that produced them are in `docs/baselines.md`.
//!
//! | preset | controller |
//! |---|---|
//! | `p` | P force control (paper 4.2) |
//! | `pd` | PD force control (the comparison of paper Fig. 14) |
//! | `pid_pid` | PID force loop around a PID speed loop (paper 4.3) |
//! | `ffpd` | FFPD without DOB (paper 4.4) |
//! | `dob_ffpd` | FFPD with the DOB in the inner loop (paper 4.5) |
//! | `open_loop` | the reference value as the speed command (identification sweeps) |
//!
//! Beside them, `pd_paper`, `pid_pid_paper`, `ffpd_paper` and `dob_ffpd_paper` are the paper's
//! controllers as the paper ran them: their settings follow from rules the paper states or
//! implies (one pole set for FFPD and DOB+FFPD by Eq. 26, the DOB as fast as Eq. 15 allows
//! with a margin, PD as FFPD's feedback alone, PID/PID from the lag the paper reports), not
//! from tuning on the simulated rig. The protocol is `python -m baselines.paper`, which
//! recomputes every value frozen here and writes `docs/paper_presets.md`.
//!
//! `ffpd_adaptive` and `dob_ffpd_adaptive` are the tuned FFPD and DOB+FFPD whose stiffness
//! belief K̂ follows an online estimate of the loading-branch stiffness
//! (`control::estimator`): the paper's per-spring re-design, done while they run.
//! `ffpd_oracle` and `dob_ffpd_oracle` are the same (tuned) designs on the true plant (its
//! velocity loop and loading-branch stiffness), told at each reset: not deployable, the
//! reference for what perfect model knowledge buys. `dob_ffpd_oracle_robust` is the oracle of
//! `dob_ffpd_adaptive_robust`: its design on the true plant.
//!
//! `<preset>_robust` are tuned for the whole range of rigs (randomised validation episodes,
//! docs/baselines_robust.md); `<preset>_stiction` from there for the `stiction` rig (the same
//! episodes with its parameters, docs/stiction_rig/baselines.md).

use nalgebra::Complex;

use super::dob::{Dob, DobSettings, WithDob};
use super::estimator::{AdaptiveFfpd, EstimatorSettings, StiffnessEstimator};
use super::ffpd::{place_poles, Ffpd, FfpdGains};
use super::pid::{ForcePid, PidGains, PidPid};
use super::{Controller, Measurement, NominalModel, OpenLoop};
use crate::error::{check_integer, check_range, Error, Result};
use crate::params::{PlantParams, NOMINAL, RATED_SPEED};

/// Names of the presets.
pub const PRESETS: &[&str] = &[
    "p",
    "pd",
    "pid_pid",
    "ffpd",
    "dob_ffpd",
    "open_loop",
    "pd_paper",
    "pid_pid_paper",
    "ffpd_paper",
    "dob_ffpd_paper",
    "ffpd_adaptive",
    "dob_ffpd_adaptive",
    "ffpd_oracle",
    "dob_ffpd_oracle",
    "p_robust",
    "pd_robust",
    "pid_pid_robust",
    "ffpd_robust",
    "dob_ffpd_robust",
    "ffpd_adaptive_robust",
    "dob_ffpd_adaptive_robust",
    "dob_ffpd_oracle_robust",
    "p_stiction",
    "pd_stiction",
    "pid_pid_stiction",
    "ffpd_stiction",
    "dob_ffpd_stiction",
    "ffpd_adaptive_stiction",
    "dob_ffpd_adaptive_stiction",
];

const P: &[(&str, f64)] = &[("kp", 0.431)];
const PD: &[(&str, f64)] = &[("kp", 0.431), ("kd", 0.00446), ("tau_d", 0.001)];
const PID_PID: &[(&str, f64)] = &[
    ("kp", 0.267),
    ("ki", 0.0),
    ("kd", 0.002),
    ("tau_d", 0.004),
    ("inner_kp", 0.5),
    ("inner_ki", 17.3),
    ("inner_kd", 0.0),
    ("inner_tau_d", 0.002),
    ("feedforward", 1.0),
];
const FFPD: &[(&str, f64)] = &[
    ("pole1", 55.1),
    ("pole2", 71.5),
    ("pole3", 71.5),
    ("pole_imag", 139.0),
    ("tau_d", 0.016),
    ("feedforward", 1.0),
    ("spring_stiffness", NOMINAL.spring_stiffness),
];
/// The DOB+FFPD preset's own poles and derivative filter (tuned with the DOB in the loop).
const DOB_FFPD: &[(&str, f64)] = &[
    ("pole1", 1.05),
    ("pole2", 98.525),
    ("pole3", 98.525),
    ("pole_imag", 139.0),
    ("tau_d", 0.004),
    ("feedforward", 1.0),
    ("spring_stiffness", NOMINAL.spring_stiffness),
];
const DOB: &[(&str, f64)] = &[
    ("tau_q", 0.003),
    ("q_order", 2.0),
    ("max_estimate", RATED_SPEED),
    ("slack_force", 2.0),
    ("slack_restart", 0.0),
];

/// The paper presets' triple error pole: b̂/3, the fastest slowest pole whose sum is b̂ (Eq. 26).
const PAPER_POLE: f64 = 198.1 / 3.0;
/// The paper presets' Q-filter time constant: the fastest second-order Q with
/// `sup |Q Δ| = 1/2` against the paper's actual loop (Eq. 27 with its 5 ms delay), Eq. (15) with
/// a gain margin of 2; also the derivative filter of their force error.
const PAPER_TAU_Q: f64 = 0.004_79;
const FFPD_PAPER: &[(&str, f64)] = &[
    ("pole1", PAPER_POLE),
    ("pole2", PAPER_POLE),
    ("pole3", PAPER_POLE),
    ("pole_imag", 0.0),
    ("tau_d", PAPER_TAU_Q),
    ("feedforward", 1.0),
    ("spring_stiffness", NOMINAL.spring_stiffness),
];
/// PD as the paper compares it with FFPD (Fig. 14): overrides of `ffpd_paper`, FFPD's feedback
/// without its feedforward.
const PD_PAPER: &[(&str, f64)] = &[("feedforward", 0.0)];
/// The paper presets' DOB: overrides of the tuned DOB (restarted after slack, Q by Eq. 15).
const DOB_PAPER: &[(&str, f64)] = &[("tau_q", PAPER_TAU_Q), ("slack_restart", 1.0)];
/// The stiffness estimator of the adaptive presets (`control::estimator`).
const ESTIMATOR: &[(&str, f64)] = &[
    ("estimator_forgetting", 0.995),
    ("estimator_window", 16.0),
    ("estimator_min_secant", 1.0e-4),
    ("estimator_settle_travel", 5.0e-4),
    ("estimator_prior", 3.0),
];
/// The DOB of the adaptive and oracle DOB+FFPD: overrides of the tuned DOB, off while the cable
/// is slack and restarted when it is taut again. A held estimate of the loaded loop can hold the
/// cable slack for good once K̂ moves (soft springs: docs/controllers.md).
const DOB_RESTART: &[(&str, f64)] = &[("slack_restart", 1.0)];
/// PID/PID with the outer gains scaled from the tuned preset's until the broad peak lags by the
/// paper's 0.1 s (Fig. 10), the one figure the protocol fits.
const PID_PID_PAPER: &[(&str, f64)] = &[
    ("kp", 0.028),
    ("ki", 0.0),
    ("kd", 0.028 * 0.002 / 0.267),
    ("tau_d", 0.004),
    ("inner_kp", 0.5),
    ("inner_ki", 17.3),
    ("inner_kd", 0.0),
    ("inner_tau_d", 0.002),
    ("feedforward", 1.0),
];

/// The concatenated tables with `overrides` applied (each override names a key of the tables).
fn with_overrides(
    tables: &[&[(&'static str, f64)]],
    overrides: &[(&str, f64)],
) -> Vec<(&'static str, f64)> {
    let mut values: Vec<(&'static str, f64)> =
        tables.iter().flat_map(|t| t.iter().copied()).collect();
    for (key, value) in overrides {
        let slot = values
            .iter_mut()
            .find(|(k, _)| k == key)
            .expect("an override's key is one of the tables'");
        slot.1 = *value;
    }
    values
}

/// The tables of a preset that others are tunings of (the later tables win) and the overrides
/// each of its settings starts from (the adaptive DOB's restart after slack).
type Layers = (&'static [Table], Table);
type Table = &'static [(&'static str, f64)];

mod tunings;
use tunings::TUNINGS;

fn layers(preset: &str) -> Option<Layers> {
    Some(match preset {
        "p" => (&[P], &[]),
        "pd" => (&[PD], &[]),
        "pid_pid" => (&[PID_PID], &[]),
        "ffpd" => (&[FFPD], &[]),
        "dob_ffpd" => (&[DOB_FFPD, DOB], &[]),
        "ffpd_adaptive" => (&[FFPD, ESTIMATOR], &[]),
        "dob_ffpd_adaptive" => (&[DOB_FFPD, DOB, ESTIMATOR], DOB_RESTART),
        _ => return None,
    })
}

/// The preset `preset` is a tuning of and its overrides, if it is one of [`TUNINGS`]
/// (`control/preset/tunings.rs`).
fn tuning(preset: &str) -> Option<(&'static str, Table)> {
    TUNINGS.iter().find_map(|(suffix, family)| {
        let base = preset.strip_suffix(suffix)?;
        family.iter().find(|(b, _)| *b == base).copied()
    })
}

/// Default settings of `preset` (name, value), or an error listing the presets.
pub fn defaults(preset: &str) -> Result<Vec<(&'static str, f64)>> {
    if let Some((tables, start)) = layers(preset) {
        return Ok(with_overrides(tables, start));
    }
    if let Some((base, tuned)) = tuning(preset) {
        let (tables, start) = layers(base).expect("a tuning's base preset has layers");
        return Ok(with_overrides(tables, &[start, tuned].concat()));
    }
    Ok(match preset {
        "open_loop" => Vec::new(),
        "pd_paper" => with_overrides(&[FFPD_PAPER], PD_PAPER),
        "pid_pid_paper" => PID_PID_PAPER.to_vec(),
        "ffpd_paper" => FFPD_PAPER.to_vec(),
        "dob_ffpd_paper" => with_overrides(&[FFPD_PAPER, DOB], DOB_PAPER),
        "ffpd_oracle" => FFPD.to_vec(),
        // The oracle of `dob_ffpd_adaptive_robust`: its settings, without the estimator.
        "dob_ffpd_oracle_robust" => {
            let (_, robust) = tuning("dob_ffpd_adaptive_robust").expect("a tuned preset");
            with_overrides(&[DOB_FFPD, DOB], &[DOB_RESTART, robust].concat())
        }
        "dob_ffpd_oracle" => with_overrides(&[DOB_FFPD, DOB], DOB_RESTART),
        other => {
            return Err(Error::Unknown {
                kind: "controller preset",
                name: other.into(),
                allowed: PRESETS.join(", "),
            })
        }
    })
}

/// The settings of `preset` with `overrides` applied; an unknown key is an error naming the
/// preset's keys.
pub fn settings(preset: &str, overrides: &[(String, f64)]) -> Result<Vec<(&'static str, f64)>> {
    let mut values = defaults(preset)?;
    for (key, value) in overrides {
        match values.iter_mut().find(|(k, _)| k == key) {
            Some(slot) => slot.1 = *value,
            None => {
                return Err(Error::Unknown {
                    kind: "setting",
                    name: format!("{key}` for preset `{preset}"),
                    allowed: values
                        .iter()
                        .map(|(k, _)| *k)
                        .collect::<Vec<_>>()
                        .join(", "),
                })
            }
        }
    }
    Ok(values)
}

#[derive(Debug, Clone)]
struct Settings(Vec<(&'static str, f64)>);

impl Settings {
    fn get(&self, key: &str) -> f64 {
        self.0
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| *v)
            .expect("preset keys are fixed")
    }
}

/// The FFPD poles of the settings: `pole1`, `pole2 + j·pole_imag`, `pole3 − j·pole_imag`.
fn poles(s: &Settings) -> [Complex<f64>; 3] {
    let imag = s.get("pole_imag");
    [
        Complex::new(s.get("pole1"), 0.0),
        Complex::new(s.get("pole2"), imag),
        Complex::new(s.get("pole3"), -imag),
    ]
}

fn ffpd(s: &Settings, dt: f64) -> Result<Ffpd> {
    let spring = check_range("spring_stiffness", s.get("spring_stiffness"), 100.0, 1e6)?;
    let model = NominalModel::for_spring(spring);
    let (kp, kd) = place_poles(poles(s), &model)?;
    let gains = FfpdGains {
        kp,
        kd,
        tau_d: s.get("tau_d"),
        feedforward: s.get("feedforward"),
    };
    Ffpd::new(model, gains, dt)
}

/// The nominal model a preset's settings describe (for the DOB and analyses).
pub fn nominal_model(preset: &str, overrides: &[(String, f64)]) -> Result<NominalModel> {
    let s = Settings(settings(preset, overrides)?);
    Ok(match s.0.iter().find(|(k, _)| *k == "spring_stiffness") {
        Some(&(_, k)) => NominalModel::for_spring(k),
        None => NominalModel::paper(),
    })
}

/// The DOB of the settings, on the nominal velocity loop.
fn dob(s: &Settings, dt: f64) -> Result<Dob> {
    Dob::new(
        &NominalModel::for_spring(s.get("spring_stiffness")),
        dob_settings(s)?,
        dt,
    )
}

fn dob_settings(s: &Settings) -> Result<DobSettings> {
    Ok(DobSettings {
        tau_q: s.get("tau_q"),
        order: check_integer("q_order", s.get("q_order"), 2.0, 4.0)? as usize,
        max_estimate: s.get("max_estimate"),
        slack_force: s.get("slack_force"),
        slack_restart: check_integer("slack_restart", s.get("slack_restart"), 0.0, 1.0)? == 1,
    })
}

/// FFPD, or DOB+FFPD with `with_dob`, designed on the episode's true plant once it is told it
/// ([`Controller::set_plant`]); on the nominal model until then. Not deployable (a real rig does
/// not reveal its parameters): the reference for what perfect model knowledge buys. The poles
/// are the settings' scaled so that they sum to the true loop's `b` (Eq. 26).
struct Oracle {
    settings: Settings,
    dt: f64,
    with_dob: bool,
    inner: Box<dyn Controller>,
}

impl Oracle {
    fn new(settings: Settings, dt: f64, with_dob: bool) -> Result<Self> {
        let inner = Self::design(&settings, &NominalModel::paper(), dt, with_dob)?;
        Ok(Self {
            settings,
            dt,
            with_dob,
            inner,
        })
    }

    fn design(
        s: &Settings,
        model: &NominalModel,
        dt: f64,
        with_dob: bool,
    ) -> Result<Box<dyn Controller>> {
        let scale = model.b / NominalModel::paper().b;
        let (kp, kd) = place_poles(poles(s).map(|p| p * scale), model)?;
        let gains = FfpdGains {
            kp,
            kd,
            tau_d: s.get("tau_d"),
            feedforward: s.get("feedforward"),
        };
        let outer = Ffpd::new(*model, gains, dt)?;
        Ok(if with_dob {
            Box::new(WithDob {
                outer,
                dob: Dob::new(model, dob_settings(s)?, dt)?,
            })
        } else {
            Box::new(outer)
        })
    }
}

impl Controller for Oracle {
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn command(&mut self, m: &Measurement) -> f64 {
        self.inner.command(m)
    }

    fn set_plant(&mut self, params: &PlantParams) -> Result<()> {
        let model = NominalModel::true_plant(params);
        // The user set the plant, not the gains: say which plant the design failed on.
        self.inner = Self::design(&self.settings, &model, self.dt, self.with_dob).map_err(|e| {
            Error::invalid(
                "oracle",
                format!(
                    "its design on this episode's true plant (loop b = {:.1} 1/s, c = {:.1} \
                     1/s², stiffness {:.0} N/m) fails: {e}; the rig is beyond what the design \
                     rule covers",
                    model.b, model.c, model.stiffness
                ),
            )
        })?;
        Ok(())
    }
}

/// The stiffness estimator of the settings, starting from the spring belief's K̂.
fn estimator(s: &Settings, dt: f64) -> Result<StiffnessEstimator> {
    let model = NominalModel::for_spring(s.get("spring_stiffness"));
    let settings = EstimatorSettings {
        nominal: model.stiffness,
        forgetting: s.get("estimator_forgetting"),
        window: check_integer("estimator_window", s.get("estimator_window"), 1.0, 1000.0)? as usize,
        min_secant: s.get("estimator_min_secant"),
        settle_travel: s.get("estimator_settle_travel"),
        prior: s.get("estimator_prior"),
        ..EstimatorSettings::default()
    };
    StiffnessEstimator::new(settings, model.sheave_radius, dt)
}

/// Builds the controller `preset` at sample time `dt` (s) with `overrides` applied.
pub fn build(preset: &str, dt: f64, overrides: &[(String, f64)]) -> Result<Box<dyn Controller>> {
    check_range("dt", dt, 1e-5, 1.0)?;
    let s = Settings(settings(preset, overrides)?);
    let pid = |prefix: &str| PidGains {
        kp: s.get(&format!("{prefix}kp")),
        ki: s.get(&format!("{prefix}ki")),
        kd: s.get(&format!("{prefix}kd")),
        tau_d: s.get(&format!("{prefix}tau_d")),
    };
    // A paper preset is built as the controller it is a setting of (PD as FFPD's feedback).
    let preset = TUNINGS
        .iter()
        .find_map(|(suffix, _)| preset.strip_suffix(suffix))
        .unwrap_or(preset);
    let kind = match preset {
        "pd_paper" => "ffpd",
        "ffpd_adaptive" | "dob_ffpd_adaptive" | "ffpd_oracle" | "dob_ffpd_oracle" => preset,
        other => other.strip_suffix("_paper").unwrap_or(other),
    };
    Ok(match kind {
        "p" => Box::new(ForcePid::new(PidGains::p(s.get("kp")), dt)?),
        "pd" => Box::new(ForcePid::new(
            PidGains {
                kp: s.get("kp"),
                ki: 0.0,
                kd: s.get("kd"),
                tau_d: s.get("tau_d"),
            },
            dt,
        )?),
        "pid_pid" => Box::new(PidPid::new(
            pid(""),
            pid("inner_"),
            s.get("feedforward"),
            dt,
        )?),
        "ffpd" => Box::new(ffpd(&s, dt)?),
        "dob_ffpd" => Box::new(WithDob {
            outer: ffpd(&s, dt)?,
            dob: dob(&s, dt)?,
        }),
        "ffpd_adaptive" => Box::new(AdaptiveFfpd {
            ffpd: ffpd(&s, dt)?,
            dob: None,
            estimator: estimator(&s, dt)?,
        }),
        "ffpd_oracle" => Box::new(Oracle::new(s, dt, false)?),
        "dob_ffpd_oracle" => Box::new(Oracle::new(s, dt, true)?),
        "dob_ffpd_adaptive" => Box::new(AdaptiveFfpd {
            ffpd: ffpd(&s, dt)?,
            dob: Some(dob(&s, dt)?),
            estimator: estimator(&s, dt)?,
        }),
        "open_loop" => Box::new(OpenLoop),
        _ => unreachable!("settings() rejected unknown presets"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_builds_with_its_defaults() {
        for name in PRESETS {
            build(name, 1e-3, &[]).unwrap();
        }
    }

    #[test]
    fn unknown_presets_and_keys_are_rejected_by_name() {
        let err = build("lqr", 1e-3, &[]).err().unwrap().to_string();
        assert!(err.contains("lqr") && err.contains("dob_ffpd"), "{err}");
        let err = build("pd", 1e-3, &[("ki".into(), 1.0)])
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("ki") && err.contains("tau_d"), "{err}");
        let err = build("ffpd", 1e-3, &[("pole1".into(), 80.0)])
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("sum to"), "{err}");
        let err = build("dob_ffpd", 1e-3, &[("q_order".into(), 1.0)])
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("q_order"), "{err}");
    }
}
