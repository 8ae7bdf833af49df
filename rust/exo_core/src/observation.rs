//! The observation vector, declared once: each entry's name, the quantity it carries, its unit
//! and the scale it is divided by ([`ENTRIES`]). The environment writes observations with an
//! [`ObservationLayout`], the controllers read them back through the same layout
//! ([`ObservationLayout::decode`]), and front ends read the names and scales from it.
//!
//! Adding an entry is one row of [`ENTRIES`] (and, for a quantity the environment does not yet
//! measure, one field of [`Quantities`]).

use crate::error::{Error, Result};
use crate::reference::Reference;

pub use crate::params::RATED_SPEED;
/// Observation scale of forces (N).
pub const FORCE_SCALE: f64 = 100.0;
/// Observation scales of the reference's first three derivatives (N/s, N/s², N/s³), about the
/// largest values of the default knee profile.
pub const DERIVATIVE_SCALES: [f64; 3] = [2.0e3, 1.0e5, 5.0e6];
/// Scale of the observed cable travel (output-shaft radians since the end of pre-tension).
pub const TRAVEL_SCALE: f64 = 1.0;

/// Observation scale of stiffnesses (N/m), the nominal spring's.
pub const STIFFNESS_SCALE: f64 = 1.0e4;

/// Observation scale of the friction's dead band per newton (m/N).
pub const HYSTERESIS_SCALE: f64 = 1.0e-5;

/// The bound of an entry that is only known to be finite (the scaled quantities are O(1) in use).
pub const UNBOUNDED: f64 = 1.0e6;

/// Most preview horizons an observation can carry.
pub const MAX_PREVIEW: usize = 32;

/// Everything an observation entry can be computed from, in physical units, at the end of an
/// agent step.
#[derive(Debug, Clone, Copy)]
pub struct Quantities<'a> {
    /// Time since the episode started (s).
    pub time: f64,
    /// The episode's reference (for the preview entries).
    pub reference: &'a Reference,
    /// Reference and its first three derivatives now (N, N/s, N/s², N/s³).
    pub reference_now: [f64; 4],
    /// Force sensor reading (N).
    pub force_measured: f64,
    /// Encoder speed at the output shaft (rad/s).
    pub speed_measured: f64,
    /// Command applied in the last control period (rad/s).
    pub command: f64,
    /// Encoder output-shaft angle since the end of pre-tension (rad).
    pub travel: f64,
    /// sin and cos of the gait phase.
    pub phase: (f64, f64),
    /// The residual base controller's command for the coming period (rad/s).
    pub base_command: f64,
    /// The online loading-branch stiffness estimate (N/m) and its standard deviation.
    pub stiffness: (f64, f64),
    /// The online estimate of the friction's dead band per newton (m/N) and the `μΘ` it gives
    /// with the nominal cable stiffness.
    pub hysteresis: (f64, f64),
}

/// When an entry is part of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// Always.
    Always,
    /// Once per preview horizon (the name's `{ms}` is the horizon in milliseconds).
    PerPreview,
    /// With the `observe_travel` option.
    Travel,
    /// In residual environments with `observe_base`.
    Base,
    /// With the `observe_stiffness` option.
    Estimate,
    /// With the `observe_friction` option.
    Friction,
}

