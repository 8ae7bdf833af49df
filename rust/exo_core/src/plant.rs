//! The whole actuator at the physics rate: command delay, servo, gearbox and sheave, cable with
//! sheath friction, spring and the force sensor's analogue part.

use crate::cable::{Cable, Law, Node};
use crate::delay::{delay_samples, DelayLine};
use crate::error::Result;
use crate::params::PlantParams;
use crate::sensors::{low_pass, ForceSensor};
use crate::servo::{Servo, ServoGains, ServoStep};

#[cfg(test)]
mod lockstep_tests;
mod reference_step;

/// One actuator; every buffer is allocated at construction or reset, never per step.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    dt: f64,
    gains: ServoGains,
    step_constants: ServoStep,
    /// Motor state.
    pub servo: Servo,
    /// Cable and friction state.
    pub cable: Cable,
    command_delay: DelayLine,
    /// Analogue part of the force sensor.
    pub force_sensor: ForceSensor,
    lever: f64,
    mu_theta: f64,
    c_plus: f64,
    c_minus: f64,
    work: f64,
    work_error: f64,
    work_throughput: f64,
    delayed_command: f64,
    command: f64,
}

impl Plant {
    /// A plant at rest with the cable relaxed, for physics step `dt` (s).
    pub fn new(params: &PlantParams, dt: f64) -> Result<Self> {
        params.validate()?;
        let mut plant = Self {
            params: *params,
            dt,
            gains: ServoGains::new(params),
            step_constants: ServoStep::new(&ServoGains::new(params), 0.0, dt),
            servo: Servo::default(),
            cable: Cable::new(params.k1(), params.k2(), params.sigma0()),
            command_delay: DelayLine::new(0, 0.0),
            force_sensor: ForceSensor::new(params, dt),
            lever: 0.0,
            mu_theta: f64::NAN,
            c_plus: 0.0,
            c_minus: 0.0,
            work: 0.0,
            work_error: 0.0,
            work_throughput: 0.0,
            delayed_command: 0.0,
            command: 0.0,
        };
        plant.reset(params, dt)?;
        Ok(plant)
    }

    /// Re-parameterises and puts the plant at rest (reuses buffers where they are big enough).
    pub fn reset(&mut self, params: &PlantParams, dt: f64) -> Result<()> {
        params.validate()?;
        self.params = *params;
        self.dt = dt;
        self.gains = ServoGains::new(params);
        self.servo = Servo::default();
        self.cable = Cable::new(params.k1(), params.k2(), params.sigma0());
        self.command_delay
            .reset(delay_samples(params.loop_delay, dt), 0.0);
        self.force_sensor.reset(params, dt);
        self.lever = params.sheave_radius / params.gear_ratio;
        self.step_constants = ServoStep::new(&self.gains, self.lever, dt);
        self.mu_theta = f64::NAN;
        self.set_mu_theta(params.mu_theta);
        self.work = 0.0;
        self.work_error = 0.0;
        self.work_throughput = 0.0;
        self.delayed_command = 0.0;
        self.command = 0.0;
        Ok(())
    }

    /// Puts the servo in the no-load steady state for command `u` with the cable just taut
    /// (no tension), as after taking up the slack at constant speed.
    pub fn start_taut(&mut self, u: f64) {
        self.servo = Servo::steady(&self.gains, u);
        self.servo.angle = self.params.slack / self.lever;
        self.command_delay
            .reset(delay_samples(self.params.loop_delay, self.dt), u);
        self.delayed_command = u;
    }

    /// After [`Plant::start_taut`] with command `u`: fast-forwards the slow, quasi-static
    /// loading at that command to the distal tension `distal` (N), in closed form.
    ///
    /// At pre-tensioning speed (0.2 r/min) the servo is in its steady state for the command
    /// under the slowly growing load and the cable slides quasi-statically, so the state at any
    /// tension follows without simulating the seconds of loading that lead to it: the cable
    /// from [`Cable::load_quasi_static`], the motor angle from the cable travel, the servo's
    /// integrator from the load torque, and the force sensor from the ramp.
    pub fn preload(&mut self, u: f64, distal: f64) {
        let a = self
            .cable
            .load_quasi_static(distal, self.c_plus, self.c_minus);
        let load = self.lever * self.cable.tension_motor;
        let mut servo = Servo::steady(&self.gains, u);
        servo.integrator += load / self.gains.ki;
        servo.torque += load;
        servo.angle = (a + self.params.slack) / self.lever;
        self.servo = servo;
        // Work of the quasi-static loading: T_p grows linearly with a from zero.
        self.work = 0.5 * self.cable.tension_motor * a;
        self.work_throughput = self.work;
        let cable_speed = self.lever * self.servo.speed;
        let rate = self.cable.distal_gain() * cable_speed;
        self.force_sensor
            .fill_ramp(self.cable.tension_distal, rate, self.dt);
    }

