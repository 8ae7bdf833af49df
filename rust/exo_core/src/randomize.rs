//! Per-episode randomisation of the physical parameters (model.md section 5).
//!
//! A [`Randomization`] is a list of ranges, each uniform or log-uniform, over named parameters.
//! Sampling walks the ranges in the canonical parameter order (not insertion order), drawing
//! exactly one uniform variate per range, so a seed gives the same parameters whatever order a
//! user listed them in.

use rand::RngExt;

use crate::error::{check_range, Error, Result};
use crate::options::{check_keys, entry, wrong_type, Bounds, OptionValue, Value};
use crate::params::{param_index, PlantParams, PARAM_SPECS};

/// How a range is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distribution {
    /// Uniform in `[low, high]`; for integer parameters, uniform over the integers in it.
    Uniform,
    /// Uniform in `[ln low, ln high]` (needs `low > 0`).
    LogUniform,
}

impl Distribution {
    /// Parses `"uniform"` or `"log_uniform"` (also `"log"`, `"loguniform"`).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "uniform" => Ok(Self::Uniform),
            "log_uniform" | "loguniform" | "log" => Ok(Self::LogUniform),
            _ => Err(Error::Unknown {
                kind: "distribution",
                name: name.into(),
                allowed: "uniform, log_uniform".into(),
            }),
        }
    }

    /// Canonical name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::LogUniform => "log_uniform",
        }
    }
}

/// One randomised parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Index into [`PARAM_SPECS`].
    pub index: usize,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// Distribution.
    pub dist: Distribution,
}

impl Range {
    /// Builds and validates a range over the parameter `name`.
    pub fn new(name: &str, low: f64, high: f64, dist: Distribution) -> Result<Self> {
        let index = param_index(name)?;
        let spec = &PARAM_SPECS[index];
        let label = |end: &str| format!("randomize[{}].{end}", spec.name);
        check_range(&label("low"), low, spec.min, spec.max)?;
        check_range(&label("high"), high, spec.min, spec.max)?;
        if low > high {
            return Err(Error::invalid(
                format!("randomize[{}]", spec.name),
                format!("low ({low}) must not exceed high ({high})"),
            ));
        }
        if dist == Distribution::LogUniform && low <= 0.0 {
            return Err(Error::invalid(
                format!("randomize[{}]", spec.name),
                format!("a log_uniform range needs low > 0, got {low}"),
            ));
        }
        if spec.integer && (low.fract() != 0.0 || high.fract() != 0.0) {
            return Err(Error::invalid(
                format!("randomize[{}]", spec.name),
                format!("an integer parameter needs whole-number bounds, got [{low}, {high}]"),
            ));
        }
        Ok(Self {
            index,
            low,
            high,
            dist,
        })
    }

    /// Name of the parameter.
    pub fn name(&self) -> &'static str {
        PARAM_SPECS[self.index].name
    }

    fn sample(&self, u: f64) -> f64 {
        let spec = &PARAM_SPECS[self.index];
        let value = match self.dist {
            Distribution::Uniform if spec.integer => {
                (self.low + (u * (self.high - self.low + 1.0)).floor()).min(self.high)
            }
            Distribution::Uniform => self.low + u * (self.high - self.low),
            Distribution::LogUniform => {
                let (a, b) = (self.low.ln(), self.high.ln());
                let v = (a + u * (b - a)).exp();
                if spec.integer {
                    v.round()
                } else {
                    v
                }
            }
        };
        value.clamp(self.low, self.high)
    }
}

/// A set of ranges; parameters not listed keep their base value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Randomization {
    ranges: Vec<Range>,
}

impl Randomization {
    /// No randomisation.
    pub fn none() -> Self {
        Self::default()
    }

    /// Builds from ranges; a parameter listed twice is an error.
    pub fn new(mut ranges: Vec<Range>) -> Result<Self> {
        ranges.sort_by_key(|r| r.index);
        for pair in ranges.windows(2) {
            if pair[0].index == pair[1].index {
                return Err(Error::invalid(
                    "randomize",
                    format!("parameter `{}` is listed twice", pair[0].name()),
                ));
            }
        }
        Ok(Self { ranges })
    }

