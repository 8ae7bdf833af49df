//! Learned policies in Rust: the deterministic actor of a stable-baselines3 `MlpPolicy`
//! (PPO's mean action, SAC's squashed mean, TD3's actor), exported by `agents.export`, run
//! without Python or torch.
//!
//! The forward pass follows torch's float32 network: each layer's sums are accumulated in
//! float64 and rounded to float32, as are the activations, so the actions agree with torch's
//! to about one float32 rounding per layer. Observations are normalised first as SB3's
//! `VecNormalize` does (float64, clipped), then rounded to float32, as SB3 hands them to torch.
//! Nothing is allocated per call once the scratch rows have grown to the widest layer.

use crate::error::{Error, Result};

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Tanh,
    Relu,
}

impl Activation {
    /// From its name (`identity`, `tanh`, `relu`).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "identity" => Ok(Self::Identity),
            "tanh" => Ok(Self::Tanh),
            "relu" => Ok(Self::Relu),
            other => Err(Error::Unknown {
                kind: "activation",
                name: other.to_string(),
                allowed: "identity, tanh, relu".into(),
            }),
        }
    }

    #[inline]
    fn apply(self, x: f32) -> f32 {
        match self {
            Self::Identity => x,
            Self::Tanh => x.tanh(),
            Self::Relu => x.max(0.0),
        }
    }
}

/// A dense layer `y = act(W x + b)`, `W` row-major (`outputs × inputs`).
#[derive(Debug, Clone)]
pub struct Layer {
    weight: Vec<f32>,
    bias: Vec<f32>,
    inputs: usize,
    activation: Activation,
}

impl Layer {
    /// A layer of `outputs × inputs` weights (row-major) and `outputs` biases.
    pub fn new(
        weight: Vec<f32>,
        inputs: usize,
        bias: Vec<f32>,
        activation: Activation,
    ) -> Result<Self> {
        if inputs == 0 || bias.is_empty() || weight.len() != inputs * bias.len() {
            return Err(Error::invalid(
                "layer",
                format!(
                    "{} weights do not make {} outputs of {inputs} inputs",
                    weight.len(),
                    bias.len()
                ),
            ));
        }
        if let Some(i) = weight.iter().chain(&bias).position(|w| !w.is_finite()) {
            return Err(Error::invalid(
                "layer",
                format!("parameter {i} is not finite"),
            ));
        }
        Ok(Self {
            weight,
            bias,
            inputs,
            activation,
        })
    }

    fn outputs(&self) -> usize {
        self.bias.len()
    }

    fn forward(&self, x: &[f32], y: &mut [f32]) {
        for (o, (row, b)) in self
            .weight
            .chunks_exact(self.inputs)
            .zip(&self.bias)
            .enumerate()
        {
            y[o] = self.activation.apply((dot(row, x) + f64::from(*b)) as f32);
        }
    }
}

/// `Σ w·x` in float64, over eight independent sums (which the compiler vectorises).
#[inline]
fn dot(w: &[f32], x: &[f32]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0f64; LANES];
    let (wc, xc) = (w.chunks_exact(LANES), x.chunks_exact(LANES));
    let (wr, xr) = (wc.remainder(), xc.remainder());
    for (a, b) in wc.zip(xc) {
        for k in 0..LANES {
            acc[k] += f64::from(a[k]) * f64::from(b[k]);
        }
    }
    let tail: f64 = wr
        .iter()
        .zip(xr)
        .map(|(&a, &b)| f64::from(a) * f64::from(b))
        .sum();
    acc.iter().sum::<f64>() + tail
}

/// SB3's `VecNormalize` of observations: `clip((obs − mean)/√(var + ε), ±clip)`.
#[derive(Debug, Clone)]
pub struct Normalizer {
    mean: Vec<f64>,
    scale: Vec<f64>,
    clip: f64,
}

impl Normalizer {
    /// From the running mean and variance, `epsilon` and the clip bound.
    pub fn new(mean: Vec<f64>, var: Vec<f64>, epsilon: f64, clip: f64) -> Result<Self> {
        if mean.len() != var.len() || mean.is_empty() {
            return Err(Error::invalid(
                "normalizer",
                format!(
                    "mean and var need the same length, got {} and {}",
                    mean.len(),
                    var.len()
                ),
            ));
        }
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(clip)
            || !(positive(epsilon) || epsilon == 0.0)
            || !var.iter().all(|v| positive(v + epsilon))
        {
            return Err(Error::invalid(
                "normalizer",
                "needs clip > 0, epsilon >= 0 and var + epsilon > 0",
            ));
        }
        let scale = var.iter().map(|v| (v + epsilon).sqrt()).collect();
        Ok(Self { mean, scale, clip })
    }
}