    /// Parameters of this episode.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Physics step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Sets the current friction factor μΘ (the bend of the sheath).
    pub fn set_mu_theta(&mut self, mu_theta: f64) {
        if mu_theta != self.mu_theta {
            self.mu_theta = mu_theta;
            self.c_plus = mu_theta.exp_m1();
            // 1 − e^{−μΘ} = (e^{μΘ} − 1) / e^{μΘ}
            self.c_minus = self.c_plus / (1.0 + self.c_plus);
        }
    }

    /// Cable travel at the motor end, x_p = r_m θ_out (m).
    pub fn cable_position(&self) -> f64 {
        self.lever * self.servo.angle
    }

    /// Output-shaft speed (rad/s).
    pub fn output_speed(&self) -> f64 {
        self.servo.speed / self.params.gear_ratio
    }

    /// Output-shaft angle (rad).
    pub fn output_angle(&self) -> f64 {
        self.servo.angle / self.params.gear_ratio
    }

    /// Work done by the motor on the cable since reset (J), by the trapezoidal rule over each
    /// physics step.
    pub fn motor_work(&self) -> f64 {
        self.work
    }

    /// Bound on the error of [`Plant::motor_work`] (J): along a step the motor-side tension is
    /// piecewise linear in the cable travel with slopes in [0, k_1], so the trapezoidal rule is
    /// exact within one branch of the friction law and off by at most k_1 Δx² / 8 in a step
    /// that changes branch (stick to slip, slack to taut).
    pub fn motor_work_error_bound(&self) -> f64 {
        self.work_error
    }

    /// Sum of the magnitudes of the work increments since reset (J): the scale of the
    /// round-off and discretisation error of [`Plant::motor_work`].
    pub fn motor_work_throughput(&self) -> f64 {
        self.work_throughput
    }

    /// Energy stored in the cable, spring and friction pre-sliding spring (J).
    pub fn stored_energy(&self) -> f64 {
        self.cable
            .stored_energy(self.cable_position() - self.params.slack)
    }

    /// The servo command after the loop delay, as applied in the last step (rad/s, output).
    pub fn delayed_command(&self) -> f64 {
        self.delayed_command
    }

    /// The command last given to [`Plant::step`], before the loop delay (rad/s, output).
    pub fn command(&self) -> f64 {
        self.command
    }

    /// Advances one physics step under the output-shaft speed command `u` (rad/s).
    pub fn step(&mut self, u: f64) {
        self.run(u, 1);
    }

    /// Advances `steps` physics steps under the output-shaft speed command `u` (rad/s).
    pub fn run(&mut self, u: f64, steps: u32) {
        run_lanes::<1>(&mut [Some(self)], &[u], steps);
    }

    /// Advances the plants in the leading `Some` slots (at least one) by `steps` physics steps
    /// each, plant `i` under command `commands[i]`, in lockstep: the same arithmetic as
    /// [`Plant::run`] on each (so the same result to the bit), laid out as a structure of
    /// arrays that the processor steps several plants at a time, in vector registers where it
    /// has them.
    pub(crate) fn run_slots(
        plants: &mut [Option<&mut Plant>; LANES],
        commands: &[f64; LANES],
        steps: u32,
    ) {
        // The narrowest kernel that holds the plants, so that few lanes are padding (a plant
        // alone takes the one-lane kernel).
        let n = plants.iter().take_while(|p| p.is_some()).count();
        if n == 1 {
            let (p, _) = plants.split_first_chunk_mut::<1>().expect("32 slots");
            run_lanes::<1>(p, &[commands[0]], steps);
        } else if n <= 4 {
            let (p, _) = plants.split_first_chunk_mut::<4>().expect("32 slots");
            let (c, _) = commands.split_first_chunk::<4>().expect("32 commands");
            dispatch(p, c, steps);
        } else if n <= 8 {
            let (p, _) = plants.split_first_chunk_mut::<8>().expect("32 slots");
            let (c, _) = commands.split_first_chunk::<8>().expect("32 commands");
            dispatch(p, c, steps);
        } else if n <= 16 {
            let (p, _) = plants.split_first_chunk_mut::<16>().expect("32 slots");
            let (c, _) = commands.split_first_chunk::<16>().expect("32 commands");
            dispatch(p, c, steps);
        } else {
            dispatch(plants, commands, steps);
        }
    }
}

/// Plants that `Plant::run_slots` steps together. The dependency chain of a physics step
/// is long (the servo's implicit update feeds the cable's solve, which feeds the next step),
/// so several vectors of lanes in flight at once keep the processor busy: with AVX-512, 16
/// lanes measured ≈ 10 % faster per environment than 8 (N = 1024, one thread), and 32 another
/// ≈ 5 %.
pub const LANES: usize = 32;

