//! Conversion of Python values (dicts, strings, sequences) into core types, with errors that
//! name the offending key.

use exo_core::env::{EnvConfig, Pretension, ReferenceSpec, Residual};
use exo_core::params::{param_index, PlantParams};
use exo_core::randomize::{Distribution, Randomization, Range};
use exo_core::reference::{Peak, Reference, GAIT_PERIOD};
use exo_core::Error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString};

/// Maps a core error to the Python exception for it.
pub fn to_py(err: Error) -> PyErr {
    match err {
        Error::State(msg) => pyo3::exceptions::PyRuntimeError::new_err(msg),
        other => PyValueError::new_err(other.to_string()),
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// A float from a Python number (bools are rejected: `True` is not a stiffness).
pub fn number(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if obj.is_instance_of::<PyBool>() {
        return Err(PyValueError::new_err(format!(
            "{name} must be a number, got bool"
        )));
    }
    obj.extract::<f64>().map_err(|_| {
        PyValueError::new_err(format!("{name} must be a number, got {}", type_name(obj)))
    })
}

fn numbers(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    if obj.is_instance_of::<PyString>() {
        return Err(PyValueError::new_err(format!(
            "{name} must be a sequence of numbers, got str"
        )));
    }
    let mut out = Vec::new();
    for (i, item) in obj
        .try_iter()
        .map_err(|_| {
            PyValueError::new_err(format!(
                "{name} must be a sequence of numbers, got {}",
                type_name(obj)
            ))
        })?
        .enumerate()
    {
        out.push(number(&item?, &format!("{name}[{i}]"))?);
    }
    Ok(out)
}

fn dict<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    obj.cast::<PyDict>().cloned().map_err(|_| {
        PyValueError::new_err(format!("{name} must be a dict, got {}", type_name(obj)))
    })
}

fn key(k: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
    k.extract::<String>().map_err(|_| {
        PyValueError::new_err(format!("{name} keys must be strings, got {}", type_name(k)))
    })
}

/// `(index, value)` pairs from a dict of parameter names to numbers.
pub fn param_overrides(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<(usize, f64)>> {
    let d = dict(obj, name)?;
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let k = key(&k, name)?;
        let index = param_index(&k).map_err(to_py)?;
        out.push((index, number(&v, &format!("{name}['{k}']"))?));
    }
    Ok(out)
}

/// Base parameters: the defaults with the dict's entries applied, then validated.
pub fn params(obj: Option<&Bound<'_, PyAny>>) -> PyResult<PlantParams> {
    let mut p = PlantParams::default();
    if let Some(obj) = obj.filter(|o| !o.is_none()) {
        for (index, value) in param_overrides(obj, "params")? {
            p.set_index(index, value).map_err(to_py)?;
        }
    }
    p.validate().map_err(to_py)?;
    Ok(p)
}

/// `randomize`: `False`/`None` (none), `True` (the training ranges), or a dict mapping names to
/// `(low, high)`, `(low, high, "uniform" | "log_uniform")` or `{"low", "high", "dist"}`.
pub fn randomization(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Randomization> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Randomization::none());
    };
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(if b.is_true() {
            Randomization::training()
        } else {
            Randomization::none()
        });
    }
    let d = dict(obj, "randomize")?;
    let mut ranges = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let k = key(&k, "randomize")?;
        let label = format!("randomize['{k}']");
        let (low, high, dist) = if let Ok(spec) = v.cast::<PyDict>() {
            let mut low = None;
            let mut high = None;
            let mut dist = Distribution::Uniform;
            for (field, value) in spec.iter() {
                let field = key(&field, &label)?;
                match field.as_str() {
                    "low" => low = Some(number(&value, &format!("{label}['low']"))?),
                    "high" => high = Some(number(&value, &format!("{label}['high']"))?),
                    "dist" => {
                        dist = Distribution::parse(&value.extract::<String>().map_err(|_| {
                            PyValueError::new_err(format!("{label}['dist'] must be a string"))
                        })?)
                        .map_err(to_py)?
                    }
                    other => {
                        return Err(PyValueError::new_err(format!(
                            "unknown key `{other}` in {label}; allowed: low, high, dist"
                        )))
                    }
                }
            }
            let missing = |what: &str| PyValueError::new_err(format!("{label} needs `{what}`"));
            (
                low.ok_or_else(|| missing("low"))?,
                high.ok_or_else(|| missing("high"))?,
                dist,
            )
        } else {
            let items: Vec<Bound<'_, PyAny>> = v
                .try_iter()
                .and_then(|it| it.collect::<PyResult<Vec<_>>>())
                .map_err(|_| {
                    PyValueError::new_err(format!(
                        "{label} must be (low, high), (low, high, dist) or a dict, got {}",
                        type_name(&v)
                    ))
                })?;
            if !(2..=3).contains(&items.len()) || v.is_instance_of::<PyString>() {
                return Err(PyValueError::new_err(format!(
                    "{label} must be (low, high) or (low, high, dist), got {} items",
                    items.len()
                )));
            }
            let dist = match items.get(2) {
                Some(d) => Distribution::parse(&d.extract::<String>().map_err(|_| {
                    PyValueError::new_err(format!("{label}[2] (the distribution) must be a string"))
                })?)
                .map_err(to_py)?,
                None => Distribution::Uniform,
            };
            (
                number(&items[0], &format!("{label}[0]"))?,
                number(&items[1], &format!("{label}[1]"))?,
                dist,
            )
        };
        ranges.push(Range::new(&k, low, high, dist).map_err(to_py)?);
    }
    Randomization::new(ranges).map_err(to_py)
}

