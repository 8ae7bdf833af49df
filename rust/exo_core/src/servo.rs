//! The integrated servo's velocity loop, realised physically in the motor frame (model.md 2).
//!
//! ```text
//! J_e ω̇ = τ_m − b_e ω − τ_load,            τ_load = T_p r_m / n
//! ξ̇ = u_m − ω,                              τ_m = sat_τmax(K_i ξ − K_p ω)  (ξ held while saturated)
//! K_i = ω_n² J_e,  K_p = 2ζω_n J_e − b_e,   u_m = n κ sat_ωmax(u)
//! ```
//!
//! With a load rejection λ ≠ 1 (`loop_rejection`) the feedback gains are λ K_i and λ K_p, and a
//! model-following feedforward (1 − λ)(J_e ω̇_r + b_e ω_r) supplies the rest of the torque, where
//! ω_r is the no-load loop's own response to the command (the same update with λ = 1). The
//! command response stays Eq. (27) exactly (in discrete time too); the load path becomes
//! −s / (J_e s² + (b_e + λK_p) s + λK_i): λ < 1 is a servo that gives way under load more than
//! the I-P loop, λ > 1 one that holds its speed better.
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
    /// K_i and K_p of the no-load loop the feedforward follows (λ = 1).
    pub ref_ki: f64,
    pub ref_kp: f64,
    /// 1 − λ, the feedforward's share.
    pub feedforward: f64,
}

impl ServoGains {
    /// Gains that realise the parameters' loop.
    pub fn new(p: &PlantParams) -> Self {
        let wn = p.loop_omega_n;
        let ki = wn * wn * p.inertia;
        let kp = 2.0 * p.loop_zeta * wn * p.inertia - p.damping;
        let rejection = p.loop_rejection;
        Self {
            inertia: p.inertia,
            damping: p.damping,
            ki: rejection * ki,
            kp: rejection * kp,
            torque_max: p.torque_max / p.gear_ratio,
            speed_max: p.speed_max,
            gear_ratio: p.gear_ratio,
            loop_gain: p.loop_gain,
            ref_ki: ki,
            ref_kp: kp,
            feedforward: 1.0 - rejection,
        }
    }
}

/// The loop's constants for one physics step `dt` and sheave lever `r_m / n`, with the sums and
/// products of the implicit update that do not change from step to step precomputed (in the
/// order the update evaluates them, so the result is the same to the bit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoStep {
    /// n κ, the motor-frame command per output-frame command.
    pub command_gain: f64,
    pub speed_max: f64,
    pub ki: f64,
    pub kp: f64,
    pub torque_max: f64,
    pub dt: f64,
    pub lever: f64,
    /// lever²
    pub lever_sq: f64,
    /// J_e / dt
    pub inertia_dt: f64,
    /// J_e / dt + K_i dt + K_p + b_e: the unsaturated update's denominator without the coupling.
    pub free_denominator: f64,
    /// J_e / dt + b_e: the saturated update's denominator without the coupling.
    pub saturated_denominator: f64,
    /// The no-load loop's K_i and the inverse of its update's denominator
    /// J_e / dt + K_i dt + K_p + b_e.
    pub ref_ki: f64,
    pub ref_inverse: f64,
    /// 1 − λ and b_e, for the feedforward.
    pub feedforward: f64,
    pub damping: f64,
}

impl ServoStep {
    /// Constants of gains `g` at physics step `dt` through `lever = r_m / n`.
    pub fn new(g: &ServoGains, lever: f64, dt: f64) -> Self {
        let inertia_dt = g.inertia / dt;
        Self {
            command_gain: g.gear_ratio * g.loop_gain,
            speed_max: g.speed_max,
            ki: g.ki,
            kp: g.kp,
            torque_max: g.torque_max,
            dt,
            lever,
            lever_sq: lever * lever,
            inertia_dt,
            free_denominator: inertia_dt + g.ki * dt + g.kp + g.damping,
            saturated_denominator: inertia_dt + g.damping,
            ref_ki: g.ref_ki,
            ref_inverse: 1.0 / (inertia_dt + g.ref_ki * dt + g.ref_kp + g.damping),
            feedforward: g.feedforward,
            damping: g.damping,
        }
    }
}

/// State of the motor: speed, integrator and angle (motor frame).
#[derive(Debug, Clone, Copy, Default)]
pub struct Servo {
    /// Motor speed ω (rad/s, motor frame).
    pub speed: f64,
    /// Integrator state ξ (rad).
    pub integrator: f64,
    /// Motor angle θ (rad, motor frame).
    pub angle: f64,
    /// Motor torque τ_m of the last step (N·m, motor frame).
    pub torque: f64,
    /// Speed ω_r and integrator of the no-load loop the feedforward follows (motor frame).
    pub ref_speed: f64,
    pub ref_integrator: f64,
}