    /// The training ranges of model.md section 5, around the paper's rig.
    pub fn training() -> Self {
        use Distribution::{LogUniform, Uniform};
        let d = PlantParams::default();
        let rel = |name: &str, nominal: f64, frac: f64| {
            Range::new(
                name,
                nominal * (1.0 - frac),
                nominal * (1.0 + frac),
                Uniform,
            )
        };
        let ranges = [
            Range::new("mu_theta", 0.2, 1.0, Uniform),
            Range::new("bend_amplitude", 0.0, 0.2, Uniform),
            Range::new("bend_phase", 0.0, std::f64::consts::TAU, Uniform),
            Range::new("cable_ea_over_l", 4.0e4, 2.0e5, LogUniform),
            Range::new("presliding_ratio", 0.3, 3.0, LogUniform),
            Range::new("spring_stiffness", 5.0e3, 4.0e4, LogUniform),
            Range::new("slack", 0.0, 5.0e-3, Uniform),
            rel("sheave_radius", d.sheave_radius, 0.02),
            rel("inertia", d.inertia, 0.3),
            rel("damping", d.damping, 0.5),
            rel("loop_omega_n", d.loop_omega_n, 0.2),
            rel("loop_zeta", d.loop_zeta, 0.2),
            Range::new("loop_delay", 0.0, 8.0e-3, Uniform),
            Range::new("torque_max", 7.6, 19.0, Uniform),
            rel("speed_max", d.speed_max, 0.05),
            Range::new("encoder_bits", 12.0, 16.0, Uniform),
            Range::new("force_noise", 0.05, 1.0, LogUniform),
            Range::new("force_bias", -1.0, 1.0, Uniform),
            Range::new("force_cutoff", 100.0, 500.0, Uniform),
            Range::new("force_delay", 0.0, 3.0e-3, Uniform),
        ];
        let ranges = ranges
            .into_iter()
            .collect::<Result<Vec<_>>>()
            .expect("training ranges are valid");
        Self::new(ranges).expect("training ranges are distinct")
    }

    /// The ranges, in canonical parameter order.
    pub fn ranges(&self) -> &[Range] {
        &self.ranges
    }

    /// Whether no parameter is randomised.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// Checks that every draw around `base` passes the constraints between parameters
    /// (see [`crate::params::check_between`]), so that no episode can fail to start.
    pub fn check_feasible(&self, base: &PlantParams) -> Result<()> {
        let (mut lo, mut hi) = (*base, *base);
        for range in &self.ranges {
            lo.set_index(range.index, range.low)?;
            hi.set_index(range.index, range.high)?;
        }
        let randomised = |name: &str| self.ranges.iter().any(|r| r.name() == name);
        let label = if randomised("damping") {
            "randomize[damping].high"
        } else {
            "damping (with the randomised loop_zeta, loop_omega_n and inertia at their lows)"
        };
        crate::params::check_between(&lo, &hi, label)
    }

    /// Draws one parameter set: `base` with every listed parameter replaced by a sample.
    ///
    /// Cross-field constraints (such as the damping limit) are checked on the result.
    pub fn sample<R: rand::Rng + ?Sized>(
        &self,
        base: &PlantParams,
        rng: &mut R,
    ) -> Result<PlantParams> {
        let mut params = *base;
        for range in &self.ranges {
            let u: f64 = rng.random();
            params.set_index(range.index, range.sample(u))?;
        }
        params.validate()?;
        Ok(params)
    }
}

/// `randomize`: `False` or `None` (none), `True` (the training ranges), or a dict mapping
/// parameter names to `(low, high)`, `(low, high, "uniform" | "log_uniform")` or
/// `{"low", "high", "dist"}`.
impl OptionValue for Randomization {
    const KIND: &'static str = "bool | dict";

