//! The integrated servo's velocity loop, realised physically in the motor frame (model.md 2).
//!
//! ```text
//! J_e ω̇ = τ_m − b_e ω − τ_load,            τ_load = T_p r_m / n
//! ξ̇ = u_m − ω,                              τ_m = sat_τmax(K_i ξ − K_p ω)  (ξ held while saturated)
//! K_i = ω_n² J_e,  K_p = 2ζω_n J_e − b_e,   u_m = n κ sat_ωmax(u)
//! ```
//!
//! `u` is the output-shaft speed command and κ the loop's DC gain, so at no load the output speed
//! follows `κ ω_n² / (s² + 2ζω_n s + ω_n²)`, which is the paper's Eq. (27) in the output frame
//! with the default parameters. The load enters as a torque where it does on the real motor.
//!
//! Integration is linearly implicit (backward Euler with the cable's tangent stiffness), so the
//! stiff coupling to the cable is stable at any physics step the API accepts.

use crate::params::PlantParams;

/// Constants of the velocity loop derived from [`PlantParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoGains {
    pub inertia: f64,
    pub damping: f64,
    pub ki: f64,
    pub kp: f64,
    /// Motor-side torque limit (N·m).
    pub torque_max: f64,
    /// Output-side speed-command limit (rad/s).
    pub speed_max: f64,
    pub gear_ratio: f64,
    pub loop_gain: f64,
}

impl ServoGains {
    /// Gains that realise the parameters' loop.
    pub fn new(p: &PlantParams) -> Self {
        let wn = p.loop_omega_n;
        Self {
            inertia: p.inertia,
            damping: p.damping,
            ki: wn * wn * p.inertia,
            kp: 2.0 * p.loop_zeta * wn * p.inertia - p.damping,
            torque_max: p.torque_max / p.gear_ratio,
            speed_max: p.speed_max,
            gear_ratio: p.gear_ratio,
            loop_gain: p.loop_gain,
        }
    }
}

/// State of the motor: speed, integrator and angle (motor frame).
///
/// A `Servo` caches a factor of its implicit update, so step it always with the same gains and
/// time step (make a new one when they change).
#[derive(Debug, Clone, Copy)]
pub struct Servo {
    /// Coupling term and the inverse of the implicit update's denominator, cached because the
    /// coupling only changes when the cable changes branch.
    cache: (f64, f64),
    /// Motor speed ω (rad/s, motor frame).
    pub speed: f64,
    /// Integrator state ξ (rad).
    pub integrator: f64,
    /// Motor angle θ (rad, motor frame).
    pub angle: f64,
    /// Motor torque τ_m of the last step (N·m, motor frame).
    pub torque: f64,
}

impl Default for Servo {
    fn default() -> Self {
        Self {
            cache: (f64::NAN, 0.0),
            speed: 0.0,
            integrator: 0.0,
            angle: 0.0,
            torque: 0.0,
        }
    }
}

impl Servo {
    /// The steady state that tracks a constant output speed command `u` at no load.
    pub fn steady(g: &ServoGains, u: f64) -> Self {
        let motor_speed = g.gear_ratio * g.loop_gain * u.clamp(-g.speed_max, g.speed_max);
        let torque = g.damping * motor_speed;
        Self {
            cache: (f64::NAN, 0.0),
            speed: motor_speed,
            integrator: (g.kp * motor_speed + torque) / g.ki,
            angle: 0.0,
            torque,
        }
    }

    /// Advances one step of `dt` under the output-frame command `u` and the cable's motor-side
    /// tension `tension` (N) with tangent stiffness `stiffness` (N/m) seen through `lever = r_m/n`.
    #[inline]
    pub fn step(
        &mut self,
        g: &ServoGains,
        u: f64,
        tension: f64,
        stiffness: f64,
        lever: f64,
        dt: f64,
    ) {
        let um = g.gear_ratio * g.loop_gain * u.clamp(-g.speed_max, g.speed_max);
        let load = lever * tension;
        let coupling = lever * lever * stiffness * dt;
        let inertia_dt = g.inertia / dt;
        let free = inertia_dt * self.speed - load;
        // Unsaturated: τ = K_i ξ' − K_p ω' with ξ' = ξ + dt (u_m − ω').
        if coupling != self.cache.0 {
            self.cache = (
                coupling,
                1.0 / (inertia_dt + g.ki * dt + g.kp + g.damping + coupling),
            );
        }
        let speed = (free + g.ki * (self.integrator + dt * um)) * self.cache.1;
        let integrator = self.integrator + dt * (um - speed);
        let torque = g.ki * integrator - g.kp * speed;
        if torque.abs() <= g.torque_max {
            self.speed = speed;
            self.integrator = integrator;
            self.torque = torque;
        } else {
            let torque = g.torque_max.copysign(torque);
            self.speed = (free + torque) / (inertia_dt + g.damping + coupling);
            self.torque = torque;
        }
        self.angle += dt * self.speed;
    }
}
