//! Pre-tensioning at reset, as on the rig: the slack is taken up and the motor turns slowly
//! until the force reading exceeds the pre-tension force (see [`super::Pretension`]).

use super::ForceEnv;
use crate::error::Result;
use crate::interrupt::Poll;
use crate::sensors::Encoder;

impl ForceEnv {
    /// Runs the configured pre-tensioning (or one period at rest without); returns the
    /// output-shaft command it ended with (rad/s). Interruptible (see [`crate::interrupt`]).
    pub(super) fn pretension(&mut self) -> Result<f64> {
        let params = self.params;
        let Some(pt) = self.config.pretension.clone() else {
            self.encoder = Encoder::new(&params, self.plant.servo.angle);
            self.control_period(0.0);
            return Ok(0.0);
        };
        let speed = pt.speed();
        self.plant.start_taut(speed);
        // The reading can trigger once bias, noise and quantisation can lift it above the
        // threshold; up to 4σ below that the loading is quasi-static.
        let jump =
            pt.force - params.force_bias - 4.0 * params.force_noise - params.force_resolution - 0.1;
        if pt.fast_forward && jump > 0.0 {
            self.plant.set_mu_theta(self.bend_now());
            self.plant.preload(speed, jump);
        }
        self.latency.reset(params.command_latency as usize, speed);
        self.encoder = Encoder::new(&params, self.plant.servo.angle);
        // At least one period, so that the sensors have been read once.
        let periods = ((pt.timeout / self.config.control_dt).ceil() as u64).max(1);
        let mut poll = Poll::new();
        for _ in 0..periods {
            poll.check()?;
            self.control_period(speed);
            if self.info.force_measured > pt.force {
                break;
            }
        }
        Ok(speed)
    }
}