/// One row of the observation's declaration.
#[derive(Debug, Clone, Copy)]
pub struct EntrySpec {
    /// Name (for [`Presence::PerPreview`], a prefix completed by `{ms}ms`).
    pub name: &'static str,
    /// What the entry carries.
    pub doc: &'static str,
    /// Unit of the physical quantity.
    pub unit: &'static str,
    /// The physical value is divided by this.
    pub scale: f64,
    /// When the entry is present.
    pub presence: Presence,
    /// Bound of the scaled entry's magnitude (for an observation space): [`UNBOUNDED`] where
    /// the quantity is only known to be finite.
    pub bound: f64,
    /// The physical value (`horizon` is the preview horizon of a per-preview entry, else 0).
    pub value: fn(&Quantities<'_>, f64) -> f64,
}

/// Declares [`ENTRIES`] and the writer that walks them: each row once, used by both (the
/// writer gets every row as a constant, so its value function is inlined, not called).
macro_rules! entries {
    ($($entry:expr),* $(,)?) => {
        /// The observation's entries, in order.
        pub const ENTRIES: &[EntrySpec] = &[$($entry),*];

        /// Writes every present entry of `q` into `obs`, in [`ENTRIES`]'s order.
        #[inline(always)]
        fn write_entries(options: &LayoutOptions, q: &Quantities<'_>, obs: &mut [f32]) {
            let mut i = 0;
            $({
                const SPEC: EntrySpec = $entry;
                let mut put = |horizon: f64| {
                    obs[i] = ((SPEC.value)(q, horizon) / SPEC.scale) as f32;
                    i += 1;
                };
                match SPEC.presence {
                    Presence::PerPreview => options.preview.iter().for_each(|&h| put(h)),
                    other => if options.has(other) { put(0.0) },
                }
            })*
        }
    };
}

entries![
    EntrySpec {
        name: "force_measured",
        doc: "force sensor reading",
        unit: "N",
        scale: FORCE_SCALE,
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.force_measured,
    },
    EntrySpec {
        name: "force_ref",
        doc: "reference force",
        unit: "N",
        scale: FORCE_SCALE,
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.reference_now[0],
    },
    EntrySpec {
        name: "force_ref_d1",
        doc: "first time derivative of the reference",
        unit: "N/s",
        scale: DERIVATIVE_SCALES[0],
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.reference_now[1],
    },
    EntrySpec {
        name: "force_ref_d2",
        doc: "second time derivative of the reference",
        unit: "N/s^2",
        scale: DERIVATIVE_SCALES[1],
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.reference_now[2],
    },
    EntrySpec {
        name: "force_ref_d3",
        doc: "third time derivative of the reference",
        unit: "N/s^3",
        scale: DERIVATIVE_SCALES[2],
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.reference_now[3],
    },
    EntrySpec {
        name: "force_ref_preview_",
        doc: "reference one preview horizon ahead",
        unit: "N",
        scale: FORCE_SCALE,
        presence: Presence::PerPreview,
        bound: UNBOUNDED,
        value: |q, h| q.reference.value(q.time + h),
    },
    EntrySpec {
        name: "tracking_error",
        doc: "reference minus reading",
        unit: "N",
        scale: FORCE_SCALE,
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.reference_now[0] - q.force_measured,
    },
    EntrySpec {
        name: "speed_measured",
        doc: "encoder speed at the output shaft",
        unit: "rad/s",
        scale: RATED_SPEED,
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.speed_measured,
    },
    EntrySpec {
        name: "command",
        doc: "servo command applied in the last control period",
        unit: "rad/s",
        scale: RATED_SPEED,
        presence: Presence::Always,
        bound: UNBOUNDED,
        value: |q, _| q.command,
    },
    EntrySpec {
        name: "travel",
        doc: "encoder output-shaft angle since the end of pre-tension",
        unit: "rad",
        scale: TRAVEL_SCALE,
        presence: Presence::Travel,
        bound: UNBOUNDED,
        value: |q, _| q.travel,
    },
    EntrySpec {
        name: "phase_sin",
        doc: "sine of the gait phase 2πt/period",
        unit: "-",
        scale: 1.0,
        presence: Presence::Always,
        bound: 1.0,
        value: |q, _| q.phase.0,
    },
    EntrySpec {
        name: "phase_cos",
        doc: "cosine of the gait phase 2πt/period",
        unit: "-",
        scale: 1.0,
        presence: Presence::Always,
        bound: 1.0,
        value: |q, _| q.phase.1,
    },
    EntrySpec {
        name: "base_command",
        doc: "the residual base controller's command for the coming period",
        unit: "rad/s",
        scale: RATED_SPEED,
        presence: Presence::Base,
        bound: UNBOUNDED,
        value: |q, _| q.base_command,
    },
    EntrySpec {
        name: "stiffness_estimate",
        doc: "online estimate of the loading-branch stiffness (control::estimator)",
        unit: "N/m",
        scale: STIFFNESS_SCALE,
        presence: Presence::Estimate,
        bound: UNBOUNDED,
        value: |q, _| q.stiffness.0,
    },
    EntrySpec {
        name: "stiffness_std",
        doc: "standard deviation of the stiffness estimate, as its recursion tracks it",
        unit: "N/m",
        scale: STIFFNESS_SCALE,
        presence: Presence::Estimate,
        bound: UNBOUNDED,
        value: |q, _| q.stiffness.1,
    },
    EntrySpec {
        name: "hysteresis_width",
        doc: "online estimate of the friction's dead band per newton at a reversal (control::hysteresis)",
        unit: "m/N",
        scale: HYSTERESIS_SCALE,
        presence: Presence::Friction,
        bound: UNBOUNDED,
        value: |q, _| q.hysteresis.0,
    },
    EntrySpec {
        name: "mu_theta_estimate",
        doc: "the capstan exponent μΘ read from the dead band with the nominal cable stiffness",
        unit: "-",
        scale: 1.0,
        presence: Presence::Friction,
        bound: UNBOUNDED,
        value: |q, _| q.hysteresis.1,
    },
];

/// Which optional entries an observation has.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LayoutOptions {
    /// Preview horizons (s).
    pub preview: Vec<f64>,
    /// Whether the cable travel is observed.
    pub travel: bool,
    /// Whether the residual base command is observed.
    pub base: bool,
    /// Whether the stiffness estimate is observed.
    pub estimate: bool,
    /// Whether the friction estimate is observed.
    pub friction: bool,
}