const REFERENCE_NAMES: &str = "knee, hip, ankle, gait, sweep, step, multisine, constant, table";

fn unknown_key(reference: &str, key: &str, allowed: &str) -> PyErr {
    PyValueError::new_err(format!(
        "unknown key `{key}` for reference '{reference}'; allowed: {allowed}"
    ))
}

/// `reference`: a name, or a dict with `name` and that profile's keys.
pub fn reference(obj: Option<&Bound<'_, PyAny>>) -> PyResult<ReferenceSpec> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(ReferenceSpec::Fixed(Reference::knee()));
    };
    let (name, options) = if let Ok(s) = obj.extract::<String>() {
        (s, None)
    } else {
        let d = dict(obj, "reference")?;
        let name = d
            .get_item("name")?
            .ok_or_else(|| PyValueError::new_err("reference dict needs a `name`"))?
            .extract::<String>()
            .map_err(|_| PyValueError::new_err("reference['name'] must be a string"))?;
        (name, Some(d))
    };
    let mut entries: Vec<(String, Bound<'_, PyAny>)> = Vec::new();
    if let Some(d) = &options {
        for (k, v) in d.iter() {
            let k = key(&k, "reference")?;
            if k != "name" {
                entries.push((k, v));
            }
        }
    }
    let get = |k: &str| entries.iter().find(|(n, _)| n == k).map(|(_, v)| v);
    let num = |k: &str, default: f64| -> PyResult<f64> {
        match get(k) {
            Some(v) => number(v, &format!("reference['{k}']")),
            None => Ok(default),
        }
    };
    let check_keys = |allowed: &[&str]| -> PyResult<()> {
        for (k, _) in &entries {
            if !allowed.contains(&k.as_str()) {
                return Err(unknown_key(&name, k, &allowed.join(", ")));
            }
        }
        Ok(())
    };
    let spec = match name.as_str() {
        "knee" | "hip" | "ankle" | "gait" => {
            if name == "gait" && get("peaks").is_none() {
                return Err(PyValueError::new_err(
                    "reference 'gait' needs `peaks`: a list of (center, width, amplitude)",
                ));
            }
            check_keys(&["period", "base", "scale", "peaks"])?;
            let Reference::Gait(template) = (match name.as_str() {
                "knee" => Reference::knee(),
                "hip" => Reference::hip(),
                _ => Reference::ankle(),
            }) else {
                unreachable!("gait presets are gait profiles")
            };
            let period = num("period", template.period)?;
            let scale = num("scale", 1.0)?;
            let peaks = match get("peaks") {
                Some(v) => {
                    let rows: Vec<Bound<'_, PyAny>> = v
                        .try_iter()
                        .and_then(|it| it.collect::<PyResult<Vec<_>>>())
                        .map_err(|_| {
                            PyValueError::new_err(
                                "reference['peaks'] must be a list of (center, width, amplitude)",
                            )
                        })?;
                    rows.iter()
                        .enumerate()
                        .map(|(i, row)| {
                            let r = numbers(row, &format!("reference['peaks'][{i}]"))?;
                            if r.len() != 3 {
                                return Err(PyValueError::new_err(format!(
                                    "reference['peaks'][{i}] must be (center, width, amplitude), got {} numbers",
                                    r.len()
                                )));
                            }
                            Ok(Peak { center: r[0], width: r[1], amplitude: r[2] * scale })
                        })
                        .collect::<PyResult<Vec<_>>>()?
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
            ReferenceSpec::Fixed(
                Reference::gait(period, num("base", template.base)?, peaks).map_err(to_py)?,
            )
        }
        "sweep" => {
            check_keys(&["f0", "f1", "duration", "amplitude", "offset"])?;
            let Reference::Sweep(d) = Reference::sweep() else {
                unreachable!("the sweep preset is a sweep")
            };
            ReferenceSpec::Fixed(
                Reference::sweep_with(
                    num("f0", d.f0)?,
                    num("f1", d.f1)?,
                    num("duration", d.duration)?,
                    num("amplitude", d.amplitude)?,
                    num("offset", d.offset)?,
                )
                .map_err(to_py)?,
            )
        }
        "step" => {
            check_keys(&["time", "base", "height", "rise_time"])?;
            let Reference::Step(d) = Reference::step() else {
                unreachable!("the step preset is a step")
            };
            ReferenceSpec::Fixed(
                Reference::step_with(
                    num("time", d.time)?,
                    num("base", d.base)?,
                    num("height", d.height)?,
                    num("rise_time", d.rise_time)?,
                )
                .map_err(to_py)?,
            )
        }
        "multisine" => {
            check_keys(&["components", "f_low", "f_high", "amplitude", "offset"])?;
            let components = num("components", 6.0)?;
            if components.fract() != 0.0 || !(1.0..=64.0).contains(&components) {
                return Err(PyValueError::new_err(format!(
                    "reference['components'] = {components} must be a whole number in [1, 64]"
                )));
            }
            let spec = ReferenceSpec::Multisine {
                components: components as usize,
                f_low: num("f_low", 0.5)?,
                f_high: num("f_high", 5.0)?,
                amplitude: num("amplitude", 30.0)?,
                offset: num("offset", 40.0)?,
            };
            // Validate once now rather than at the first reset.
            spec.validate().map_err(to_py)?;
            spec
        }
        "constant" => {
            check_keys(&["value"])?;
            let value = num("value", 5.0)?;
            exo_core::error::check_range("reference['value']", value, -1e4, 1e4).map_err(to_py)?;
            ReferenceSpec::Fixed(Reference::Constant(value))
        }
        "table" => {
            check_keys(&["times", "values", "smoothing"])?;
            let times = get("times")
                .ok_or_else(|| PyValueError::new_err("reference 'table' needs `times`"))?;
            let values = get("values")
                .ok_or_else(|| PyValueError::new_err("reference 'table' needs `values`"))?;
            let times = numbers(times, "reference['times']")?;
            let values = numbers(values, "reference['values']")?;
            let smoothing = num("smoothing", 0.01)?;
            ReferenceSpec::Fixed(Reference::table(&times, &values, smoothing).map_err(to_py)?)
        }
        other => {
            return Err(to_py(Error::Unknown {
                kind: "reference",
                name: other.to_string(),
                allowed: REFERENCE_NAMES.to_string(),
            }))
        }
    };
    Ok(spec)
}

/// `pretension`: `True` or `None` (the rig's 5 N at 0.2 r/min), `False` (none), or a dict
/// with `force` (N), `speed_rpm` and `timeout` (s).
pub fn pretension(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Pretension>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Some(Pretension::default()));
    };
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(b.is_true().then(Pretension::default));
    }
    let d = dict(obj, "pretension")?;
    let mut p = Pretension::default();
    for (k, v) in d.iter() {
        let k = key(&k, "pretension")?;
        let label = format!("pretension['{k}']");
        match k.as_str() {
            "force" => p.force = number(&v, &label)?,
            "speed_rpm" => p.speed = number(&v, &label)? * std::f64::consts::TAU / 60.0,
            "timeout" => p.timeout = number(&v, &label)?,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown key `{other}` in pretension; allowed: force, speed_rpm, timeout"
                )))
            }
        }
    }
    Ok(Some(p))
}

