//! Reading an export of `agents.export` (`manifest.json` and `actor.safetensors`) in Rust:
//! the actor's layers and normaliser, and the environment configuration it was trained in.

use std::path::Path;

use exo_core::env::{EnvConfig, ValidConfig};
use exo_core::learned::{Activation, Layer, Mlp, Normalizer, Squash};
use exo_core::options::Value;
use safetensors::{Dtype, SafeTensors};
use serde_json::Value as Json;

/// The export format this crate reads (that of `exo_env.learned.FORMAT`).
pub const EXO_EXPORT_FORMAT: i64 = 1;

/// The residual environment's id.
const RESIDUAL_ID: &str = "exo_env/BowdenForceResidual-v0";
/// The environment ids an export may name.
const ENV_IDS: [&str; 2] = ["exo_env/BowdenForce-v0", RESIDUAL_ID];
/// Keywords the controller does not take: the reward's, and the training conditions'.
const DROPPED: [&str; 5] = [
    "residual_harm",
    "residual_weight",
    "randomize",
    "params",
    "episode_seconds",
];

/// An export, read and checked.
pub struct Export {
    pub mlp: Mlp,
    /// The manifest's environment keywords.
    pub keywords: Vec<(String, Value)>,
    pub residual: bool,
    pub observation_names: Vec<String>,
}

fn field<'a>(json: &'a Json, key: &str) -> Result<&'a Json, String> {
    json.get(key)
        .ok_or_else(|| format!("manifest.json has no field {key:?}"))
}

fn value(json: &Json) -> Value {
    match json {
        Json::Null => Value::None,
        Json::Bool(b) => Value::Bool(*b),
        Json::Number(n) => match n.as_i64() {
            Some(i) => Value::Int(i),
            None => Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        },
        Json::String(s) => Value::Str(s.clone()),
        Json::Array(a) => Value::List(a.iter().map(value).collect()),
        Json::Object(m) => Value::Map(m.iter().map(|(k, v)| (k.clone(), value(v))).collect()),
    }
}

fn floats(json: &Json, name: &str) -> Result<Vec<f64>, String> {
    json.as_array()
        .and_then(|a| a.iter().map(Json::as_f64).collect::<Option<Vec<f64>>>())
        .ok_or_else(|| format!("manifest.json field {name} must be a list of numbers"))
}

