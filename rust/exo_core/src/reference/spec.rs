//! How an environment obtains its reference: [`ReferenceSpec`], built from a name or a dict of
//! options ([`ReferenceSpec::from_value`]) with every profile's defaults.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::random::MAX_PEAKS;
use super::{Peak, RandomGait, Reference, GAIT_PERIOD};
use crate::error::{check_range, Error, Result};
use crate::options::{check_keys, entry, wrong_type, Bounds, OptionValue, Value};

/// Names of the profiles.
pub const REFERENCE_NAMES: &[&str] = &[
    "knee",
    "hip",
    "ankle",
    "gait",
    "sweep",
    "step",
    "multisine",
    "random_gait",
    "constant",
    "table",
    "mixture",
];

/// How the reference of an episode is obtained.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// The same profile every episode.
    Fixed(Reference),
    /// A new random multisine every episode, drawn from the episode's generator.
    Multisine {
        components: usize,
        f_low: f64,
        f_high: f64,
        amplitude: f64,
        offset: f64,
    },
    /// A new random gait profile every episode, drawn from the episode's generator.
    RandomGait(RandomGait),
    /// One of several specifications every episode, drawn with equal chances from the
    /// episode's generator (then the drawn one's own draws, if it is random).
    Mixture(Vec<ReferenceSpec>),
}

impl ReferenceSpec {
    /// The episode's profile (a random one drawn from `rng`).
    pub fn instantiate<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Reference> {
        match self {
            Self::Fixed(r) => Ok(r.clone()),
            Self::Multisine {
                components,
                f_low,
                f_high,
                amplitude,
                offset,
            } => Reference::multisine(*components, *f_low, *f_high, *amplitude, *offset, rng),
            Self::RandomGait(g) => Reference::random_gait(g, rng),
            Self::Mixture(specs) => specs[rng.random_range(0..specs.len())].instantiate(rng),
        }
    }

    /// The profile of every episode, if it is the same every episode.
    pub fn fixed(&self) -> Option<&Reference> {
        match self {
            Self::Fixed(r) => Some(r),
            Self::Multisine { .. } | Self::RandomGait(_) | Self::Mixture(_) => None,
        }
    }

