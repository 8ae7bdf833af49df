//! P, PD and PID force control, and the PID/PID cascade of paper section 4.3.
//!
//! The force loop acts on the error `e = F_d − F` of the force reading; its derivative is a
//! first-order filtered derivative of the error (time constant `tau_d`). The integrator has
//! conditional anti-windup: it stops integrating while the output is saturated and the error would
//! drive it further into saturation. In the cascade, the outer PID's output is the speed set point
//! of an inner PID speed loop wrapped around the servo, `u = k_ff ω_d + PID(ω_d − ω)`.

use super::filters::FilteredDerivative;
use super::{Controller, Measurement};
use crate::error::{check_range, Result};
use crate::observation::RATED_SPEED;

/// Gains of a PID loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (per second).
    pub ki: f64,
    /// Derivative gain (seconds).
    pub kd: f64,
    /// Time constant of the derivative filter (s).
    pub tau_d: f64,
}

impl PidGains {
    /// A proportional controller.
    pub fn p(kp: f64) -> Self {
        Self {
            kp,
            ki: 0.0,
            kd: 0.0,
            tau_d: 0.0,
        }
    }

    /// Checks the gains; `prefix` names them in errors (`"kp"` or `"inner_kp"`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_range(&format!("{prefix}kp"), self.kp, 0.0, 1e4)?;
        check_range(&format!("{prefix}ki"), self.ki, 0.0, 1e6)?;
        check_range(&format!("{prefix}kd"), self.kd, 0.0, 1e2)?;
        check_range(&format!("{prefix}tau_d"), self.tau_d, 0.0, 1.0)?;
        Ok(())
    }
}

/// A PID loop with output limit, filtered derivative and conditional anti-windup.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    gains: PidGains,
    dt: f64,
    limit: f64,
    integral: f64,
    derivative: FilteredDerivative,
}

impl Pid {
    /// A loop at sample time `dt` whose output is limited to `±limit`.
    pub fn new(gains: PidGains, dt: f64, limit: f64) -> Self {
        Self {
            gains,
            dt,
            limit,
            integral: 0.0,
            derivative: FilteredDerivative::new(gains.tau_d, dt),
        }
    }

    /// Clears the integrator and the derivative's history.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.derivative.reset();
    }

    /// Output for the error `e`, plus `bias` (a feedforward added before the limit).
    pub fn output(&mut self, e: f64, bias: f64) -> f64 {
        let g = &self.gains;
        let de = if g.kd != 0.0 {
            self.derivative.step(e)
        } else {
            0.0
        };
        let integral = self.integral + e * self.dt;
        let u = bias + g.kp * e + g.ki * integral + g.kd * de;
        let saturated = u.abs() > self.limit && u.signum() == e.signum();
        if !saturated {
            self.integral = integral;
        }
        (bias + g.kp * e + g.ki * self.integral + g.kd * de).clamp(-self.limit, self.limit)
    }
}

/// P, PD or PID force control: `u = PID(F_d − F)` in rad/s per N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcePid {
    pid: Pid,
}

impl ForcePid {
    /// A force controller at sample time `dt` (s).
    pub fn new(gains: PidGains, dt: f64) -> Result<Self> {
        gains.validate("")?;
        Ok(Self {
            pid: Pid::new(gains, dt, RATED_SPEED),
        })
    }
}

impl Controller for ForcePid {
    fn reset(&mut self) {
        self.pid.reset();
    }

    fn command(&mut self, m: &Measurement) -> f64 {
        self.pid.output(m.reference[0] - m.force, 0.0)
    }
}

/// Proportional force control, `u = k_p (F_d − F)` (paper 4.2), at any sample time.
pub struct PForce;

impl PForce {
    /// `kp` in rad/s per N.
    #[allow(clippy::new_ret_no_self)]
    pub fn new(kp: f64) -> Result<ForcePid> {
        ForcePid::new(PidGains::p(kp), 1e-3)
    }
}

/// The PID/PID cascade: an outer force PID whose output is the speed set point of an inner PID
/// speed loop around the servo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidPid {
    outer: Pid,
    inner: Pid,
    feedforward: f64,
}

impl PidPid {
    /// Outer force gains (rad/s per N), inner speed gains (dimensionless), speed feedforward
    /// `k_ff`, at sample time `dt`.
    pub fn new(outer: PidGains, inner: PidGains, feedforward: f64, dt: f64) -> Result<Self> {
        outer.validate("")?;
        inner.validate("inner_")?;
        check_range("feedforward", feedforward, 0.0, 10.0)?;
        Ok(Self {
            outer: Pid::new(outer, dt, RATED_SPEED),
            inner: Pid::new(inner, dt, RATED_SPEED),
            feedforward,
        })
    }
}

impl Controller for PidPid {
    fn reset(&mut self) {
        self.outer.reset();
        self.inner.reset();
    }

    fn command(&mut self, m: &Measurement) -> f64 {
        let speed_set = self.outer.output(m.reference[0] - m.force, 0.0);
        self.inner
            .output(speed_set - m.speed, self.feedforward * speed_set)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement(force: f64, reference: f64) -> Measurement {
        Measurement {
            force,
            reference: [reference, 0.0, 0.0, 0.0],
            ..Measurement::default()
        }
    }

    #[test]
    fn integrator_does_not_wind_up_in_saturation() {
        let gains = PidGains {
            kp: 1.0,
            ki: 10.0,
            kd: 0.0,
            tau_d: 0.0,
        };
        let mut c = ForcePid::new(gains, 1e-3).unwrap();
        for _ in 0..10_000 {
            assert!(c.command(&measurement(0.0, 100.0)) <= RATED_SPEED);
        }
        // The error reverses: the output leaves saturation at once instead of after unwinding
        // ten seconds of integral.
        let u = c.command(&measurement(100.0, 90.0));
        assert!(u < RATED_SPEED, "{u}");
    }

    #[test]
    fn bad_gains_are_rejected_by_name() {
        let err = ForcePid::new(PidGains::p(-1.0), 1e-3).unwrap_err();
        assert!(err.to_string().contains("kp"));
        let inner = PidGains {
            ki: f64::NAN,
            ..PidGains::p(1.0)
        };
        let err = PidPid::new(PidGains::p(1.0), inner, 1.0, 1e-3).unwrap_err();
        assert!(err.to_string().contains("inner_ki"));
    }
}