    fn from_value(name: &str, value: &Value) -> Result<Self> {
        let ranges = match value {
            Value::None | Value::Bool(false) => return Ok(Self::none()),
            Value::Bool(true) => return Ok(Self::training()),
            Value::Map(m) => m,
            other => return Err(wrong_type(name, "a bool or a dict", other)),
        };
        let mut out = Vec::with_capacity(ranges.len());
        for (k, v) in ranges {
            let label = format!("{name}['{k}']");
            let dist = |v: &Value, label: &str| Distribution::parse(v.string(label)?);
            let (low, high, dist) = match v {
                Value::Map(spec) => {
                    check_keys(spec, "randomisation key", &["low", "high", "dist"])?;
                    let get = |key: &str| {
                        entry(spec, key)
                            .ok_or_else(|| Error::invalid(label.clone(), format!("needs `{key}`")))
                    };
                    let low = get("low")?.number(&format!("{label}['low']"))?;
                    let high = get("high")?.number(&format!("{label}['high']"))?;
                    let d = match entry(spec, "dist") {
                        Some(d) => dist(d, &format!("{label}['dist']"))?,
                        None => Distribution::Uniform,
                    };
                    (low, high, d)
                }
                Value::List(items) if (2..=3).contains(&items.len()) => {
                    let d = match items.get(2) {
                        Some(d) => dist(d, &format!("{label}[2] (the distribution)"))?,
                        None => Distribution::Uniform,
                    };
                    (
                        items[0].number(&format!("{label}[0]"))?,
                        items[1].number(&format!("{label}[1]"))?,
                        d,
                    )
                }
                Value::List(items) => {
                    return Err(Error::invalid(
                        label,
                        format!(
                            "must be (low, high) or (low, high, dist), got {} items",
                            items.len()
                        ),
                    ))
                }
                other => {
                    return Err(wrong_type(
                        &label,
                        "(low, high), (low, high, dist) or a dict",
                        other,
                    ))
                }
            };
            out.push(Range::new(k, low, high, dist)?);
        }
        Self::new(out)
    }

    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        // Ranges are checked when built.
        Ok(())
    }

    fn to_value(&self) -> Value {
        if self.is_empty() {
            return Value::Bool(false);
        }
        if *self == Self::training() {
            return Value::Bool(true);
        }
        Value::Map(
            self.ranges
                .iter()
                .map(|r| {
                    let bounds = vec![
                        Value::Float(r.low),
                        Value::Float(r.high),
                        Value::Str(r.dist.name().into()),
                    ];
                    (r.name().to_string(), Value::List(bounds))
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn training_samples_stay_in_range_and_are_reproducible() {
        let r = Randomization::training();
        let base = PlantParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut rng2 = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            let p = r.sample(&base, &mut rng).unwrap();
            assert_eq!(p, r.sample(&base, &mut rng2).unwrap());
            for range in r.ranges() {
                let v = p.get_index(range.index);
                assert!(v >= range.low && v <= range.high, "{} = {v}", range.name());
            }
            assert_eq!(p.encoder_bits.fract(), 0.0);
        }
    }

    #[test]
    fn integer_uniform_reaches_both_ends() {
        let r = Randomization::new(vec![Range::new(
            "encoder_bits",
            12.0,
            16.0,
            Distribution::Uniform,
        )
        .unwrap()])
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut seen = [false; 5];
        for _ in 0..500 {
            let p = r.sample(&PlantParams::default(), &mut rng).unwrap();
            seen[(p.encoder_bits - 12.0) as usize] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn speed_dependent_friction_is_randomisable_outside_the_training_ranges() {
        let name = "friction_speed_coeff";
        let training = Randomization::training();
        assert!(training.ranges().iter().all(|r| r.name() != name));
        assert!(Range::new(name, 0.0, 10.5, Distribution::Uniform).is_err());
        // Last in the canonical order: added to the training ranges, it is drawn after them and
        // leaves their draws as they were.
        let mut ranges = training.ranges().to_vec();
        ranges.push(Range::new(name, 0.0, 2.0, Distribution::Uniform).unwrap());
        let with = Randomization::new(ranges).unwrap();
        let base = PlantParams::default();
        let (mut rng, mut rng2) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
        let mut drawn = Vec::new();
        for _ in 0..200 {
            let a = training.sample(&base, &mut rng).unwrap();
            let b = with.sample(&base, &mut rng2).unwrap();
            assert_eq!(a.friction_speed_coeff, 0.0);
            assert!((0.0..=2.0).contains(&b.friction_speed_coeff));
            drawn.push(b.friction_speed_coeff);
            assert_eq!(
                PlantParams {
                    friction_speed_coeff: 0.0,
                    ..b
                },
                a
            );
            // Keep the two generators in step: `with` drew one more number.
            let _: f64 = rng.random();
        }
        assert!(drawn.iter().any(|&b| b < 0.5) && drawn.iter().any(|&b| b > 1.5));
    }

    #[test]
    fn bad_ranges_are_rejected() {
        assert!(Range::new("mu_theta", 0.8, 0.2, Distribution::Uniform)
            .unwrap_err()
            .to_string()
            .contains("must not exceed"));
        assert!(Range::new("mu_theta", 0.0, 0.5, Distribution::LogUniform).is_err());
        assert!(Range::new("mu_theta", -1.0, 0.5, Distribution::Uniform).is_err());
        assert!(Range::new("nope", 0.0, 0.5, Distribution::Uniform).is_err());
        let a = Range::new("slack", 0.0, 1e-3, Distribution::Uniform).unwrap();
        assert!(Randomization::new(vec![a, a]).is_err());
    }
}