/// Runs the `L`-lane kernel compiled for the widest vector instructions the processor has.
fn dispatch<const L: usize>(plants: &mut [Option<&mut Plant>; L], commands: &[f64; L], steps: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor has the features the function is compiled for.
            return unsafe { run_lanes_avx512(plants, commands, steps) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { run_lanes_avx2(plants, commands, steps) };
        }
    }
    run_lanes::<L>(plants, commands, steps)
}

/// Physics steps per pass of the lockstep loop: the delayed commands are read ahead and the
/// force sensor fed behind in passes of this many steps.
const CHUNK: usize = 16;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn run_lanes_avx512<const L: usize>(
    plants: &mut [Option<&mut Plant>; L],
    commands: &[f64; L],
    steps: u32,
) {
    run_lanes::<L>(plants, commands, steps)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_lanes_avx2<const L: usize>(
    plants: &mut [Option<&mut Plant>; L],
    commands: &[f64; L],
    steps: u32,
) {
    run_lanes::<L>(plants, commands, steps)
}

/// A structure of arrays of a state type: one array per field, one entry per lane.
macro_rules! lanes_of {
    ($lanes:ident of $item:ident { $($field:ident: $ty:ty),* $(,)? }) => {
        struct $lanes<const L: usize> {
            $($field: [$ty; L],)*
        }

        impl<const L: usize> $lanes<L> {
            fn new() -> Self {
                Self { $($field: [<$ty>::default(); L],)* }
            }

            #[inline(always)]
            fn get(&self, i: usize) -> $item {
                $item { $($field: self.$field[i],)* }
            }

            #[inline(always)]
            fn set(&mut self, i: usize, v: &$item) {
                $(self.$field[i] = v.$field;)*
            }
        }
    };
}

lanes_of!(ServoLanes of Servo { speed: f64, integrator: f64, angle: f64, torque: f64 });
lanes_of!(ServoStepLanes of ServoStep {
    command_gain: f64,
    speed_max: f64,
    ki: f64,
    kp: f64,
    torque_max: f64,
    dt: f64,
    lever: f64,
    lever_sq: f64,
    inertia_dt: f64,
    free_denominator: f64,
    saturated_denominator: f64,
});
lanes_of!(LawLanes of Law { k1: f64, k2: f64, sigma0: f64, inv_sigma0: f64, c_plus: f64, c_minus: f64 });
lanes_of!(NodeLanes of Node {
    x: f64,
    w: f64,
    tension_motor: f64,
    tension_distal: f64,
    friction: f64,
    tangent_stiffness: f64,
    last_a: f64,
    node_gain: f64,
    gain_slope: f64,
    changed_branch: bool,
    branch: f64,
});

/// What a physics step changes besides the motor and the cable.
#[derive(Debug, Clone, Copy, Default)]
struct Work {
    work: f64,
    error: f64,
    throughput: f64,
}

lanes_of!(WorkLanes of Work { work: f64, error: f64, throughput: f64 });

/// The motor and cable state of `L` plants, and their constants.
struct Lanes<const L: usize> {
    constants: ServoStepLanes<L>,
    law: LawLanes<L>,
    slack: [f64; L],
    servo: ServoLanes<L>,
    node: NodeLanes<L>,
    work: WorkLanes<L>,
    /// The force sensor's filter coefficient and state.
    alpha: [f64; L],
    filtered: [f64; L],
}

// Loops over the lane index address several arrays at it: they are what vectorises.
#[allow(clippy::needless_range_loop)]
impl<const L: usize> Lanes<L> {
    fn load(&mut self, i: usize, p: &Plant) {
        self.constants.set(i, &p.step_constants);
        self.law.set(i, &p.cable.law(p.c_plus, p.c_minus));
        self.slack[i] = p.params.slack;
        self.servo.set(i, &p.servo);
        self.node.set(i, &p.cable.node());
        self.work.set(
            i,
            &Work {
                work: p.work,
                error: p.work_error,
                throughput: p.work_throughput,
            },
        );
        (self.alpha[i], self.filtered[i]) = p.force_sensor.filter();
    }

    fn store(&self, i: usize, p: &mut Plant) {
        p.servo = self.servo.get(i);
        p.cable.set_node(&self.node.get(i));
        let w = self.work.get(i);
        p.work = w.work;
        p.work_error = w.error;
        p.work_throughput = w.throughput;
        p.force_sensor.set_filtered(self.filtered[i]);
    }

    /// Feeds the force sensors' filters with the delayed distal tensions of one step.
    #[inline(always)]
    fn filter(&mut self, delayed: &[f64; L]) {
        for i in 0..L {
            self.filtered[i] = low_pass(self.filtered[i], self.alpha[i], delayed[i]);
        }
    }

    /// One physics step of every lane under the delayed commands `u`; writes the distal
    /// tensions to `distal`.
    #[inline(always)]
    fn step(&mut self, u: &[f64; L], distal: &mut [f64; L]) {
        let mut slow = [false; L];
        // Each lane's motor-end position less the slack, and its travel in the step.
        let mut moves = [(0.0, 0.0); L];
        // Branch-free over the lanes (so that it vectorises): every lane takes the predicted
        // root; a lane where the prediction is not the root keeps its cable state and is solved
        // afterwards on its own.
        for i in 0..L {
            let c = self.constants.get(i);
            let law = self.law.get(i);
            let before = self.node.get(i);
            let servo = self.servo.get(i);
            let x_before = c.lever * servo.angle;
            let servo = servo.advance(&c, u[i], before.tension_motor, before.tangent_stiffness);
            self.servo.set(i, &servo);
            let x = c.lever * servo.angle;
            let a = x - self.slack[i];
            let trial = law.predict(&before, a);
            let done = trial.converged();
            let after = law.settle(&before, a, &trial);
            let work = self.work.get(i).add(&before, &after, x - x_before, law.k1);
            self.node.set(i, &if done { after } else { before });
            self.work
                .set(i, &if done { work } else { self.work.get(i) });
            distal[i] = after.tension_distal;
            slow[i] = !done;
            moves[i] = (a, x - x_before);
        }
        if slow.iter().any(|&s| s) {
            for i in 0..L {
                if slow[i] {
                    let law = self.law.get(i);
                    let before = self.node.get(i);
                    let (a, dx) = moves[i];
                    let trial = law.refine(&before, a, law.predict(&before, a));
                    let after = law.settle(&before, a, &trial);
                    let work = self.work.get(i).add(&before, &after, dx, law.k1);
                    self.node.set(i, &after);
                    self.work.set(i, &work);
                    distal[i] = after.tension_distal;
                }
            }
        }
    }
}

impl Work {
    /// The work of a step that moved the motor end by `dx` from the cable state `before` to
    /// `after`, by the trapezoidal rule.
    #[inline(always)]
    fn add(&self, before: &Node, after: &Node, dx: f64, k1: f64) -> Self {
        let dw = 0.5 * (before.tension_motor + after.tension_motor) * dx;
        let error = if after.changed_branch {
            0.125 * k1 * dx * dx
        } else {
            0.0
        };
        Self {
            work: self.work + dw,
            error: self.error + error,
            throughput: self.throughput + dw.abs(),
        }
    }
}

/// Steps the plants in the leading `Some` slots by `steps` physics steps under `commands`, in
/// lockstep.
#[inline(always)]
fn run_lanes<const L: usize>(slots: &mut [Option<&mut Plant>; L], commands: &[f64; L], steps: u32) {
    let n = slots.iter().take_while(|p| p.is_some()).count();
    assert!(n >= 1, "no plant to step");
    let plants = &mut slots[..n];
    let mut lanes = Lanes::<L> {
        constants: ServoStepLanes::new(),
        law: LawLanes::new(),
        slack: [0.0; L],
        servo: ServoLanes::new(),
        node: NodeLanes::new(),
        work: WorkLanes::new(),
        alpha: [0.0; L],
        filtered: [0.0; L],
    };
    // Lanes beyond the plants repeat the last plant; their results are dropped.
    for i in 0..L {
        lanes.load(i, plants[i.min(n - 1)].as_deref().expect("leading slots"));
    }
    let mut delayed = [[0.0; L]; CHUNK];
    let mut distal = [[0.0; L]; CHUNK];
    let mut left = steps as usize;
    while left > 0 {
        let m = left.min(CHUNK);
        // Plant by plant in the inner loop, so that their independent chains overlap.
        for row in delayed.iter_mut().take(m) {
            for (i, plant) in plants.iter_mut().flatten().enumerate() {
                row[i] = plant.command_delay.push(commands[i]);
            }
        }
        for (i, plant) in plants.iter_mut().flatten().enumerate() {
            plant.command = commands[i];
            plant.delayed_command = delayed[m - 1][i];
        }
        for row in delayed.iter_mut().take(m) {
            for i in n..L {
                row[i] = row[n - 1];
            }
        }
        for (u, d) in delayed.iter().zip(distal.iter_mut()).take(m) {
            lanes.step(u, d);
        }
        // All the delays first, then all the filtering: a vector load of a row just written
        // lane by lane would wait for the stores to drain.
        for row in distal.iter_mut().take(m) {
            for (i, plant) in plants.iter_mut().flatten().enumerate() {
                row[i] = plant.force_sensor.delay(row[i]);
            }
            for i in n..L {
                row[i] = row[n - 1];
            }
        }
        for row in distal.iter().take(m) {
            lanes.filter(row);
        }
        left -= m;
    }
    for (i, plant) in plants.iter_mut().flatten().enumerate() {
        lanes.store(i, plant);
    }
}