    /// Checks the profile's settings (a random profile is drawn once with a fixed seed; each
    /// of a mixture's specifications is checked).
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::Mixture(specs) => specs.iter().try_for_each(Self::validate),
            _ => self
                .instantiate(&mut ChaCha8Rng::seed_from_u64(0))
                .map(|_| ()),
        }
    }

    /// Period of the profile, if it has one.
    pub fn period(&self) -> Option<f64> {
        match self {
            Self::Fixed(r) => r.period(),
            Self::Multisine { .. } | Self::RandomGait(_) | Self::Mixture(_) => None,
        }
    }

    /// Length of the profile, if it has one (a sweep's or a step's).
    pub fn natural_duration(&self) -> Option<f64> {
        match self {
            Self::Fixed(r) => r.natural_duration(),
            Self::Multisine { .. } | Self::RandomGait(_) | Self::Mixture(_) => None,
        }
    }

    /// The profile `name` with the options in `options` (each profile's keys and defaults are
    /// those below; an unknown key is an error listing the profile's keys).
    pub fn from_options(name: &str, options: &[(String, Value)]) -> Result<Self> {
        let num = |k: &str, default: f64| match entry(options, k) {
            Some(v) => v.number(&format!("reference['{k}']")),
            None => Ok(default),
        };
        let keys = |allowed: &[&str]| check_keys(options, "reference key", allowed);
        let spec = match name {
            "knee" | "hip" | "ankle" | "gait" => {
                keys(&["period", "base", "scale", "peaks"])?;
                let Reference::Gait(template) = (match name {
                    "knee" => Reference::knee(),
                    "hip" => Reference::hip(),
                    _ => Reference::ankle(),
                }) else {
                    unreachable!("gait presets are gait profiles")
                };
                let period = num("period", template.period)?;
                let scale = num("scale", 1.0)?;
                let peaks = match entry(options, "peaks") {
                    Some(v) => peaks(v, scale)?,
                    None if name == "gait" => {
                        return Err(Error::invalid(
                            "reference 'gait'",
                            "needs `peaks`: a list of (center, width, amplitude)",
                        ))
                    }
                    None => {
                        // Stretch the preset's timing with the period.
                        let stretch = period / GAIT_PERIOD;
                        template
                            .peaks
                            .iter()
                            .map(|p| Peak {
                                center: p.center * stretch,
                                width: p.width * stretch,
                                amplitude: p.amplitude * scale,
                            })
                            .collect()
                    }
                };
                Self::Fixed(Reference::gait(period, num("base", template.base)?, peaks)?)
            }
            "sweep" => {
                keys(&["f0", "f1", "duration", "amplitude", "offset"])?;
                let Reference::Sweep(d) = Reference::sweep() else {
                    unreachable!("the sweep preset is a sweep")
                };
                Self::Fixed(Reference::sweep_with(
                    num("f0", d.f0)?,
                    num("f1", d.f1)?,
                    num("duration", d.duration)?,
                    num("amplitude", d.amplitude)?,
                    num("offset", d.offset)?,
                )?)
            }
            "step" => {
                keys(&["time", "base", "height", "rise_time"])?;
                let Reference::Step(d) = Reference::step() else {
                    unreachable!("the step preset is a step")
                };
                Self::Fixed(Reference::step_with(
                    num("time", d.time)?,
                    num("base", d.base)?,
                    num("height", d.height)?,
                    num("rise_time", d.rise_time)?,
                )?)
            }
            "multisine" => {
                keys(&["components", "f_low", "f_high", "amplitude", "offset"])?;
                let components = num("components", 6.0)?;
                if components.fract() != 0.0 || !(1.0..=64.0).contains(&components) {
                    return Err(Error::invalid(
                        "reference['components']",
                        format!("{components} must be a whole number in [1, 64]"),
                    ));
                }
                let spec = Self::Multisine {
                    components: components as usize,
                    f_low: num("f_low", 0.5)?,
                    f_high: num("f_high", 5.0)?,
                    amplitude: num("amplitude", 30.0)?,
                    offset: num("offset", 40.0)?,
                };
                // Validate once now rather than at the first reset.
                spec.validate()?;
                spec
            }
            "random_gait" => {
                keys(&[
                    "peaks",
                    "period_low",
                    "period_high",
                    "width_low",
                    "width_high",
                    "amplitude_low",
                    "amplitude_high",
                    "base",
                ])?;
                let d = RandomGait::default();
                let peaks = num("peaks", d.peaks as f64)?;
                if peaks.fract() != 0.0 || !(1.0..=MAX_PEAKS as f64).contains(&peaks) {
                    return Err(Error::invalid(
                        "reference['peaks']",
                        format!("{peaks} must be a whole number in [1, {MAX_PEAKS}]"),
                    ));
                }
                let g = RandomGait {
                    peaks: peaks as usize,
                    period: (
                        num("period_low", d.period.0)?,
                        num("period_high", d.period.1)?,
                    ),
                    width: (num("width_low", d.width.0)?, num("width_high", d.width.1)?),
                    amplitude: (
                        num("amplitude_low", d.amplitude.0)?,
                        num("amplitude_high", d.amplitude.1)?,
                    ),
                    base: num("base", d.base)?,
                };
                g.validate()?;
                Self::RandomGait(g)
            }
            "mixture" => {
                keys(&["of"])?;
                let label = "reference['of']";
                let specs = match entry(options, "of") {
                    Some(Value::List(items)) if !items.is_empty() => items
                        .iter()
                        .enumerate()
                        .map(|(i, v)| Self::from_value(&format!("{label}[{i}]"), v))
                        .collect::<Result<Vec<_>>>()?,
                    Some(Value::List(_)) => {
                        return Err(Error::invalid(label, "needs at least one profile"))
                    }
                    Some(other) => {
                        return Err(wrong_type(label, "a list of profiles", other));
                    }
                    None => {
                        return Err(Error::invalid(
                            "reference 'mixture'",
                            "needs `of`: a list of profiles (names or dicts)",
                        ))
                    }
                };
                Self::Mixture(specs)
            }
            "constant" => {
                keys(&["value"])?;
                let value = num("value", 5.0)?;
                check_range("reference['value']", value, -1e4, 1e4)?;
                super::check_pulls("reference['value']", "the force", value)?;
                Self::Fixed(Reference::Constant(value))
            }
            "table" => {
                keys(&["times", "values", "smoothing"])?;
                let column = |k: &str| {
                    entry(options, k)
                        .ok_or_else(|| Error::invalid("reference 'table'", format!("needs `{k}`")))?
                        .numbers(&format!("reference['{k}']"))
                };
                let (times, values) = (column("times")?, column("values")?);
                Self::Fixed(Reference::table(&times, &values, num("smoothing", 0.01)?)?)
            }
            other => {
                return Err(Error::Unknown {
                    kind: "reference",
                    name: other.to_string(),
                    allowed: REFERENCE_NAMES.join(", "),
                })
            }
        };
        Ok(spec)
    }
}

