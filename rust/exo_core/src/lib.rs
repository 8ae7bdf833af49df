//! # exo_core
//!
//! Simulation core of exo-env: a wearable knee exoskeleton's servo pulling a Bowden cable against
//! a spring, with sheath friction and hysteresis, sensors and reference force profiles, as
//! specified in the project's `model.md`. Pure Rust; the Python bindings live in `exo_py`.
//!
//! ```
//! use exo_core::env::{EnvConfig, ForceEnv};
//!
//! let config = EnvConfig::default();
//! let mut obs = vec![0.0f32; config.observation_dim()];
//! let mut env = ForceEnv::new(config).unwrap();
//! env.reset(Some(42), &[], &mut obs).unwrap();
//! let out = env.step(0.1, &mut obs).unwrap();
//! assert!(out.reward.is_finite());
//! assert!(env.info().force >= 0.0);
//! ```

pub mod batch;
pub mod cable;
pub mod control;
pub mod delay;
pub mod env;
pub mod error;
pub mod identify;
pub mod interrupt;
pub mod learned;
pub mod observation;
pub mod options;
pub mod params;
pub mod plant;
pub mod randomize;
pub mod reference;
pub mod rollout;
mod scheduler;
pub mod sensors;
pub mod servo;
#[cfg(any(test, feature = "testing"))]
pub mod stress;

/// `value` limited to `[min, max]` (for `min ≤ max`): what `f64::clamp` computes, without its
/// check of the bounds, which stops a loop over lanes from vectorising.
#[inline(always)]
pub(crate) fn clamp(value: f64, min: f64, max: f64) -> f64 {
    let v = if value < min { min } else { value };
    if v > max {
        max
    } else {
        v
    }
}

pub use env::{EnvConfig, ForceEnv, StepInfo, StepOutcome, ValidConfig};
pub use error::{Error, Result};
pub use params::{PlantParams, PARAM_SPECS};
pub use randomize::{Distribution, Randomization, Range};
pub use reference::Reference;
