//! Physical parameters of the rig: one struct, its defaults (the paper's rig, each with its
//! source) and its validated ranges.
//!
//! Every field is an `f64` in SI units. Fields are addressable by name ([`PlantParams::get`],
//! [`PlantParams::set`]) so that Python can pass a dict; [`PARAM_SPECS`] lists name, default,
//! allowed range and unit of each, in a fixed order that randomisation also follows.
//!
//! Sources: "paper" is Actuators 10(6):108 (2021), section 4.1 and Eq. (27); "model.md" is the
//! project's physics specification, whose section 5 lists the engineering assumptions for what the
//! paper does not publish (the HT-02's inertia, peak torque, encoder).

use crate::error::{check_integer, check_range, Error, Result};
use crate::options::{Bounds, OptionValue, Value};

/// Rated output speed of the servo, 250 r/min (paper 4.1), rad/s: the default speed limit and
/// the scale of actions and of speed observations.
pub const RATED_SPEED: f64 = 250.0 * std::f64::consts::TAU / 60.0;

/// Name, default, allowed range and unit of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Field name, as used in Python dicts.
    pub name: &'static str,
    /// Default value (the paper's rig).
    pub default: f64,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Whether the value must be a whole number.
    pub integer: bool,
    /// SI unit ("-" for dimensionless).
    pub unit: &'static str,
    /// One line: what it is and where the default comes from.
    pub doc: &'static str,
}