/// Gait peaks from a list of `(center, width, amplitude)`, amplitudes times `scale`.
fn peaks(value: &Value, scale: f64) -> Result<Vec<Peak>> {
    let rows = match value {
        Value::List(rows) => rows,
        other => {
            return Err(wrong_type(
                "reference['peaks']",
                "a list of (center, width, amplitude)",
                other,
            ))
        }
    };
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            let label = format!("reference['peaks'][{i}]");
            let r = row.numbers(&label)?;
            if r.len() != 3 {
                return Err(Error::invalid(
                    label,
                    format!(
                        "must be (center, width, amplitude), got {} numbers",
                        r.len()
                    ),
                ));
            }
            Ok(Peak {
                center: r[0],
                width: r[1],
                amplitude: r[2] * scale,
            })
        })
        .collect()
}

/// `reference`: a profile's name, or a dict with `name` and that profile's options.
impl OptionValue for ReferenceSpec {
    const KIND: &'static str = "str | dict";

    fn from_value(name: &str, value: &Value) -> Result<Self> {
        match value {
            Value::None => Ok(Self::Fixed(Reference::knee())),
            Value::Str(s) => Self::from_options(s, &[]),
            Value::Map(m) => {
                let profile = entry(m, "name")
                    .ok_or_else(|| Error::invalid(name, "a reference dict needs a `name`"))?
                    .string(&format!("{name}['name']"))?;
                let options: Vec<(String, Value)> =
                    m.iter().filter(|(k, _)| k != "name").cloned().collect();
                Self::from_options(profile, &options)
            }
            other => Err(wrong_type(name, "a profile name or a dict", other)),
        }
    }

    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        self.validate()
    }

    fn to_value(&self) -> Value {
        let presets = [
            ("knee", Reference::knee()),
            ("hip", Reference::hip()),
            ("ankle", Reference::ankle()),
            ("sweep", Reference::sweep()),
            ("step", Reference::step()),
        ];
        match self {
            Self::Fixed(r) => presets
                .iter()
                .find(|(_, p)| p == r)
                .map_or(Value::Map(Vec::new()), |(n, _)| Value::Str((*n).into())),
            Self::Multisine { .. } => Value::Str("multisine".into()),
            Self::RandomGait(g) if *g == RandomGait::default() => Value::Str("random_gait".into()),
            Self::RandomGait(_) | Self::Mixture(_) => Value::Map(Vec::new()),
        }
    }
}

#[cfg(test)]
mod tests;