impl LayoutOptions {
    /// Whether entries of `presence` are part of the observation (per-preview entries: whether
    /// there is a horizon).
    #[inline(always)]
    pub fn has(&self, presence: Presence) -> bool {
        match presence {
            Presence::Always => true,
            Presence::PerPreview => !self.preview.is_empty(),
            Presence::Travel => self.travel,
            Presence::Base => self.base,
            Presence::Estimate => self.estimate,
            Presence::Friction => self.friction,
        }
    }

    /// Switches the optional entries of `presence` on (not per-preview ones, which need their
    /// horizons).
    fn enable(&mut self, presence: Presence) {
        match presence {
            Presence::Always | Presence::PerPreview => {}
            Presence::Travel => self.travel = true,
            Presence::Base => self.base = true,
            Presence::Estimate => self.estimate = true,
            Presence::Friction => self.friction = true,
        }
    }

    /// Length of the observation (without building the layout).
    pub fn dim(&self) -> usize {
        ENTRIES
            .iter()
            .map(|s| match s.presence {
                Presence::PerPreview => self.preview.len(),
                other => usize::from(self.has(other)),
            })
            .sum()
    }
}

/// One entry of a concrete layout.
#[derive(Debug, Clone, Copy)]
struct Slot {
    spec: &'static EntrySpec,
    horizon: f64,
}

/// What a controller may read, in physical units, decoded from an observation vector.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Force reading (N).
    pub force: f64,
    /// Reference and its first three derivatives (N, N/s, N/s², N/s³).
    pub reference: [f64; 4],
    /// Encoder speed at the output shaft (rad/s).
    pub speed: f64,
    /// Command applied in the last control period (rad/s).
    pub command: f64,
}

/// Where each entry sits in the observation vector, for one set of [`LayoutOptions`].
#[derive(Debug, Clone)]
pub struct ObservationLayout {
    slots: Vec<Slot>,
    /// The options the layout was built with (the writer walks [`ENTRIES`] with them).
    options: LayoutOptions,
    /// Indices of what [`Measurement`] reads: force, reference and derivatives, speed, command.
    reads: [usize; 7],
}

impl PartialEq for ObservationLayout {
    fn eq(&self, other: &Self) -> bool {
        self.names() == other.names()
    }
}

fn preview_name(prefix: &str, horizon: f64) -> String {
    // Whole milliseconds as integers (`10ms`), others to the microsecond (`10.4ms`).
    let us = (horizon * 1.0e6).round() as i64;
    if us % 1000 == 0 {
        format!("{prefix}{}ms", us / 1000)
    } else {
        let ms = format!("{}.{:03}", us / 1000, us % 1000);
        format!("{prefix}{}ms", ms.trim_end_matches('0'))
    }
}

impl ObservationLayout {
    /// The layout of observations with `options`.
    pub fn new(options: &LayoutOptions) -> Self {
        let mut slots = Vec::new();
        for spec in ENTRIES {
            match spec.presence {
                Presence::Always => slots.push(Slot { spec, horizon: 0.0 }),
                Presence::PerPreview => slots.extend(
                    options
                        .preview
                        .iter()
                        .map(|&horizon| Slot { spec, horizon }),
                ),
                other if options.has(other) => slots.push(Slot { spec, horizon: 0.0 }),
                _ => {}
            }
        }
        let find = |name: &str| {
            slots
                .iter()
                .position(|s| s.spec.name == name)
                .expect("the entries a measurement reads are always present")
        };
        let reads = [
            find("force_measured"),
            find("force_ref"),
            find("force_ref_d1"),
            find("force_ref_d2"),
            find("force_ref_d3"),
            find("speed_measured"),
            find("command"),
        ];
        Self {
            slots,
            options: options.clone(),
            reads,
        }
    }