/// `residual`: `None` (the plain environment) or a dict with `base` (a preset name),
/// `settings` (a dict of the preset's settings), `scale` (α), `observe_base`, `clip`.
pub fn residual(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Residual>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    let d = dict(obj, "residual")?;
    let mut r = Residual::default();
    for (k, v) in d.iter() {
        let k = key(&k, "residual")?;
        match k.as_str() {
            "base" => {
                r.base = v
                    .extract::<String>()
                    .map_err(|_| PyValueError::new_err("base must be a preset name (str)"))?
            }
            "settings" => {
                let s = dict(&v, "base_settings")?;
                r.settings = settings_list(Some(&s))?;
            }
            "scale" => r.scale = number(&v, "residual_scale")?,
            "observe_base" => r.observe_base = flag(&v, "observe_base")?,
            "clip" => r.clip = flag(&v, "clip_command")?,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown key `{other}` in residual; allowed: base, settings, scale, observe_base, clip"
                )))
            }
        }
    }
    Ok(Some(r))
}

fn flag(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    obj.cast::<PyBool>().map(|b| b.is_true()).map_err(|_| {
        PyValueError::new_err(format!("{name} must be a bool, got {}", type_name(obj)))
    })
}

/// Keyword arguments of the environment, as received from Python.
pub struct EnvKwargs<'a, 'py> {
    pub params: Option<&'a Bound<'py, PyAny>>,
    pub randomize: Option<&'a Bound<'py, PyAny>>,
    pub reference: Option<&'a Bound<'py, PyAny>>,
    pub control_dt: f64,
    pub physics_substeps: i64,
    pub episode_seconds: Option<f64>,
    pub action_repeat: i64,
    pub force_scale: f64,
    pub error_weight: f64,
    pub rate_weight: f64,
    pub safety_force: f64,
    pub termination_penalty: f64,
    pub preview: Option<&'a Bound<'py, PyAny>>,
    pub observe_travel: bool,
    pub pretension: Option<&'a Bound<'py, PyAny>>,
    pub residual: Option<&'a Bound<'py, PyAny>>,
}

