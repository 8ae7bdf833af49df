//! The online estimates an observation can carry (`observe_stiffness`, `observe_friction`),
//! fed with what the rig measures each control period, started from the nominal rig's values.

use super::config::ValidConfig;
use crate::control::estimator::{EstimatorSettings, StiffnessEstimator};
use crate::control::hysteresis::{HysteresisEstimator, HysteresisSettings};
use crate::control::{Measurement, NominalModel};
use crate::error::Result;

/// The estimators of one environment.
#[derive(Debug, Clone)]
pub(super) struct OnlineEstimates {
    stiffness: Option<StiffnessEstimator>,
    hysteresis: Option<HysteresisEstimator>,
}

impl OnlineEstimates {
    /// The estimators `config` observes, or `None` if it observes none.
    pub(super) fn new(config: &ValidConfig) -> Result<Option<Box<Self>>> {
        if !(config.observe_stiffness || config.observe_friction) {
            return Ok(None);
        }
        let nominal = NominalModel::paper();
        let dt = config.control_dt;
        let stiffness = if config.observe_stiffness {
            let settings = EstimatorSettings {
                nominal: nominal.stiffness,
                start_loading: config.pretension.is_some(),
                ..EstimatorSettings::default()
            };
            Some(StiffnessEstimator::new(
                settings,
                nominal.sheave_radius,
                dt,
            )?)
        } else {
            None
        };
        let hysteresis = if config.observe_friction {
            // Its defaults are the nominal rig's cable and friction (`params::NOMINAL`).
            Some(HysteresisEstimator::new(
                HysteresisSettings::default(),
                nominal.sheave_radius,
                dt,
            )?)
        } else {
            None
        };
        Ok(Some(Box::new(Self {
            stiffness,
            hysteresis,
        })))
    }

    pub(super) fn reset(&mut self) {
        if let Some(e) = self.stiffness.as_mut() {
            e.reset();
        }
        if let Some(e) = self.hysteresis.as_mut() {
            e.reset();
        }
    }

    pub(super) fn update(&mut self, m: &Measurement) {
        if let Some(e) = self.stiffness.as_mut() {
            e.update(m);
        }
        if let Some(e) = self.hysteresis.as_mut() {
            e.update(m);
        }
    }

    /// The stiffness estimate and its standard deviation (N/m).
    pub(super) fn stiffness(&self) -> (f64, f64) {
        self.stiffness
            .as_ref()
            .map_or((0.0, 0.0), |e| (e.stiffness(), e.std()))
    }

    /// The dead band per newton (m/N) and the `μΘ` it gives.
    pub(super) fn hysteresis(&self) -> (f64, f64) {
        self.hysteresis
            .as_ref()
            .map_or((0.0, 0.0), |e| (e.width(), e.mu_theta()))
    }
}
