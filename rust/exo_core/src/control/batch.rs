//! One controller of a preset per environment of a batch, reading the batch's observations with
//! the environment's layout: what a classical policy is to a batched environment.

use super::{preset, BatchPolicy, Controller, ObservationLayout};
use crate::error::{Error, Result};
use crate::params::PlantParams;

/// Most controllers in one batch (and environments: `batch::MAX_ENVS`).
pub const MAX_CONTROLLERS: usize = 10_000_000;

/// `n` controllers of one preset and settings.
pub struct ControllerBatch {
    preset: String,
    settings: Vec<(String, f64)>,
    dt: f64,
    layout: ObservationLayout,
    items: Vec<Box<dyn Controller>>,
}

impl ControllerBatch {
    /// `n` controllers of `preset` at sample time `dt` with `settings` overriding its defaults,
    /// reading observations of `layout`.
    pub fn new(
        preset: &str,
        dt: f64,
        settings: Vec<(String, f64)>,
        layout: ObservationLayout,
        n: usize,
    ) -> Result<Self> {
        let mut c = Self {
            preset: preset.to_string(),
            settings,
            dt,
            layout,
            items: Vec::new(),
        };
        c.resize(n)?;
        Ok(c)
    }

    /// Changes the number of controllers (new ones start reset).
    pub fn resize(&mut self, n: usize) -> Result<()> {
        if n == 0 || n > MAX_CONTROLLERS {
            return Err(Error::OutOfRange {
                name: "n".into(),
                value: n as f64,
                min: 1.0,
                max: MAX_CONTROLLERS as f64,
            });
        }
        while self.items.len() < n {
            self.items
                .push(preset::build(&self.preset, self.dt, &self.settings)?);
        }
        self.items.truncate(n);
        Ok(())
    }

    /// Number of controllers.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are none (never: a batch has at least one).
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The preset's name.
    pub fn preset(&self) -> &str {
        &self.preset
    }

    /// The overrides of the preset's settings.
    pub fn overrides(&self) -> &[(String, f64)] {
        &self.settings
    }

    /// The observation layout the controllers read.
    pub fn layout(&self) -> &ObservationLayout {
        &self.layout
    }

    /// Resets every controller.
    pub fn reset_all(&mut self) {
        self.items.iter_mut().for_each(|c| c.reset());
    }

    /// Resets the controllers where `mask` is true.
    pub fn reset_where(&mut self, mask: &[bool]) -> Result<()> {
        self.check("mask", mask.len(), self.items.len())?;
        for (c, &r) in self.items.iter_mut().zip(mask) {
            if r {
                c.reset();
            }
        }
        Ok(())
    }

    /// Tells controller `index` its episode's true plant (only the oracle presets use it).
    pub fn set_plant(&mut self, index: usize, params: &PlantParams) -> Result<()> {
        let n = self.items.len();
        let item = self.items.get_mut(index).ok_or_else(|| Error::OutOfRange {
            name: "index".into(),
            value: index as f64,
            min: 0.0,
            max: (n - 1) as f64,
        })?;
        item.set_plant(params)
    }

    /// Actions (fractions of the rated speed, rounded to `f32` as a policy hands them out) for
    /// observations `obs`, one row of the layout per controller.
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) -> Result<()> {
        self.each_action(obs, actions.len(), |i, a| actions[i] = a)
    }

    /// Calls `put(i, action)` for each controller's action on its row of `obs` (`outputs`: the
    /// length of the caller's action buffer, checked).
    fn each_action(
        &mut self,
        obs: &[f32],
        outputs: usize,
        mut put: impl FnMut(usize, f32),
    ) -> Result<()> {
        self.check("actions", outputs, self.items.len())?;
        let dim = self.layout.dim();
        self.check("observations", obs.len(), self.items.len() * dim)?;
        for (i, (c, o)) in self.items.iter_mut().zip(obs.chunks_exact(dim)).enumerate() {
            put(i, c.action(&self.layout.decode(o)) as f32);
        }
        Ok(())
    }

    fn check(&self, name: &str, len: usize, expected: usize) -> Result<()> {
        if len != expected {
            return Err(Error::invalid(
                name,
                format!(
                    "needs length {expected} for {} controllers, got {len}",
                    self.items.len()
                ),
            ));
        }
        Ok(())
    }
}

impl BatchPolicy for ControllerBatch {
    fn act(&mut self, obs: &[f32], starts: &[bool], actions: &mut [f64]) -> Result<()> {
        self.reset_where(starts)?;
        self.each_action(obs, actions.len(), |i, a| actions[i] = f64::from(a))
    }
}

impl std::fmt::Debug for ControllerBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerBatch")
            .field("preset", &self.preset)
            .field("n", &self.items.len())
            .finish()
    }
}