/// How the network's output becomes the action in [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Squash {
    /// Clipped to [−1, 1] (PPO's Gaussian mean; TD3's actor, whose last layer is a tanh).
    Clip,
    /// `tanh`, then clipped (SAC's squashed mean).
    Tanh,
}

/// The deterministic actor of an exported policy.
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Layer>,
    normalizer: Option<Normalizer>,
    squash: Squash,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Mlp {
    /// The actor of `layers` (each taking the last one's outputs), with an optional normaliser.
    pub fn new(layers: Vec<Layer>, normalizer: Option<Normalizer>, squash: Squash) -> Result<Self> {
        let Some(first) = layers.first() else {
            return Err(Error::invalid("layers", "needs at least one layer"));
        };
        for (i, pair) in layers.windows(2).enumerate() {
            if pair[1].inputs != pair[0].outputs() {
                return Err(Error::invalid(
                    format!("layers[{}]", i + 1),
                    format!(
                        "takes {} inputs but layers[{i}] gives {}",
                        pair[1].inputs,
                        pair[0].outputs()
                    ),
                ));
            }
        }
        if let Some(n) = &normalizer {
            if n.mean.len() != first.inputs {
                return Err(Error::invalid(
                    "normalizer",
                    format!(
                        "normalises {} entries but the network takes {}",
                        n.mean.len(),
                        first.inputs
                    ),
                ));
            }
        }
        let width = layers
            .iter()
            .map(Layer::outputs)
            .chain([first.inputs])
            .max()
            .unwrap_or(1);
        Ok(Self {
            layers,
            normalizer,
            squash,
            a: vec![0.0; width],
            b: vec![0.0; width],
        })
    }

    /// Observation length.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }

    /// Action length.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs()
    }

    /// The actions of one observation (lengths checked by the caller).
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let n = self.inputs();
        match &self.normalizer {
            Some(norm) => {
                for (k, &o) in obs[..n].iter().enumerate() {
                    let z = (f64::from(o) - norm.mean[k]) / norm.scale[k];
                    self.a[k] = z.clamp(-norm.clip, norm.clip) as f32;
                }
            }
            None => self.a[..n].copy_from_slice(&obs[..n]),
        }
        let (mut x, mut y) = (&mut self.a, &mut self.b);
        let mut width = n;
        for layer in &self.layers {
            layer.forward(&x[..width], &mut y[..layer.outputs()]);
            width = layer.outputs();
            std::mem::swap(&mut x, &mut y);
        }
        for (out, &v) in action.iter_mut().zip(&x[..width]) {
            let v = match self.squash {
                Squash::Clip => v,
                Squash::Tanh => v.tanh(),
            };
            *out = v.clamp(-1.0, 1.0);
        }
    }

    /// The actions of a batch of observations (`obs`: rows of [`Mlp::inputs`], `actions`: rows
    /// of [`Mlp::outputs`]).
    pub fn act_batch(&mut self, obs: &[f32], actions: &mut [f32]) -> Result<()> {
        let (n, m) = (self.inputs(), self.outputs());
        if !obs.len().is_multiple_of(n) || actions.len() != obs.len() / n * m {
            return Err(Error::invalid(
                "obs",
                format!(
                    "needs rows of {n} observations and {m} actions each, got {} and {}",
                    obs.len(),
                    actions.len()
                ),
            ));
        }
        for (row, out) in obs.chunks_exact(n).zip(actions.chunks_exact_mut(m)) {
            self.act(row, out);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_two_layer_network_computes_by_hand() {
        let hidden = Layer::new(
            vec![1.0, 0.0, 0.0, -1.0],
            2,
            vec![0.0, 0.5],
            Activation::Relu,
        );
        let out = Layer::new(vec![2.0, 3.0], 2, vec![0.1], Activation::Identity);
        let mut mlp = Mlp::new(vec![hidden.unwrap(), out.unwrap()], None, Squash::Clip).unwrap();
        let mut a = [0.0];
        mlp.act(&[0.2, 0.1], &mut a);
        // relu(0.2) = 0.2, relu(-0.1 + 0.5) = 0.4: 2·0.2 + 3·0.4 + 0.1 = 1.7, clipped to 1.
        assert_eq!(a[0], 1.0);
        mlp.act(&[0.05, 0.45], &mut a);
        assert!((a[0] - (0.1 + 0.1 + 0.15)).abs() < 1e-6);
    }

    #[test]
    fn shapes_that_do_not_chain_are_refused() {
        let l1 = Layer::new(vec![1.0; 6], 2, vec![0.0; 3], Activation::Tanh).unwrap();
        let l2 = Layer::new(vec![1.0; 2], 2, vec![0.0], Activation::Identity).unwrap();
        assert!(Mlp::new(vec![l1, l2], None, Squash::Clip).is_err());
        assert!(Layer::new(vec![1.0; 5], 2, vec![0.0; 3], Activation::Tanh).is_err());
        assert!(Activation::parse("gelu").is_err());
    }
}