macro_rules! plant_params {
    ($( $(#[doc = $doc:literal])+ $field:ident : $default:expr, [$min:expr, $max:expr], $int:literal, $unit:literal; )*) => {
        /// Physical parameters of one episode of the rig (SI units; see [`PARAM_SPECS`]).
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct PlantParams {
            $( $(#[doc = $doc])+ pub $field: f64, )*
        }

        /// The nominal rig: every parameter at its default. The controllers' nominal beliefs
        /// about the rig (the spring their feedforward assumes, the sensor their estimators
        /// align with, ...) read it here, so that each value is declared once.
        pub const NOMINAL: PlantParams = PlantParams { $( $field: $default, )* };

        impl Default for PlantParams {
            fn default() -> Self {
                NOMINAL
            }
        }

        /// Specification of every parameter, in the canonical order.
        pub const PARAM_SPECS: &[ParamSpec] = &[
            $( ParamSpec {
                name: stringify!($field),
                default: $default,
                min: $min,
                max: $max,
                integer: $int,
                unit: $unit,
                doc: concat!($($doc),+),
            }, )*
        ];

        impl PlantParams {
            /// Value of the parameter at `index` in [`PARAM_SPECS`].
            pub fn get_index(&self, index: usize) -> f64 {
                let values = [$( self.$field, )*];
                values[index]
            }

            fn slot_index(&mut self, index: usize) -> &mut f64 {
                let slots = [$( &mut self.$field, )*];
                slots.into_iter().nth(index).expect("index from PARAM_SPECS")
            }
        }
    };
}

plant_params! {
    /// Friction coefficient times total wrap angle of the sheath, μΘ. 0.56 reproduces the
    /// paper's 43 % tension loss under P control (Fig. 8; model.md 3).
    mu_theta: 0.56, [0.0, 3.0], false, "-";
    /// Relative modulation of the wrap angle over a gait cycle, a_Θ (model.md 3; assumption).
    bend_amplitude: 0.0, [0.0, 0.9], false, "-";
    /// Phase φ of the wrap-angle modulation (model.md 3; assumption).
    bend_phase: 0.0, [-7.0, 7.0], false, "rad";
    /// EA/L of the whole inner cable; the motor-side half has k_1 = 2EA/L (model.md 5; assumption).
    cable_ea_over_l: 1.0e5, [1.0e3, 1.0e7], false, "N/m";
    /// Pre-sliding stiffness of the sheath friction σ₀ as a multiple of k_1 (model.md 5).
    presliding_ratio: 1.0, [0.01, 100.0], false, "-";
    /// Spring stiffness k_s; the paper's k1 spring (4.5; its k2 spring is 3e4).
    spring_stiffness: 1.0e4, [100.0, 1.0e6], false, "N/m";
    /// Cable slack at the start of an episode, s_0 (model.md 5; assumption).
    slack: 2.0e-3, [0.0, 0.05], false, "m";
    /// Radius of the motor sheave r_m (model.md 5; assumption).
    sheave_radius: 0.03, [1.0e-3, 0.2], false, "m";
    /// Gear ratio n of the servo's reducer (paper 4.1: 6:1).
    gear_ratio: 6.0, [1.0, 500.0], false, "-";
    /// Motor-side inertia J_e (model.md 5; assumption, not published for the HT-02).
    inertia: 4.0e-5, [1.0e-8, 0.1], false, "kg*m^2";
    /// Motor-side viscous damping b_e; must stay below 2ζω_n J_e (model.md 5: "small").
    damping: 1.0e-4, [0.0, 1.0], false, "N*m*s/rad";
    /// Natural frequency of the velocity loop, √23520 from the paper's Eq. (27).
    loop_omega_n: 153.362_316_101_446_5, [10.0, 5000.0], false, "rad/s";
    /// Damping ratio of the velocity loop, 198.1 / (2 √23520) from Eq. (27).
    loop_zeta: 0.645_856_182_391_508_3, [0.05, 5.0], false, "-";
    /// DC gain of the velocity loop in the output frame, 6·3915/23520 from Eq. (27).
    loop_gain: 0.998_724_489_795_918_3, [0.1, 10.0], false, "-";
    /// Transport delay of the velocity loop; the actual loop lags Eq. (27) by about 5 ms (paper 4.4).
    loop_delay: 5.0e-3, [0.0, 0.05], false, "s";
    /// Peak torque at the output shaft, 2 × the rated 7.6 N·m (paper 4.1; model.md 5 assumption).
    torque_max: 15.2, [0.01, 1000.0], false, "N*m";
    /// Speed limit at the output shaft, the rated 250 r/min (paper 4.1).
    speed_max: RATED_SPEED, [0.01, 1000.0], false, "rad/s";
    /// Resolution of the motor-shaft encoder in bits per turn (model.md 5; assumption).
    encoder_bits: 14.0, [6.0, 24.0], true, "bit";
    /// Standard deviation of the force sensor's white noise σ_F (model.md 5; assumption).
    force_noise: 0.3, [0.0, 50.0], false, "N";
    /// Constant bias of the force sensor (model.md 5; assumption).
    force_bias: 0.0, [-50.0, 50.0], false, "N";
    /// Cut-off frequency of the force sensor's first-order low-pass (model.md 5; assumption).
    force_cutoff: 300.0, [1.0, 1.0e5], false, "Hz";
    /// Transport delay of the force signal (model.md 5; assumption).
    force_delay: 1.0e-3, [0.0, 0.05], false, "s";
    /// Quantisation step of the force reading; 0 disables it (assumption: 12-bit over 200 N).
    force_resolution: 0.05, [0.0, 10.0], false, "N";
    /// Latency of the servo command in whole control periods (model.md 4).
    command_latency: 0.0, [0.0, 50.0], true, "periods";
    /// Gait period used for the sheath-bend modulation when the reference has none (model.md 7).
    gait_period: 1.15, [0.2, 20.0], false, "s";
    // Last, so that every earlier parameter keeps its index: randomisations (which draw in
    // this order) and draws over the validated space give the earlier parameters what they did
    // before this one existed.
    /// Speed dependence of the sheath friction, β: while the cable slides at the motor-end
    /// speed v the capstan ratio is T_d/T_p = e^{−μΘ}/(1 + β|v|), that is μΘ + ln(1 + β|v|)
    /// (≈ μΘ + β|v|). 0 is the paper's speed-independent capstan law (assumption: the
    /// tendon-sheath literature (the paper's refs 17 and 18) reports friction loss rising with
    /// speed, without a value for this rig; 0–2 s/m is a range to randomise over).
    friction_speed_coeff: 0.0, [0.0, 10.0], false, "s/m";
    /// Load rejection of the servo's velocity loop, λ: its feedback gains relative to the I-P
    /// realisation of Eq. (27), with a model-following feedforward that keeps the no-load
    /// response Eq. (27) (model.md 2). 1 is the I-P loop (assumption: the paper identifies the
    /// loop at no load only, which cannot see λ).
    loop_rejection: 1.0, [0.05, 50.0], false, "-";
    /// Viscous drag of the sheath on the sliding cable, c_v: a force c_v·ẋ against the friction
    /// node's speed, independent of the tension (a lubricated sheath's viscous term, as in the
    /// LuGre law's σ₂; the paper's refs 17 and 18 report loss rising with speed). 0 is the
    /// paper's pure capstan law (assumption: no value for this rig).
    friction_viscous: 0.0, [0.0, 5000.0], false, "N*s/m";
    /// Static friction of the sheath above its sliding friction, ρ_s = μ_s / μ_k: while the
    /// friction node sticks (pre-sliding) its capstan bounds are those of ρ_s μΘ, while it slides
    /// those of μΘ, so that the cable breaks away at a higher tension ratio than it slides at
    /// (stick-slip). 1 is the paper's law, with one friction coefficient (assumption: the
    /// Stribeck effect of the LuGre law; the static friction of cable transmissions is
    /// identified above the sliding one, Torres-Charry and Gómez-Mendoza, Lubricants 2022;
    /// 1–1.75 is a range to randomise over that keeps the slow pull's 43 % at the nominal μΘ).
    friction_static_ratio: 1.0, [1.0, 3.0], false, "-";
}

/// Number of parameters.
pub const N_PARAMS: usize = PARAM_SPECS.len();

/// The named rigs: parameter overrides of the defaults (the nominal rig).
///
/// `paper`: the nominal rig with the sheath friction's speed dependence calibrated to the
/// paper's FFPD experiment (`python -m baselines.paper`, docs/paper_presets.md): the largest
/// `friction_speed_coeff` for which slow P-controlled loading still loses 43 ± 3 % of the
/// tension (the fit of the FFPD experiment's lag and fast peaks wants more speed dependence
/// than that allows).
///
/// `viscous`: the nominal rig with the sheath's viscous drag `friction_viscous` fitted the same
/// way to the same FFPD experiment, over the drags that keep the slow pull's 43 ± 3 % (the misfit
/// has its least inside that range); the capstan law itself stays speed-independent.
///
/// `stiction`: the nominal rig with the sheath's viscous drag and its static friction above the
/// sliding friction (`friction_static_ratio`) fitted together to the paper's PD run (its lag and
/// fast peaks, which no row of the reproduction judges), on a grid of the pairs that keep the
/// slow pull's 43 ± 3 %; the FFPD experiment, fitted instead, gives the same pair.
pub const RIGS: &[(&str, &[(&str, f64)])] = &[
    ("nominal", &[]),
    ("paper", &[("friction_speed_coeff", 8.9)]),
    ("viscous", &[("friction_viscous", 370.0)]),
    (
        "stiction",
        &[("friction_viscous", 700.0), ("friction_static_ratio", 2.75)],
    ),
];

/// The overrides of the rig `name`, or an error listing the rigs.
pub fn rig(name: &str) -> Result<&'static [(&'static str, f64)]> {
    RIGS.iter()
        .find(|(n, _)| *n == name)
        .map(|(_, o)| *o)
        .ok_or_else(|| crate::error::Error::Unknown {
            kind: "rig",
            name: name.to_string(),
            allowed: RIGS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        })
}

/// Index of the parameter `name` in [`PARAM_SPECS`], or an error listing the known names.
pub fn param_index(name: &str) -> Result<usize> {
    PARAM_SPECS
        .iter()
        .position(|s| s.name == name)
        .ok_or_else(|| Error::Unknown {
            kind: "parameter",
            name: name.to_string(),
            allowed: PARAM_SPECS
                .iter()
                .map(|s| s.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Checks `value` of `name`, a controller's belief about the rig parameter `param` (the
/// sensor its estimator aligns with, ...), against that parameter's allowed range.
pub fn check_belief(name: &str, value: f64, param: &str) -> Result<f64> {
    let spec = &PARAM_SPECS[param_index(param)?];
    check_range(name, value, spec.min, spec.max)
}

/// Checks one value against the spec at `index`.
pub fn check_param(index: usize, value: f64) -> Result<f64> {
    let spec = &PARAM_SPECS[index];
    if spec.integer {
        check_integer(spec.name, value, spec.min, spec.max).map(|v| v as f64)
    } else {
        check_range(spec.name, value, spec.min, spec.max)
    }
}

/// The constraints between parameters, over every parameter set between `lo` and `hi`
/// (field by field): each is checked at its worst corner, so that a randomisation whose ranges
/// pass can never draw a set that fails. `lo == hi` checks one set; `name` names the offending
/// parameter in the error (`damping` for a set, `randomize[damping].high` for ranges).
pub fn check_between(lo: &PlantParams, hi: &PlantParams, name: &str) -> Result<()> {
    // b_e < 2ζω_n J_e (the I-P loop's proportional gain K_p = 2ζω_n J_e − b_e stays positive):
    // worst at the largest damping and the smallest ζ, ω_n and J_e.
    let damping_limit = 2.0 * lo.loop_zeta * lo.loop_omega_n * lo.inertia;
    if hi.damping >= damping_limit {
        let corner = if lo == hi {
            ""
        } else {
            " at the randomisation's lowest loop_zeta, loop_omega_n and inertia"
        };
        return Err(Error::invalid(
            name,
            format!(
                "{} is out of range: it must stay below 2·loop_zeta·loop_omega_n·inertia = \
                 {damping_limit:.4e} N*m*s/rad{corner}, so that the velocity loop's proportional \
                 gain stays positive; lower the damping or raise loop_zeta, loop_omega_n or \
                 inertia",
                hi.damping
            ),
        ));
    }
    Ok(())
}

impl PlantParams {
    /// Value of the parameter `name`.
    pub fn get(&self, name: &str) -> Result<f64> {
        Ok(self.get_index(param_index(name)?))
    }

    /// Sets the parameter `name` after checking it against its range.
    ///
    /// Cross-field constraints are checked by [`PlantParams::validate`].
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let index = param_index(name)?;
        self.set_index(index, value)
    }

    /// Sets the parameter at `index` after checking it against its range.
    pub fn set_index(&mut self, index: usize, value: f64) -> Result<()> {
        *self.slot_index(index) = check_param(index, value)?;
        Ok(())
    }

    /// Whether the sheath friction depends on the sliding speed: a capstan ratio that falls
    /// with speed (`friction_speed_coeff` > 0) or a viscous drag (`friction_viscous` > 0).
    #[inline]
    pub fn speed_dependent_friction(&self) -> bool {
        self.friction_speed_coeff > 0.0 || self.friction_viscous > 0.0
    }

    /// Whether the sheath's static friction exceeds its sliding friction
    /// (`friction_static_ratio` > 1).
    #[inline]
    pub fn static_friction(&self) -> bool {
        self.friction_static_ratio > 1.0
    }

    /// Whether the plant needs the lockstep kernel's extended build: friction that depends on
    /// speed ([`PlantParams::speed_dependent_friction`]) or on whether the cable sticks
    /// ([`PlantParams::static_friction`]), or a servo feedforward (`loop_rejection` ≠ 1).
    #[inline]
    pub fn extended_kernel(&self) -> bool {
        self.speed_dependent_friction() || self.static_friction() || self.loop_rejection != 1.0
    }

    /// Checks every field against its range, then the constraints between fields.
    pub fn validate(&self) -> Result<()> {
        for index in 0..N_PARAMS {
            check_param(index, self.get_index(index))?;
        }
        check_between(self, self, "damping")
    }

    /// Names and values, in canonical order.
    pub fn to_pairs(&self) -> Vec<(&'static str, f64)> {
        PARAM_SPECS
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name, self.get_index(i)))
            .collect()
    }

    /// Stiffness of the motor-side half of the cable, k_1 = 2 EA/L (N/m).
    pub const fn k1(&self) -> f64 {
        2.0 * self.cable_ea_over_l
    }

    /// Far half of the cable in series with the spring, k_2 = (L/(2EA) + 1/k_s)⁻¹ (N/m).
    pub fn k2(&self) -> f64 {
        1.0 / (1.0 / (2.0 * self.cable_ea_over_l) + 1.0 / self.spring_stiffness)
    }

    /// Pre-sliding stiffness σ₀ (N/m).
    pub fn sigma0(&self) -> f64 {
        self.presliding_ratio * self.k1()
    }
}

/// `(index, value)` pairs from a dict of parameter names to numbers (each checked against its
/// range; the constraints between parameters are checked on the whole set).
pub fn overrides(name: &str, value: &Value) -> Result<Vec<(usize, f64)>> {
    if value.is_none() {
        return Ok(Vec::new());
    }
    value
        .map(name)?
        .iter()
        .map(|(k, v)| {
            let index = param_index(k)?;
            Ok((
                index,
                check_param(index, v.number(&format!("{name}['{k}']"))?)?,
            ))
        })
        .collect()
}

/// `params`: `None` (the defaults) or a dict of names to values applied to the defaults.
impl OptionValue for PlantParams {
    const KIND: &'static str = "dict[str, float] | None";

    fn from_value(name: &str, value: &Value) -> Result<Self> {
        let mut p = Self::default();
        for (index, v) in overrides(name, value)? {
            p.set_index(index, v)?;
        }
        Ok(p)
    }

    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        self.validate()
    }

    fn to_value(&self) -> Value {
        if *self == Self::default() {
            return Value::None;
        }
        Value::Map(
            self.to_pairs()
                .into_iter()
                .map(|(k, v)| (k.to_string(), Value::Float(v)))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_in_spec_order() {
        let p = PlantParams::default();
        p.validate().unwrap();
        for (i, spec) in PARAM_SPECS.iter().enumerate() {
            assert_eq!(p.get_index(i), spec.default, "{}", spec.name);
            assert_eq!(p.get(spec.name).unwrap(), spec.default);
        }
    }

    #[test]
    fn every_parameter_rejects_values_outside_its_range() {
        for spec in PARAM_SPECS {
            let mut p = PlantParams::default();
            let below = spec.min - 1.0;
            let err = p.set(spec.name, below).unwrap_err();
            assert!(
                matches!(&err, Error::OutOfRange { name, .. } if name == spec.name),
                "{err}"
            );
            let msg = err.to_string();
            assert!(msg.contains(spec.name) && msg.contains("allowed"), "{msg}");
            assert!(p.set(spec.name, spec.max * 2.0 + 1.0).is_err());
            assert!(matches!(
                p.set(spec.name, f64::NAN),
                Err(Error::NotFinite { .. })
            ));
            assert!(p.set(spec.name, f64::INFINITY).is_err());
            assert_eq!(
                p,
                PlantParams::default(),
                "a rejected value must not be stored"
            );
        }
    }

    #[test]
    fn integer_parameters_reject_fractions() {
        let mut p = PlantParams::default();
        assert!(matches!(
            p.set("encoder_bits", 13.5),
            Err(Error::NotInteger { .. })
        ));
        p.set("encoder_bits", 12.0).unwrap();
    }

    #[test]
    fn unknown_names_are_rejected_with_the_known_list() {
        let err = PlantParams::default().get("stiffness").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("stiffness") && msg.contains("spring_stiffness"),
            "{msg}"
        );
    }

    #[test]
    fn damping_must_leave_a_positive_proportional_gain() {
        let mut p = PlantParams::default();
        p.damping = 0.5;
        let err = p.validate().unwrap_err();
        assert!(err.to_string().contains("damping"));
    }

    #[test]
    fn stiffness_composition() {
        let p = PlantParams::default();
        approx::assert_relative_eq!(p.k1(), 2.0e5);
        approx::assert_relative_eq!(p.k2(), 1.0 / (1.0 / 2.0e5 + 1.0 / 1.0e4));
    }
}
