//! Learned policies in Rust: the deterministic actor of a stable-baselines3 `MlpPolicy`
//! (PPO's mean action, SAC's squashed mean, TD3's actor), exported by `agents.export`, run
//! without Python or torch.
//!
//! The forward pass is torch's float32 network: a batch of observations goes through each layer
//! as one float32 matrix product (nalgebra's, blocked and vectorised like a BLAS), so the
//! actions agree with torch's to a few float32 roundings. Observations are normalised first as
//! SB3's `VecNormalize` does (float64, clipped), then rounded to float32, as SB3 hands them to
//! torch. Nothing is allocated per call while the batch size stays the same.

use nalgebra::{DMatrix, DVector};

use crate::control::BatchPolicy;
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
}

/// `tanh` in float32 as a rational function (Eigen's, the one TensorFlow's CPU kernels use):
/// within 4·10⁻⁷ of the exact value everywhere, branch-free, so that a layer's activations
/// vectorise.
#[inline]
fn tanh(x: f32) -> f32 {
    const A: [f32; 7] = [
        4.893_524_6e-3,
        6.372_619e-4,
        1.485_722_4e-5,
        5.122_297e-8,
        -8.604_672e-11,
        2.000_188e-13,
        -2.760_768_5e-16,
    ];
    const B: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347e-4, 1.198_258_4e-6];
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let mut p = A[6];
    for &a in A[..6].iter().rev() {
        p = x2 * p + a;
    }
    let mut q = B[3];
    for &b in B[..3].iter().rev() {
        q = x2 * q + b;
    }
    x * p / q
}

/// `tanh` of every entry, in place: 8 lanes at a time where the processor has AVX2 (the same
/// operations in the same order as [`tanh`], so the same values), 4 otherwise.
fn tanh_slice(values: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            unsafe { tanh_slice_avx2(values) };
            return;
        }
    }
    values.iter_mut().for_each(|v| *v = tanh(*v));
}

/// [`tanh_slice`] compiled for AVX2 (no FMA, so that each operation rounds as in [`tanh`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tanh_slice_avx2(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = tanh(*v));
}

/// A dense layer `y = act(W x + b)`.
#[derive(Debug, Clone)]
pub struct Layer {
    weight: DMatrix<f32>,
    bias: DVector<f32>,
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
            weight: DMatrix::from_row_slice(bias.len(), inputs, &weight),
            bias: DVector::from_vec(bias),
            activation,
        })
    }

    fn inputs(&self) -> usize {
        self.weight.ncols()
    }

    fn outputs(&self) -> usize {
        self.weight.nrows()
    }

    /// `y = act(W x + b)` for every column of `x`.
    fn forward(&self, x: &DMatrix<f32>, y: &mut DMatrix<f32>) {
        y.gemm(1.0, &self.weight, x, 0.0);
        let bias = self.bias.as_slice();
        let rows = bias.len();
        for column in y.as_mut_slice().chunks_exact_mut(rows) {
            for (v, b) in column.iter_mut().zip(bias) {
                *v += b;
            }
        }
        match self.activation {
            Activation::Identity => {}
            Activation::Relu => y.as_mut_slice().iter_mut().for_each(|v| *v = v.max(0.0)),
            Activation::Tanh => tanh_slice(y.as_mut_slice()),
        }
    }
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
    /// `tanh`, then clipped (SAC's squashed mean; PPO's mean under gSDE with `squash_output`).
    Tanh,
}

impl Squash {
    /// From its name in an export's manifest (`clip`, `tanh`).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "clip" => Ok(Self::Clip),
            "tanh" => Ok(Self::Tanh),
            other => Err(Error::Unknown {
                kind: "squash",
                name: other.to_string(),
                allowed: "clip, tanh".into(),
            }),
        }
    }
}

/// The deterministic actor of an exported policy.
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Layer>,
    normalizer: Option<Normalizer>,
    squash: Squash,
    /// The bound on the network's output before the squash (SAC's `clip_mean` under gSDE, a
    /// `Hardtanh` after its mean layer), if any.
    mean_clip: Option<f32>,
    /// The batch's observations (one per column) and each layer's outputs, kept between calls.
    input: DMatrix<f32>,
    outputs: Vec<DMatrix<f32>>,
    /// A batch's shares as a [`BatchPolicy`]: one per thread for a large batch (see
    /// [`PARALLEL_ROWS`]), one otherwise.
    shards: Vec<Shard>,
}

