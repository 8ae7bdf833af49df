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

use nalgebra::Complex;

use super::dob::{DobSettings, WithDob};
use super::ffpd::{place_poles, Ffpd, FfpdGains};
use super::pid::{ForcePid, PidGains, PidPid};
use super::{Controller, NominalModel, OpenLoop};
use crate::error::{check_range, Error, Result};

/// Names of the presets.
pub const PRESETS: &[&str] = &["p", "pd", "pid_pid", "ffpd", "dob_ffpd", "open_loop"];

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
    ("spring_stiffness", 1.0e4),
];
/// The DOB+FFPD preset's own poles and derivative filter (tuned with the DOB in the loop).
const DOB_FFPD: &[(&str, f64)] = &[
    ("pole1", 1.05),
    ("pole2", 98.525),
    ("pole3", 98.525),
    ("pole_imag", 139.0),
    ("tau_d", 0.004),
    ("feedforward", 1.0),
    ("spring_stiffness", 1.0e4),
];
const DOB: &[(&str, f64)] = &[
    ("tau_q", 0.003),
    ("q_order", 2.0),
    ("max_estimate", 26.179_938_779_914_94),
    ("slack_force", 2.0),
];

/// Default settings of `preset` (name, value), or an error listing the presets.
pub fn defaults(preset: &str) -> Result<Vec<(&'static str, f64)>> {
    Ok(match preset {
        "p" => P.to_vec(),
        "pd" => PD.to_vec(),
        "pid_pid" => PID_PID.to_vec(),
        "ffpd" => FFPD.to_vec(),
        "dob_ffpd" => DOB_FFPD.iter().chain(DOB).copied().collect(),
        "open_loop" => Vec::new(),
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
    Ok(match preset {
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
        "dob_ffpd" => {
            let outer = ffpd(&s, dt)?;
            let order = s.get("q_order");
            if order.fract() != 0.0 || !(2.0..=4.0).contains(&order) {
                return Err(Error::OutOfRange {
                    name: "q_order".into(),
                    value: order,
                    min: 2.0,
                    max: 4.0,
                });
            }
            let settings = DobSettings {
                tau_q: s.get("tau_q"),
                order: order as usize,
                max_estimate: s.get("max_estimate"),
                slack_force: s.get("slack_force"),
            };
            let model = NominalModel::for_spring(s.get("spring_stiffness"));
            Box::new(WithDob {
                outer,
                dob: super::dob::Dob::new(&model, settings, dt)?,
            })
        }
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