fn whole(name: &str, value: i64, min: i64, max: i64) -> PyResult<u32> {
    if value < min || value > max {
        return Err(to_py(Error::OutOfRange {
            name: name.into(),
            value: value as f64,
            min: min as f64,
            max: max as f64,
        }));
    }
    Ok(value as u32)
}

impl EnvKwargs<'_, '_> {
    /// The validated configuration.
    pub fn build(&self) -> PyResult<EnvConfig> {
        let preview = match self.preview.filter(|o| !o.is_none()) {
            Some(p) => numbers(p, "preview")?,
            None => EnvConfig::default().preview,
        };
        let config = EnvConfig {
            control_dt: self.control_dt,
            physics_substeps: whole("physics_substeps", self.physics_substeps, 1, 1000)?,
            episode_seconds: self.episode_seconds,
            action_repeat: whole("action_repeat", self.action_repeat, 1, 1000)?,
            force_scale: self.force_scale,
            error_weight: self.error_weight,
            rate_weight: self.rate_weight,
            safety_force: self.safety_force,
            termination_penalty: self.termination_penalty,
            preview,
            observe_travel: self.observe_travel,
            pretension: pretension(self.pretension)?,
            reference: reference(self.reference)?,
            params: params(self.params)?,
            randomization: randomization(self.randomize)?,
            residual: residual(self.residual)?,
        };
        config.validate().map_err(to_py)?;
        Ok(config)
    }
}

/// `(name, value)` pairs from a dict of controller settings.
pub fn settings_list(obj: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, f64)>> {
    let mut out = Vec::new();
    if let Some(d) = obj {
        for (k, v) in d.iter() {
            let k = key(&k, "settings")?;
            let value = number(&v, &k)?;
            out.push((k, value));
        }
    }
    Ok(out)
}