impl Mlp {
    /// The actor of `layers` (each taking the last one's outputs), with an optional normaliser.
    pub fn new(layers: Vec<Layer>, normalizer: Option<Normalizer>, squash: Squash) -> Result<Self> {
        let Some(first) = layers.first() else {
            return Err(Error::invalid("layers", "needs at least one layer"));
        };
        for (i, pair) in layers.windows(2).enumerate() {
            if pair[1].inputs() != pair[0].outputs() {
                return Err(Error::invalid(
                    format!("layers[{}]", i + 1),
                    format!(
                        "takes {} inputs but layers[{i}] gives {}",
                        pair[1].inputs(),
                        pair[0].outputs()
                    ),
                ));
            }
        }
        if let Some(n) = &normalizer {
            if n.mean.len() != first.inputs() {
                return Err(Error::invalid(
                    "normalizer",
                    format!(
                        "normalises {} entries but the network takes {}",
                        n.mean.len(),
                        first.inputs()
                    ),
                ));
            }
        }
        let input = DMatrix::zeros(first.inputs(), 0);
        let outputs = layers
            .iter()
            .map(|l| DMatrix::zeros(l.outputs(), 0))
            .collect();
        Ok(Self {
            layers,
            normalizer,
            squash,
            mean_clip: None,
            input,
            outputs,
            shards: Vec::new(),
        })
    }

    /// The same actor with its output bounded to ±`bound` before the squash (SAC's
    /// `clip_mean`), `bound` in 1e-6 – 1e6.
    pub fn with_mean_clip(mut self, bound: f64) -> Result<Self> {
        crate::error::check_range("mean_clip", bound, 1.0e-6, 1.0e6)?;
        self.mean_clip = Some(bound as f32);
        self.shards.clear();
        Ok(self)
    }

    /// Observation length.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    /// Action length.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs()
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
        let rows = obs.len() / n;
        if self.input.ncols() != rows {
            self.input = DMatrix::zeros(n, rows);
            for (out, layer) in self.outputs.iter_mut().zip(&self.layers) {
                *out = DMatrix::zeros(layer.outputs(), rows);
            }
        }
        // A row of observations is a column of the (column-major) input.
        let input = self.input.as_mut_slice();
        match &self.normalizer {
            Some(norm) => {
                for (k, (x, &o)) in input.iter_mut().zip(obs).enumerate() {
                    let j = k % n;
                    let z = (f64::from(o) - norm.mean[j]) / norm.scale[j];
                    *x = z.clamp(-norm.clip, norm.clip) as f32;
                }
            }
            None => input.copy_from_slice(obs),
        }
        for i in 0..self.layers.len() {
            let (before, rest) = self.outputs.split_at_mut(i);
            let x = before.last().unwrap_or(&self.input);
            self.layers[i].forward(x, &mut rest[0]);
        }
        // The last output's columns are the rows of the actions.
        let last = self.outputs[self.outputs.len() - 1].as_slice();
        for (out, &v) in actions.iter_mut().zip(last) {
            let v = match self.mean_clip {
                Some(c) => v.clamp(-c, c),
                None => v,
            };
            let v = match self.squash {
                Squash::Clip => v,
                Squash::Tanh => tanh(v),
            };
            *out = v.clamp(-1.0, 1.0);
        }
        Ok(())
    }
}

/// A share of a large batch's rows, with its own copy of the network's buffers.
#[derive(Debug, Clone)]
struct Shard {
    mlp: Mlp,
    rows: std::ops::Range<usize>,
    actions: Vec<f32>,
}

/// Batches of at least this many rows are shared out over the threads of the pool, a
/// contiguous share each (a row's action does not depend on the others in the batch, so the
/// actions are those of one call on the whole batch).
pub const PARALLEL_ROWS: usize = 128;