impl Servo {
    /// The steady state that tracks a constant output speed command `u` at no load.
    pub fn steady(g: &ServoGains, u: f64) -> Self {
        let motor_speed = g.gear_ratio * g.loop_gain * u.clamp(-g.speed_max, g.speed_max);
        let torque = g.damping * motor_speed;
        let integrator = (g.ref_kp * motor_speed + torque) / g.ref_ki;
        Self {
            speed: motor_speed,
            integrator,
            angle: 0.0,
            torque,
            ref_speed: motor_speed,
            ref_integrator: integrator,
        }
    }

    /// Advances one step of `dt` under the output-frame command `u` and the cable's motor-side
    /// tension `tension` (N) with tangent stiffness `stiffness` (N/m) seen through `lever = r_m/n`.
    pub fn step(
        &mut self,
        g: &ServoGains,
        u: f64,
        tension: f64,
        stiffness: f64,
        lever: f64,
        dt: f64,
    ) {
        let c = ServoStep::new(g, lever, dt);
        *self = if g.feedforward != 0.0 {
            self.advance::<true>(&c, u, tension, stiffness)
        } else {
            self.advance::<false>(&c, u, tension, stiffness)
        };
    }

    /// The state one step of `c.dt` later (the update [`Servo::step`] applies). Branch-free, so
    /// that a loop over the lanes of a lockstep batch vectorises. With `FEEDFORWARD` the
    /// model-following feedforward of a load rejection λ ≠ 1 is added (a servo at λ = 1 gets
    /// the same result to the bit either way, its no-load model left where it is); without, the
    /// I-P loop alone.
    #[inline(always)]
    pub fn advance<const FEEDFORWARD: bool>(
        self,
        c: &ServoStep,
        u: f64,
        tension: f64,
        stiffness: f64,
    ) -> Self {
        let dt = c.dt;
        let um = c.command_gain * crate::clamp(u, -c.speed_max, c.speed_max);
        let load = c.lever * tension;
        let coupling = c.lever_sq * stiffness * dt;
        let free = c.inertia_dt * self.speed - load;
        // Unsaturated: τ = K_i ξ' − K_p ω' (+ the feedforward) with ξ' = ξ + dt (u_m − ω').
        let inverse = 1.0 / (c.free_denominator + coupling);
        let drive = free + c.ki * (self.integrator + dt * um);
        // The no-load loop's step and the feedforward torque that follows it, for a servo with
        // a feedforward (λ ≠ 1); one at λ = 1 keeps its no-load model and adds nothing.
        let on = FEEDFORWARD && c.feedforward != 0.0;
        let (mut ref_speed, mut ref_integrator, mut feedforward) =
            (self.ref_speed, self.ref_integrator, 0.0);
        let mut speed = drive * inverse;
        if FEEDFORWARD {
            let next = (c.inertia_dt * self.ref_speed + c.ref_ki * (self.ref_integrator + dt * um))
                * c.ref_inverse;
            let torque =
                c.feedforward * (c.inertia_dt * (next - self.ref_speed) + c.damping * next);
            ref_integrator = if on {
                self.ref_integrator + dt * (um - next)
            } else {
                ref_integrator
            };
            ref_speed = if on { next } else { ref_speed };
            feedforward = torque;
            speed = if on {
                (drive + torque) * inverse
            } else {
                speed
            };
        }
        let integrator = self.integrator + dt * (um - speed);
        let feedback = c.ki * integrator - c.kp * speed;
        let torque = if on { feedback + feedforward } else { feedback };
        // Saturated: the torque at its limit, and conditional integration: the integrator is
        // held while its error would drive the torque further into the limit, and integrates
        // while it brings the torque back (a command reversed against a saturated pull). Held
        // in both directions, a servo stalled at its torque limit by the cable's load would stay
        // there under any command, since neither its speed nor its integrator could move.
        let held = c.torque_max.copysign(torque);
        let held_speed = (free + held) / (c.saturated_denominator + coupling);
        // Negated so that a NaN torque takes the saturated branch.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let saturated = !(torque.abs() <= c.torque_max);
        let unwinding = (um - held_speed) * held < 0.0;
        let held_integrator = if unwinding {
            self.integrator + dt * (um - held_speed)
        } else {
            self.integrator
        };
        let speed = if saturated { held_speed } else { speed };
        Self {
            speed,
            integrator: if saturated {
                held_integrator
            } else {
                integrator
            },
            angle: self.angle + dt * speed,
            torque: if saturated { held } else { torque },
            ref_speed,
            ref_integrator,
        }
    }
}
