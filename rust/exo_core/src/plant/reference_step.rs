//! The plant's physics step written out plainly, one plant and one step at a time: the
//! reference that the lockstep kernel ([`Plant::step`], [`Plant::run`] and the batch's lanes)
//! is tested against, bit for bit.
//!
//! The kernel lays up to 32 plants out as a structure of arrays, reads the command delay ahead
//! and feeds the force sensor behind in passes of several steps, takes every lane to the root
//! its cable predicted without branching, and afterwards solves on their own the lanes where
//! that prediction was not the root. None of that may change the arithmetic of one plant's step,
//! which is this: command delay, friction law, servo, cable, work, force sensor (model.md
//! sections 2–4).

use super::Plant;

impl Plant {
    /// One physics step under the output-shaft speed command `u` (rad/s), the plain way.
    ///
    /// This is the reference for [`Plant::step`]: the lockstep kernel gives the same state to
    /// the bit, at every lane width (a property test checks it over random plants, commands
    /// and lane widths). Use [`Plant::step`] or [`Plant::run`] to simulate; they are faster.
    ///
    /// ```
    /// use exo_core::params::PlantParams;
    /// use exo_core::plant::Plant;
    ///
    /// let params = PlantParams::default();
    /// let mut fast = Plant::new(&params, 1e-4).unwrap();
    /// let mut plain = fast.clone();
    /// // Take up the 2 mm slack and pull, then let go a little.
    /// for k in 0..500 {
    ///     let u = if k < 400 { 5.0 } else { -5.0 };
    ///     fast.step(u);
    ///     plain.reference_step(u);
    /// }
    /// assert!(plain.cable.tension_distal > 0.0);
    /// assert_eq!(fast.cable.tension_distal.to_bits(), plain.cable.tension_distal.to_bits());
    /// ```
    pub fn reference_step(&mut self, u: f64) {
        // Command delay (model.md 2): the servo acts on the command of `loop_delay` ago.
        self.command = u;
        self.delayed_command = self.command_delay.push(u);

        // The friction law of the step: its capstan factors at the motor-end cable speed at
        // the start of the step where the friction depends on speed (explicit in the speed, so
        // that the solve for the position stays exact).
        let law = self.friction_law();

        // Servo (model.md 2): the linearly implicit update of the velocity loop under the
        // cable's motor-side tension at the start of the step, with the cable's tangent
        // stiffness for the coupling.
        let tension_before = self.cable.tension_motor;
        let x_before = self.cable_position();
        self.servo.step(
            &self.gains,
            self.delayed_command,
            tension_before,
            self.cable.tangent_stiffness,
            self.lever,
            self.dt,
        );

        // Cable (model.md 3): the friction node for the new motor-end position less the slack.
        let x = self.cable_position();
        let a = x - self.params.slack;
        let before = self.cable.node();
        // The root predicted from the last solution's piece of the law, or the safeguarded
        // Newton iteration from there; the extended solve (with the sheath's viscous drag)
        // where the kernel runs its extended build.
        let trial = if self.extended {
            law.solve::<true>(&before, a)
        } else {
            law.solve::<false>(&before, a)
        };
        self.cable.set_node(&law.settle(&before, a, &trial));

        // Work of the motor on the cable, by the trapezoidal rule in the travel, with the
        // bound on its error where the step changed the piece of the law (see
        // `Plant::motor_work_error_bound`).
        let dx = x - x_before;
        let dw = 0.5 * (tension_before + self.cable.tension_motor) * dx;
        self.work += dw;
        if self.cable.changed_branch {
            self.work_error += 0.125 * self.cable.motor_side_stiffness() * dx * dx;
        }
        self.work_throughput += dw.abs();

        // Force sensor (model.md 4): the distal tension through the delay and the low-pass.
        self.force_sensor.physics_step(self.cable.tension_distal);
    }
}
