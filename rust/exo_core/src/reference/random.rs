//! Random gait profiles: [`RandomGait`], the distribution, and [`Reference::random_gait`].

use rand::{Rng, RngExt};

use super::{Gait, Peak, Reference, PRETENSION};
use crate::error::{check_range, Error, Result};

/// Most peaks a random gait cycle may have.
pub const MAX_PEAKS: usize = 64;

/// The distribution of [`Reference::random_gait`]: ranges `(low, high)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomGait {
    /// Most peaks per cycle (each episode draws 1 to `peaks`).
    pub peaks: usize,
    /// Cycle period (s).
    pub period: (f64, f64),
    /// Peak standard deviation (s).
    pub width: (f64, f64),
    /// Peak height above the base (N).
    pub amplitude: (f64, f64),
    /// Force between the peaks (N).
    pub base: f64,
}

impl Default for RandomGait {
    /// Walking cadences of about 90 to 125 strides a minute (stride time 0.95–1.35 s), one to
    /// three assistance peaks a stride, from broad (0.1 s, the hip's) to fast (0.025 s, faster
    /// than the knee's fastest) and 20 to 90 N high, on the rig's pre-tension.
    fn default() -> Self {
        Self {
            peaks: 3,
            period: (0.95, 1.35),
            width: (0.025, 0.1),
            amplitude: (20.0, 90.0),
            base: PRETENSION,
        }
    }
}

impl RandomGait {
    /// Checks every range (named as the `reference` dict's keys).
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_PEAKS).contains(&self.peaks) {
            return Err(Error::OutOfRange {
                name: "reference['peaks']".into(),
                value: self.peaks as f64,
                min: 1.0,
                max: MAX_PEAKS as f64,
            });
        }
        let pair = |name: &str, (lo, hi): (f64, f64), min: f64, max: f64| -> Result<()> {
            check_range(&format!("reference['{name}_low']"), lo, min, max)?;
            check_range(&format!("reference['{name}_high']"), hi, lo, max)?;
            Ok(())
        };
        pair("period", self.period, 0.05, 100.0)?;
        // The narrowest peak must fit the shortest cycle as Reference::gait requires (wider
        // draws are capped at each cycle's period / 12).
        pair("width", self.width, 1e-4, 1e4)?;
        check_range(
            "reference['width_low']",
            self.width.0,
            1e-4,
            self.period.0 / 12.0,
        )?;
        pair("amplitude", self.amplitude, 0.0, 1e4)?;
        check_range("reference['base']", self.base, -1e4, 1e4)?;
        super::check_pulls("reference['base']", "the base", self.base)?;
        Ok(())
    }
}

impl Reference {
    /// A random gait profile drawn from `rng` (see [`RandomGait`]): a cycle of period uniform in
    /// `period`, 1 to `peaks` Gaussian peaks with centers uniform in the cycle, widths uniform in
    /// `width` (at most `period / 12`, as [`Reference::gait`] requires) and heights uniform in
    /// `amplitude`, on `base`; where peaks overlap, their heights are scaled down together so
    /// that the profile never rises more than `amplitude.1` above its base.
    pub fn random_gait<R: Rng + ?Sized>(g: &RandomGait, rng: &mut R) -> Result<Self> {
        g.validate()?;
        let uniform = |rng: &mut R, (lo, hi): (f64, f64)| lo + rng.random::<f64>() * (hi - lo);
        let period = uniform(rng, g.period);
        let count = 1 + (rng.random::<f64>() * g.peaks as f64) as usize;
        let count = count.min(g.peaks);
        let width_max = g.width.1.min(period / 12.0);
        let peaks: Vec<Peak> = (0..count)
            .map(|_| Peak {
                center: rng.random::<f64>() * period,
                width: uniform(rng, (g.width.0, width_max)),
                amplitude: uniform(rng, g.amplitude),
            })
            .collect();
        let profile = Gait {
            period,
            base: g.base,
            peaks,
        };
        // The highest rise above the base, on a grid finer than the narrowest peak.
        let samples = (period / (0.1 * g.width.0)).ceil() as usize;
        let rise = (0..samples)
            .map(|i| profile.value(i as f64 * period / samples as f64) - g.base)
            .fold(0.0_f64, f64::max);
        let shrink = if rise > g.amplitude.1 {
            g.amplitude.1 / rise
        } else {
            1.0
        };
        let peaks = profile
            .peaks
            .into_iter()
            .map(|p| Peak {
                amplitude: p.amplitude * shrink,
                ..p
            })
            .collect();
        Self::gait(period, g.base, peaks)
    }
}