fn tensor(tensors: &SafeTensors<'_>, name: &str, shape: &[usize]) -> Result<Vec<f32>, String> {
    let t = tensors
        .tensor(name)
        .map_err(|_| format!("actor.safetensors has no tensor {name:?}"))?;
    if t.dtype() != Dtype::F32 || t.shape() != shape {
        return Err(format!(
            "actor.safetensors tensor {name:?} is {:?} {:?}, the manifest says F32 {shape:?}",
            t.dtype(),
            t.shape()
        ));
    }
    Ok(t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

impl Export {
    /// Reads the export in `dir`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let manifest_path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&manifest_path)
            .map_err(|e| format!("{}: {e}", manifest_path.display()))?;
        let manifest: Json = serde_json::from_str(&text)
            .map_err(|e| format!("{} is not valid JSON: {e}", manifest_path.display()))?;
        let format = field(&manifest, "format")?.as_i64();
        if format != Some(EXO_EXPORT_FORMAT) {
            return Err(format!(
                "manifest.json is format {format:?}; this version reads format {EXO_EXPORT_FORMAT}"
            ));
        }
        let env_id = field(&manifest, "env_id")?.as_str().unwrap_or_default();
        if !ENV_IDS.contains(&env_id) {
            return Err(format!(
                "manifest.json field env_id is {env_id:?}; allowed: {}",
                ENV_IDS.join(", ")
            ));
        }
        let weights_path = dir.join("actor.safetensors");
        let bytes =
            std::fs::read(&weights_path).map_err(|e| format!("{}: {e}", weights_path.display()))?;
        let tensors = SafeTensors::deserialize(&bytes)
            .map_err(|e| format!("{} is not a safetensors file: {e}", weights_path.display()))?;
        let layers_json = field(&manifest, "layers")?
            .as_array()
            .ok_or("manifest.json field layers must be a list")?;
        let mut layers = Vec::with_capacity(layers_json.len());
        for (i, l) in layers_json.iter().enumerate() {
            let size = |key: &str| {
                l.get(key)
                    .and_then(Json::as_u64)
                    .map(|n| n as usize)
                    .ok_or_else(|| format!("manifest.json field layers[{i}].{key} must be a count"))
            };
            let (inputs, outputs) = (size("inputs")?, size("outputs")?);
            let activation = l.get("activation").and_then(Json::as_str).unwrap_or("?");
            let activation = Activation::parse(activation)
                .map_err(|e| format!("manifest.json field layers[{i}].activation: {e}"))?;
            let weight = tensor(&tensors, &format!("layers.{i}.weight"), &[outputs, inputs])?;
            let bias = tensor(&tensors, &format!("layers.{i}.bias"), &[outputs])?;
            layers.push(Layer::new(weight, inputs, bias, activation).map_err(|e| e.to_string())?);
        }
        let normalizer = match manifest.get("normalizer") {
            None | Some(Json::Null) => None,
            Some(n) => Some(
                Normalizer::new(
                    floats(field(n, "mean")?, "normalizer.mean")?,
                    floats(field(n, "var")?, "normalizer.var")?,
                    field(n, "epsilon")?.as_f64().unwrap_or(-1.0),
                    field(n, "clip_obs")?.as_f64().unwrap_or(-1.0),
                )
                .map_err(|e| format!("manifest.json field normalizer: {e}"))?,
            ),
        };
        let squash = Squash::parse(field(&manifest, "squash")?.as_str().unwrap_or("?"))
            .map_err(|e| format!("manifest.json field squash: {e}"))?;
        let mut mlp = Mlp::new(layers, normalizer, squash).map_err(|e| e.to_string())?;
        match manifest.get("mean_clip") {
            None | Some(Json::Null) => {}
            Some(c) => {
                mlp = mlp
                    .with_mean_clip(c.as_f64().unwrap_or(f64::NAN))
                    .map_err(|e| format!("manifest.json field mean_clip: {e}"))?;
            }
        }
        let keywords = field(&manifest, "env_kwargs")?
            .as_object()
            .ok_or("manifest.json field env_kwargs must be an object")?
            .iter()
            .map(|(k, v)| (k.clone(), value(v)))
            .collect();
        let observation_names = field(&manifest, "observation_names")?
            .as_array()
            .and_then(|a| a.iter().map(|v| v.as_str().map(String::from)).collect())
            .ok_or("manifest.json field observation_names must be a list of names")?;
        Ok(Self {
            mlp,
            keywords,
            residual: env_id == RESIDUAL_ID,
            observation_names,
        })
    }

    /// The environment configuration the controller runs in (tracking `reference`, a profile
    /// name, or the export's own), checked against the manifest's observation.
    pub fn controller_config(&self, reference: Option<&str>) -> Result<ValidConfig, String> {
        let config = self.config(reference, self.residual)?;
        let names = config.layout().names();
        if names != self.observation_names {
            return Err(format!(
                "manifest.json field observation_names is {:?}, the environment of its keywords \
                 observes {names:?}",
                self.observation_names
            ));
        }
        Ok(config)
    }

    /// The simulated rig of the training environment (its keywords less the controller's:
    /// randomised as in training), tracking `reference`.
    pub fn plant_config(&self, reference: Option<&str>) -> Result<ValidConfig, String> {
        let mut keywords: Vec<(String, Value)> = self
            .keywords
            .iter()
            .filter(|(k, _)| {
                !exo_core::env::config::Residual::NAMES.contains(&k.as_str())
                    && !k.starts_with("observe_")
                    && k != "preview"
                    && k != "payout_limit"
            })
            .cloned()
            .collect();
        with_reference(&mut keywords, reference);
        EnvConfig::from_keywords(&keywords, false).map_err(|e| e.to_string())
    }

    fn config(&self, reference: Option<&str>, residual: bool) -> Result<ValidConfig, String> {
        let mut keywords: Vec<(String, Value)> = self
            .keywords
            .iter()
            .filter(|(k, _)| !DROPPED.contains(&k.as_str()))
            .cloned()
            .collect();
        with_reference(&mut keywords, reference);
        EnvConfig::from_keywords(&keywords, residual).map_err(|e| e.to_string())
    }
}

fn with_reference(keywords: &mut Vec<(String, Value)>, reference: Option<&str>) {
    if let Some(r) = reference {
        keywords.retain(|(k, _)| k != "reference");
        keywords.push(("reference".into(), Value::Str(r.into())));
    }
}