/// An exported actor steps a batch of environments with one action each (its episodes carry no
/// state, so a new episode changes nothing). The actions are the float32 ones `act_batch` gives,
/// widened, as a Python policy hands them to the environment.
impl BatchPolicy for Mlp {
    fn act(&mut self, obs: &[f32], _starts: &[bool], actions: &mut [f64]) -> Result<()> {
        if self.outputs() != 1 {
            return Err(Error::invalid(
                "policy",
                format!("gives {} actions, an environment takes 1", self.outputs()),
            ));
        }
        let n = actions.len();
        // One share below the threshold: the calling thread runs it alone.
        let threads = if n < PARALLEL_ROWS {
            1
        } else {
            rayon::current_num_threads().max(1)
        };
        let dim = self.inputs();
        if obs.len() != n * dim {
            return Err(Error::invalid(
                "obs",
                format!(
                    "needs rows of {dim} observations for {n} actions, got {}",
                    obs.len()
                ),
            ));
        }
        let mut shards = std::mem::take(&mut self.shards);
        let share = n.div_ceil(threads).max(1);
        let count = n.div_ceil(share);
        if shards.len() != count || shards.last().is_none_or(|s| s.rows.end != n) {
            let template = self.clone_without_shards();
            shards = (0..count)
                .map(|i| Shard {
                    mlp: template.clone(),
                    rows: i * share..((i + 1) * share).min(n),
                    actions: Vec::new(),
                })
                .collect();
        }
        let out = crate::scheduler::for_each_chunk(
            (crate::scheduler::Rows::new(&mut shards, count)?,),
            1,
            crate::scheduler::Workers::CallerAndPool,
            |_, (shard,)| {
                let s = &mut shard[0];
                s.actions.resize(s.rows.len(), 0.0);
                s.mlp
                    .act_batch(&obs[s.rows.start * dim..s.rows.end * dim], &mut s.actions)
            },
        );
        for s in &shards {
            for (a, &v) in actions[s.rows.clone()].iter_mut().zip(&s.actions) {
                *a = f64::from(v);
            }
        }
        self.shards = shards;
        out
    }
}

impl Mlp {
    /// A copy of the network and its buffers, without the shards' copies.
    fn clone_without_shards(&self) -> Mlp {
        Mlp {
            layers: self.layers.clone(),
            normalizer: self.normalizer.clone(),
            squash: self.squash,
            mean_clip: self.mean_clip,
            input: self.input.clone(),
            outputs: self.outputs.clone(),
            shards: Vec::new(),
        }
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
        let mut a = [0.0; 2];
        mlp.act_batch(&[0.2, 0.1, 0.05, 0.45], &mut a).unwrap();
        // relu(0.2) = 0.2, relu(-0.1 + 0.5) = 0.4: 2·0.2 + 3·0.4 + 0.1 = 1.7, clipped to 1;
        // relu(0.05) = 0.05, relu(-0.45 + 0.5) = 0.05: 0.1 + 0.15 + 0.1.
        assert_eq!(a[0], 1.0);
        assert!((a[1] - (0.1 + 0.15 + 0.1)).abs() < 1e-6);
        assert!(mlp.act_batch(&[0.0; 3], &mut a).is_err());
    }

    #[test]
    fn the_rational_tanh_is_within_4e_7_of_the_exact_one() {
        for i in -120_000..=120_000 {
            let x = i as f64 * 1e-4;
            let err = (f64::from(tanh(x as f32)) - x.tanh()).abs();
            assert!(err < 4e-7, "tanh({x}) is off by {err}");
        }
    }

    #[test]
    fn shapes_that_do_not_chain_are_refused() {
        let l1 = Layer::new(vec![1.0; 6], 2, vec![0.0; 3], Activation::Tanh).unwrap();
        let l2 = Layer::new(vec![1.0; 2], 2, vec![0.0], Activation::Identity).unwrap();
        assert!(Mlp::new(vec![l1, l2], None, Squash::Clip).is_err());
        assert!(Layer::new(vec![1.0; 5], 2, vec![0.0; 3], Activation::Tanh).is_err());
        assert!(Activation::parse("gelu").is_err());
        assert!(Squash::parse("sigmoid").is_err());
        assert_eq!(Squash::parse("tanh").unwrap(), Squash::Tanh);
    }

    #[test]
    fn the_mean_clip_bounds_the_output_before_the_tanh() {
        // SAC under gSDE: tanh(clamp(x, -c, c)), so an output of 5 gives tanh(2), not tanh(5).
        let layer = || Layer::new(vec![1.0], 1, vec![0.0], Activation::Identity).unwrap();
        let mut clipped = Mlp::new(vec![layer()], None, Squash::Tanh)
            .unwrap()
            .with_mean_clip(2.0)
            .unwrap();
        let mut a = [0.0; 3];
        clipped.act_batch(&[5.0, -5.0, 0.5], &mut a).unwrap();
        for (got, want) in a
            .iter()
            .zip([2.0f64.tanh(), -(2.0f64.tanh()), 0.5f64.tanh()])
        {
            assert!(
                (f64::from(*got) - want).abs() < 1e-6,
                "{got} against {want}"
            );
        }
        let plain = Mlp::new(vec![layer()], None, Squash::Tanh).unwrap();
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = plain.clone().with_mean_clip(bad).unwrap_err().to_string();
            assert!(err.contains("mean_clip"), "{err}");
        }
    }
}
