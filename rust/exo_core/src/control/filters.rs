//! Discrete filters for the controllers: Tustin (bilinear) discretisation of a rational transfer
//! function and its direct-form-II-transposed realisation, plus a filtered derivative.

use nalgebra::Complex;

/// Highest filter order supported.
pub const MAX_ORDER: usize = 4;

/// A rational transfer function in `s`, coefficients in ascending powers:
/// `(n₀ + n₁ s + …) / (d₀ + d₁ s + …)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
}

impl TransferFunction {
    /// Frequency response at `w` rad/s.
    pub fn response(&self, w: f64) -> Complex<f64> {
        let s = Complex::new(0.0, w);
        let eval = |c: &[f64]| {
            c.iter()
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, &k| acc * s + k)
        };
        eval(&self.num) / eval(&self.den)
    }

    /// Product of two transfer functions.
    pub fn times(&self, other: &Self) -> Self {
        Self {
            num: poly_mul(&self.num, &other.num),
            den: poly_mul(&self.den, &other.den),
        }
    }
}

/// Product of two polynomials (ascending coefficients).
pub fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// `(1 + τ s)^m`, ascending coefficients.
pub fn lag_power(tau: f64, m: usize) -> Vec<f64> {
    (0..m).fold(vec![1.0], |acc, _| poly_mul(&acc, &[1.0, tau]))
}

/// A discrete IIR filter `b(z⁻¹)/a(z⁻¹)` with `a₀ = 1`, realised in direct form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iir {
    b: [f64; MAX_ORDER + 1],
    a: [f64; MAX_ORDER + 1],
    state: [f64; MAX_ORDER],
    order: usize,
}

impl Iir {
    /// Tustin discretisation of a proper `tf` with sample time `dt`.
    ///
    /// Substituting `s = (2/dt)(1 − z⁻¹)/(1 + z⁻¹)` and clearing `(1 + z⁻¹)^n` gives each
    /// `sᵏ` as `(2/dt)ᵏ (1 − z⁻¹)ᵏ (1 + z⁻¹)ⁿ⁻ᵏ`.
    ///
    /// # Panics
    /// If `tf` is improper or of order above [`MAX_ORDER`] (callers build their filters from
    /// validated settings).
    pub fn tustin(tf: &TransferFunction, dt: f64) -> Self {
        let n = tf.den.len() - 1;
        assert!(
            tf.num.len() <= tf.den.len() && n <= MAX_ORDER,
            "proper, order ≤ 4"
        );
        let k = 2.0 / dt;
        let map = |coeffs: &[f64]| {
            let mut out = vec![0.0; n + 1];
            for (power, &c) in coeffs.iter().enumerate() {
                let mut term = vec![c * k.powi(power as i32)];
                for _ in 0..power {
                    term = poly_mul(&term, &[1.0, -1.0]);
                }
                for _ in power..n {
                    term = poly_mul(&term, &[1.0, 1.0]);
                }
                for (o, t) in out.iter_mut().zip(term) {
                    *o += t;
                }
            }
            out
        };
        let (num, den) = (map(&tf.num), map(&tf.den));
        let mut f = Self {
            b: [0.0; MAX_ORDER + 1],
            a: [0.0; MAX_ORDER + 1],
            state: [0.0; MAX_ORDER],
            order: n,
        };
        for i in 0..=n {
            f.b[i] = num[i] / den[0];
            f.a[i] = den[i] / den[0];
        }
        f
    }

    /// Clears the state to the steady state of a constant input `x` (zero for `x = 0`).
    pub fn reset_to(&mut self, x: f64) {
        self.state = [0.0; MAX_ORDER];
        if x == 0.0 || self.order == 0 {
            return;
        }
        let gain =
            self.b[..=self.order].iter().sum::<f64>() / self.a[..=self.order].iter().sum::<f64>();
        let y = gain * x;
        // Steady state of the transposed form: s_i = Σ_{j ≥ i} (b_j x − a_j y).
        for i in (1..=self.order).rev() {
            let next = if i < self.order { self.state[i] } else { 0.0 };
            self.state[i - 1] = self.b[i] * x - self.a[i] * y + next;
        }
    }

    /// Filters one sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let n = self.order;
        if n == 0 {
            return self.b[0] * x;
        }
        let y = self.b[0] * x + self.state[0];
        for i in 1..n {
            self.state[i - 1] = self.b[i] * x - self.a[i] * y + self.state[i];
        }
        self.state[n - 1] = self.b[n] * x - self.a[n] * y;
        y
    }
}

/// A first-order filtered derivative `s / (τ s + 1)` (backward Euler, robust for any τ ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilteredDerivative {
    tau: f64,
    dt: f64,
    last: Option<f64>,
    value: f64,
}

impl FilteredDerivative {
    /// Time constant `tau` (s) at sample time `dt` (s).
    pub fn new(tau: f64, dt: f64) -> Self {
        Self {
            tau,
            dt,
            last: None,
            value: 0.0,
        }
    }

    /// Forgets the signal's history.
    pub fn reset(&mut self) {
        self.last = None;
        self.value = 0.0;
    }

    /// Feeds a sample; returns the filtered derivative (zero on the first sample).
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if let Some(last) = self.last {
            self.value = (self.tau * self.value + (x - last)) / (self.tau + self.dt);
        }
        self.last = Some(x);
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn tustin_matches_the_continuous_response_at_low_frequency() {
        let tau = 0.005;
        let tf = TransferFunction {
            num: vec![1.0],
            den: lag_power(tau, 2),
        };
        let dt = 1e-3;
        let f = Iir::tustin(&tf, dt);
        // Discrete response at e^{jωT} vs continuous at the prewarped frequency.
        for w in [10.0, 50.0, 200.0] {
            let z = Complex::new(0.0, w * dt).exp();
            let zi = z.inv();
            let eval = |c: &[f64]| {
                c.iter()
                    .rev()
                    .fold(Complex::new(0.0, 0.0), |acc, &k| acc * zi + k)
            };
            let hd = eval(&f.b[..=2]) / eval(&f.a[..=2]);
            let warped = 2.0 / dt * (w * dt / 2.0).tan();
            let hc = tf.response(warped);
            assert_relative_eq!(hd.re, hc.re, epsilon = 1e-9);
            assert_relative_eq!(hd.im, hc.im, epsilon = 1e-9);
        }
    }

    #[test]
    fn filters_converge_to_their_dc_gain_and_reset_to_steady_state() {
        let tf = TransferFunction {
            num: vec![23520.0, 198.1, 1.0],
            den: poly_mul(&[23490.0], &lag_power(0.004, 2)),
        };
        let mut f = Iir::tustin(&tf, 1e-3);
        let mut y = 0.0;
        for _ in 0..5000 {
            y = f.step(2.0);
        }
        assert_relative_eq!(y, 2.0 * 23520.0 / 23490.0, max_relative = 1e-9);
        let mut g = Iir::tustin(&tf, 1e-3);
        g.reset_to(2.0);
        assert_relative_eq!(g.step(2.0), y, max_relative = 1e-9);
    }

    #[test]
    fn filtered_derivative_of_a_ramp() {
        let mut d = FilteredDerivative::new(0.002, 1e-3);
        let mut v = 0.0;
        for k in 0..200 {
            v = d.step(3.0 * k as f64 * 1e-3);
        }
        assert_relative_eq!(v, 3.0, max_relative = 1e-9);
    }
}