    /// The layout for `n_preview` preview horizons and no optional entries (positions only:
    /// the horizons are taken as 0).
    pub fn with_preview(n_preview: usize) -> Self {
        Self::new(&LayoutOptions {
            preview: vec![0.0; n_preview],
            ..LayoutOptions::default()
        })
    }

    /// The layout whose entries have these names (as an environment reports them).
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<Self> {
        let mut options = LayoutOptions::default();
        for name in names {
            let name = name.as_ref();
            let prefix = ENTRIES
                .iter()
                .find(|s| s.presence == Presence::PerPreview)
                .map_or("", |s| s.name);
            if let Some(ms) = name
                .strip_prefix(prefix)
                .and_then(|rest| rest.strip_suffix("ms"))
            {
                let ms: f64 = ms
                    .parse()
                    .ok()
                    .filter(|ms: &f64| ms.is_finite())
                    .ok_or_else(|| {
                        Error::invalid("observation_names", format!("bad preview entry `{name}`"))
                    })?;
                options.preview.push(ms / 1000.0);
            } else if let Some(spec) = ENTRIES.iter().find(|s| s.name == name) {
                options.enable(spec.presence);
            } else {
                return Err(Error::Unknown {
                    kind: "observation entry",
                    name: name.to_string(),
                    allowed: Self::entry_names(),
                });
            }
        }
        let layout = Self::new(&options);
        let given: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
        if layout.names() != given {
            return Err(Error::invalid(
                "observation_names",
                format!(
                    "entries must be, in this order, {}; got {}",
                    layout.names().join(", "),
                    given.join(", ")
                ),
            ));
        }
        Ok(layout)
    }

    fn entry_names() -> String {
        ENTRIES
            .iter()
            .map(|s| match s.presence {
                Presence::PerPreview => format!("{}<ms>ms", s.name),
                _ => s.name.to_string(),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Length of the observation.
    pub fn dim(&self) -> usize {
        self.slots.len()
    }

    /// Names of the entries, in order.
    pub fn names(&self) -> Vec<String> {
        self.slots
            .iter()
            .map(|s| match s.spec.presence {
                Presence::PerPreview => preview_name(s.spec.name, s.horizon),
                _ => s.spec.name.to_string(),
            })
            .collect()
    }

    /// The bound of each scaled entry's magnitude.
    pub fn bounds(&self) -> Vec<f64> {
        self.slots.iter().map(|s| s.spec.bound).collect()
    }

    /// The scale each entry's physical value is divided by.
    pub fn scales(&self) -> Vec<f64> {
        self.slots.iter().map(|s| s.spec.scale).collect()
    }

    /// The declaration of each entry, in order.
    pub fn specs(&self) -> impl Iterator<Item = &'static EntrySpec> + '_ {
        self.slots.iter().map(|s| s.spec)
    }

    /// Index of the entry `name`, if present.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names().iter().position(|n| n == name)
    }

    /// Writes the observation of `q` into `obs` (of length [`ObservationLayout::dim`]).
    #[inline]
    ///
    /// Every entry is clipped to its bound, so that the observation stays inside the
    /// observation space for every valid configuration: an entry without a physical bound is
    /// O(1) in use and only an extreme reference (a sweep of kilonewtons at a kilohertz) drives
    /// its scaled value past [`UNBOUNDED`].
    pub fn write(&self, q: &Quantities<'_>, obs: &mut [f32]) {
        let obs = &mut obs[..self.slots.len()];
        write_entries(&self.options, q, obs);
        for (v, slot) in obs.iter_mut().zip(&self.slots) {
            let bound = slot.spec.bound as f32;
            *v = v.clamp(-bound, bound);
        }
    }

    /// Writes entry `index` of physical value `value` (clipped to its bound).
    #[inline]
    pub fn set(&self, index: usize, value: f64, obs: &mut [f32]) {
        let bound = self.slots[index].spec.bound as f32;
        obs[index] = ((value / self.slots[index].spec.scale) as f32).clamp(-bound, bound);
    }

    /// Decodes what a controller reads from one observation.
    #[inline]
    pub fn decode(&self, obs: &[f32]) -> Measurement {
        let value = |k: usize| {
            let i = self.reads[k];
            obs[i] as f64 * self.slots[i].spec.scale
        };
        Measurement {
            force: value(0),
            reference: [value(1), value(2), value(3), value(4)],
            speed: value(5),
            command: value(6),
        }
    }
}

#[cfg(test)]
mod tests;
