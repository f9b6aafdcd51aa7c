//! The multilayer perceptron: parameters in one contiguous `f32` buffer,
//! a batched forward pass that keeps what backprop needs, hand-derived
//! backprop, and an allocation-free single-observation forward pass.
//!
//! Each hidden layer is `Linear → [LayerNorm] → activation`; the last layer
//! is a plain `Linear`. The parameters are named as in the equivalent
//! `torch.nn.Sequential` (`net.{i}.weight`, `net.{i}.bias`, counting the
//! activation modules too), `Linear` weights stored `[out, in]` as PyTorch
//! stores them, so a PyTorch state dict reads the safetensors file directly.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::linalg::{gemv_bias, matmul, Mat, PackedWeight};
use crate::{Error, Result};

/// `LayerNorm`'s epsilon (PyTorch's default).
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// The hidden-layer nonlinearity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `max(x, 0)`.
    #[default]
    Relu,
    /// GELU, tanh approximation: `0.5 x (1 + tanh(√(2/π) (x + 0.044715 x³)))`
    /// (PyTorch's `GELU(approximate="tanh")`).
    Gelu,
    /// `tanh(x)`.
    Tanh,
}

impl Activation {
    /// The PyTorch module name (for the safetensors metadata).
    pub fn torch_name(self) -> &'static str {
        match self {
            Activation::Relu => "ReLU",
            Activation::Gelu => "GELU(approximate='tanh')",
            Activation::Tanh => "Tanh",
        }
    }
}

/// The shape of an MLP.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Input width (the observation feature count).
    pub input_dim: usize,
    /// Width of each hidden layer, input side first (may be empty: a linear model).
    pub hidden: Vec<usize>,
    /// Output width (chunk length × 7 for a policy).
    pub output_dim: usize,
    /// Hidden-layer nonlinearity.
    pub activation: Activation,
    /// Whether each hidden layer has a `LayerNorm` (with affine parameters)
    /// between its `Linear` and its activation.
    pub layer_norm: bool,
}

impl MlpConfig {
    /// Check that every width is at least 1.
    pub fn validate(&self) -> Result<()> {
        if self.input_dim == 0 || self.output_dim == 0 || self.hidden.contains(&0) {
            return Err(Error::invalid(
                "hidden",
                format!(
                    "{} -> {:?} -> {}",
                    self.input_dim, self.hidden, self.output_dim
                ),
                "every layer width must be at least 1",
            ));
        }
        Ok(())
    }
}

/// Where one named parameter tensor lives in the flat buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorInfo {
    /// Name, as in the equivalent `torch.nn.Sequential` state dict.
    pub name: String,
    /// Shape (`[out, in]` for a `Linear` weight, `[n]` otherwise).
    pub shape: Vec<usize>,
    /// Offset into [`Mlp::params`].
    pub offset: usize,
    /// Whether AdamW's decoupled weight decay applies (Linear weights only).
    pub decay: bool,
}

impl TensorInfo {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True for a tensor without elements (never produced by [`Mlp`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The element range in the flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

#[derive(Clone, Copy, Debug)]
struct LinearAt {
    w: usize,
    b: usize,
    n_in: usize,
    n_out: usize,
}

impl LinearAt {
    /// The weight, `n_out × n_in` row-major, in the parameters `p`.
    fn weight<'p>(&self, p: &'p [f32]) -> &'p [f32] {
        &p[self.w..self.w + self.n_in * self.n_out]
    }

    /// `z = bias + input Wᵀ` for `rows` inputs.
    fn forward(&self, p: &[f32], input: &[f32], rows: usize, z: &mut [f32]) {
        fill_rows(z, &p[self.b..self.b + self.n_out]);
        let w = Mat::transposed(self.weight(p), self.n_in);
        matmul(
            rows,
            self.n_in,
            self.n_out,
            Mat::rows(input, self.n_in),
            w,
            z,
            true,
        );
    }

    /// The weight and bias gradients (`dW = dyᵀ input`, `db` = column sums
    /// of `dy`) into their places in `grad`, overwritten.
    fn param_grad(&self, dy: &[f32], input: &[f32], rows: usize, grad: &mut [f32]) {
        let (n_in, n_out) = (self.n_in, self.n_out);
        let dw = &mut grad[self.w..self.w + n_in * n_out];
        let x = Mat::rows(input, n_in);
        matmul(n_out, rows, n_in, Mat::transposed(dy, n_out), x, dw, false);
        col_sums(dy, n_out, &mut grad[self.b..self.b + n_out]);
    }

    /// The input gradient `dx = dy W`, overwritten.
    fn input_grad(&self, p: &[f32], dy: &[f32], rows: usize, dx: &mut [f32]) {
        let w = Mat::rows(self.weight(p), self.n_in);
        matmul(
            rows,
            self.n_out,
            self.n_in,
            Mat::rows(dy, self.n_out),
            w,
            dx,
            false,
        );
    }
}

/// The flat parameter layout being built: tensors named after the
/// equivalent `torch.nn.Sequential`'s modules (`net.<module>.<name>`).
#[derive(Default)]
struct Layout {
    tensors: Vec<TensorInfo>,
    /// Elements laid out so far.
    offset: usize,
    /// Index of the current `Sequential` module.
    module: usize,
}

impl Layout {
    /// Lay out `net.<module>.<name>` of `shape`; returns its offset.
    fn push(&mut self, name: &str, shape: Vec<usize>, decay: bool) -> usize {
        let at = self.offset;
        self.offset += shape.iter().product::<usize>();
        self.tensors.push(TensorInfo {
            name: format!("net.{}.{name}", self.module),
            shape,
            offset: at,
            decay,
        });
        at
    }

    /// Lay out a `Linear(n_in, n_out)` module (weight, then bias).
    fn linear(&mut self, n_in: usize, n_out: usize) -> LinearAt {
        let w = self.push("weight", vec![n_out, n_in], true);
        let b = self.push("bias", vec![n_out], false);
        self.module += 1;
        LinearAt { w, b, n_in, n_out }
    }
}

#[derive(Clone, Copy, Debug)]
struct HiddenAt {
    lin: LinearAt,
    /// Offsets of LayerNorm's gamma and beta.
    norm: Option<(usize, usize)>,
}

/// A multilayer perceptron with its parameters (see the module docs).
#[derive(Clone, Debug)]
pub struct Mlp {
    config: MlpConfig,
    params: Vec<f32>,
    hidden: Vec<HiddenAt>,
    out: LinearAt,
    tensors: Vec<TensorInfo>,
}

impl Mlp {
    /// A network initialised as PyTorch initialises `Linear` (weights and
    /// biases uniform in `±1/√fan_in`) and `LayerNorm` (γ = 1, β = 0), from
    /// a ChaCha8 stream seeded with `seed`.
    pub fn new(config: MlpConfig, seed: u64) -> Result<Self> {
        let mut mlp = Self::zeros(config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let lins: Vec<LinearAt> = mlp.hidden.iter().map(|h| h.lin).chain([mlp.out]).collect();
        for l in lins {
            let bound = 1.0 / (l.n_in as f32).sqrt();
            for v in &mut mlp.params[l.w..l.w + l.n_in * l.n_out] {
                *v = rng.random_range(-bound..bound);
            }
            for v in &mut mlp.params[l.b..l.b + l.n_out] {
                *v = rng.random_range(-bound..bound);
            }
        }
        for h in mlp.hidden.clone() {
            if let Some((g, _)) = h.norm {
                mlp.params[g..g + h.lin.n_out].fill(1.0);
            }
        }
        Ok(mlp)
    }

    /// A network with all parameters zero (to be filled by a loader).
    pub fn zeros(config: MlpConfig) -> Result<Self> {
        config.validate()?;
        let mut layout = Layout::default();
        let mut hidden = Vec::new();
        let mut n_in = config.input_dim;
        for &n in &config.hidden {
            let lin = layout.linear(n_in, n);
            let norm = if config.layer_norm {
                let g = layout.push("weight", vec![n], false);
                let bb = layout.push("bias", vec![n], false);
                layout.module += 1;
                Some((g, bb))
            } else {
                None
            };
            layout.module += 1; // the activation module
            hidden.push(HiddenAt { lin, norm });
            n_in = n;
        }
        let out = layout.linear(n_in, config.output_dim);
        let Layout {
            tensors, offset, ..
        } = layout;
        Ok(Self {
            config,
            params: vec![0.0; offset],
            hidden,
            out,
            tensors,
        })
    }

    /// The shape.
    pub fn config(&self) -> &MlpConfig {
        &self.config
    }

    /// All parameters, in [`Mlp::tensors`] order.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The named tensors and where they lie in [`Mlp::params`].
    pub fn tensors(&self) -> &[TensorInfo] {
        &self.tensors
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// Widest layer (input, hidden or output).
    pub(crate) fn max_width(&self) -> usize {
        self.config
            .hidden
            .iter()
            .copied()
            .chain([self.config.input_dim, self.config.output_dim])
            .max()
            .unwrap_or(1)
    }

    /// Multiply-accumulates of one forward pass per sample.
    pub fn forward_macs(&self) -> usize {
        self.hidden
            .iter()
            .map(|h| h.lin)
            .chain([self.out])
            .map(|l| l.n_in * l.n_out)
            .sum()
    }

    /// Forward pass of one input `x` into `out` with caller-owned scratch:
    /// no allocation. `scratch` holds two buffers of at least the widest
    /// hidden layer each (see [`InferenceScratch`]). [`PackedMlp`] gives
    /// the same bits faster where the CPU has AVX-512.
    pub fn forward_one(
        &self,
        x: &[f32],
        scratch: &mut InferenceScratch,
        out: &mut [f32],
    ) -> Result<()> {
        self.forward_one_with(x, scratch, out, |_, l, p, input, y| {
            gemv_bias(
                &p[l.w..l.w + l.n_in * l.n_out],
                input,
                &p[l.b..l.b + l.n_out],
                y,
            )
        })
    }

    /// [`Mlp::forward_one`] with the linear layers computed by `gemv`
    /// (called with the layer's index, hidden layers first, its place in
    /// the parameters, the parameters, the input and the output).
    fn forward_one_with(
        &self,
        x: &[f32],
        scratch: &mut InferenceScratch,
        out: &mut [f32],
        gemv: impl Fn(usize, LinearAt, &[f32], &[f32], &mut [f32]),
    ) -> Result<()> {
        if x.len() != self.config.input_dim {
            return Err(Error::shape(
                "network input",
                self.config.input_dim,
                x.len(),
            ));
        }
        if out.len() != self.config.output_dim {
            return Err(Error::shape(
                "network output",
                self.config.output_dim,
                out.len(),
            ));
        }
        let need = self.max_width();
        if scratch.a.len() < need || scratch.b.len() < need {
            scratch.a.resize(need, 0.0);
            scratch.b.resize(need, 0.0);
        }
        let p = &self.params;
        let (mut cur, mut nxt) = (&mut scratch.a, &mut scratch.b);
        let mut input: &[f32] = x;
        for (i, h) in self.hidden.iter().enumerate() {
            let l = h.lin;
            let y = &mut nxt[..l.n_out];
            gemv(i, l, p, input, y);
            if let Some((g, b)) = h.norm {
                layer_norm_row(y, &p[g..g + l.n_out], &p[b..b + l.n_out]);
            }
            activate(self.config.activation, y);
            std::mem::swap(&mut cur, &mut nxt);
            input = &cur[..l.n_out];
        }
        gemv(self.hidden.len(), self.out, p, input, out);
        Ok(())
    }

    /// Batched forward pass of `rows` inputs (`x`: `rows × input_dim`),
    /// keeping the intermediate values in `ws` for [`Mlp::backward`].
    /// Returns the outputs (`rows × output_dim`).
    pub(crate) fn forward<'w>(&self, x: &[f32], rows: usize, ws: &'w mut Workspace) -> &'w [f32] {
        self.forward_train(x, rows, ws, None)
    }

    /// [`Mlp::forward`] with dropout after every hidden activation when
    /// `dropout` is given: each hidden unit of each row is zeroed with
    /// probability `p` and the kept ones are scaled by `1 / (1 − p)` (inverted
    /// dropout, as PyTorch's `nn.Dropout` in training mode), so inference
    /// needs no rescaling. The masks are kept for [`Mlp::backward`].
    pub(crate) fn forward_train<'w>(
        &self,
        x: &[f32],
        rows: usize,
        ws: &'w mut Workspace,
        dropout: Option<Dropout>,
    ) -> &'w [f32] {
        ws.ensure(self, rows);
        let dropout = dropout.filter(|d| d.threshold() > 0);
        ws.dropout = dropout.is_some();
        let p = &self.params;
        let act = self.config.activation;
        for (i, h) in self.hidden.iter().enumerate() {
            let l = h.lin;
            let (before, after) = ws.post.split_at_mut(i);
            let input: &[f32] = if i == 0 {
                x
            } else {
                &before[i - 1][..rows * l.n_in]
            };
            let post = &mut after[0][..rows * l.n_out];
            let pre = &mut ws.pre[i][..rows * l.n_out];
            // z = bias + input Wᵀ, into `xhat` (LayerNorm) or straight into `pre`.
            let z: &mut [f32] = if h.norm.is_some() {
                &mut ws.xhat[i][..rows * l.n_out]
            } else {
                &mut *pre
            };
            l.forward(p, input, rows, z);
            if let Some((g, b)) = h.norm {
                let gamma = &p[g..g + l.n_out];
                let beta = &p[b..b + l.n_out];
                let rstd = &mut ws.rstd[i][..rows];
                let xhat = &mut ws.xhat[i][..rows * l.n_out];
                for ((xr, pr), rs) in xhat
                    .chunks_exact_mut(l.n_out)
                    .zip(pre.chunks_exact_mut(l.n_out))
                    .zip(rstd.iter_mut())
                {
                    *rs = normalize_row(xr);
                    for ((o, v), (gm, bt)) in
                        pr.iter_mut().zip(xr.iter()).zip(gamma.iter().zip(beta))
                    {
                        *o = v * gm + bt;
                    }
                }
            }
            post.copy_from_slice(pre);
            activate(act, post);
            if let Some(drop) = dropout {
                let keep = &mut ws.keep[i];
                if keep.len() < rows * l.n_out {
                    keep.resize(rows * l.n_out, 0.0);
                }
                let keep = &mut keep[..rows * l.n_out];
                drop.fill(keep, l.n_out, i);
                for (v, k) in post.iter_mut().zip(keep.iter()) {
                    *v *= k;
                }
            }
        }
        let l = self.out;
        let input: &[f32] = match self.hidden.len() {
            0 => x,
            n => &ws.post[n - 1][..rows * l.n_in],
        };
        l.forward(p, input, rows, &mut ws.out[..rows * l.n_out]);
        &ws.out[..rows * l.n_out]
    }

    /// Backprop of `dy` (`rows × output_dim`, the loss gradient with respect
    /// to the outputs of the last [`Mlp::forward`] on `x`) into `grad`
    /// (overwritten; [`Mlp::num_params`] long).
    pub(crate) fn backward(
        &self,
        x: &[f32],
        rows: usize,
        dy: &[f32],
        ws: &mut Workspace,
        grad: &mut [f32],
    ) {
        assert_eq!(grad.len(), self.params.len());
        let p = &self.params;
        let act = self.config.activation;
        let nh = self.hidden.len();
        let l = self.out;
        {
            let input: &[f32] = if nh == 0 {
                x
            } else {
                &ws.post[nh - 1][..rows * l.n_in]
            };
            l.param_grad(dy, input, rows, grad);
        }
        if nh == 0 {
            return;
        }
        // dh of the last hidden layer's output.
        l.input_grad(p, dy, rows, &mut ws.da[..rows * l.n_in]);
        for i in (0..nh).rev() {
            let h = self.hidden[i];
            let l = h.lin;
            let n = l.n_out;
            let d = &mut ws.da[..rows * n];
            // through the dropout mask, then the activation (whose
            // derivative is then taken from the pre-activation alone, since
            // `post` holds the dropped values)
            if ws.dropout {
                for (g, k) in d.iter_mut().zip(&ws.keep[i][..rows * n]) {
                    *g *= k;
                }
            }
            let post = (!ws.dropout).then(|| &ws.post[i][..rows * n]);
            activation_backward(act, &ws.pre[i][..rows * n], post, d);
            if let Some((g, b)) = h.norm {
                let gamma = &p[g..g + n];
                let xhat = &ws.xhat[i][..rows * n];
                {
                    let (gg, gb) = grad[g..b + n].split_at_mut(n);
                    gg.fill(0.0);
                    gb.fill(0.0);
                    for (dr, xr) in d.chunks_exact(n).zip(xhat.chunks_exact(n)) {
                        for j in 0..n {
                            gg[j] += dr[j] * xr[j];
                            gb[j] += dr[j];
                        }
                    }
                }
                let inv_n = 1.0 / n as f32;
                for ((dr, xr), &rs) in d
                    .chunks_exact_mut(n)
                    .zip(xhat.chunks_exact(n))
                    .zip(&ws.rstd[i][..rows])
                {
                    let mut s1 = 0.0f32;
                    let mut s2 = 0.0f32;
                    for j in 0..n {
                        let dx = dr[j] * gamma[j];
                        dr[j] = dx;
                        s1 += dx;
                        s2 += dx * xr[j];
                    }
                    let m1 = s1 * inv_n;
                    let m2 = s2 * inv_n;
                    for j in 0..n {
                        dr[j] = rs * (dr[j] - m1 - xr[j] * m2);
                    }
                }
            }
            let d = &ws.da[..rows * n];
            let input: &[f32] = if i == 0 {
                x
            } else {
                &ws.post[i - 1][..rows * l.n_in]
            };
            l.param_grad(d, input, rows, grad);
            if i > 0 {
                l.input_grad(p, d, rows, &mut ws.db[..rows * l.n_in]);
                std::mem::swap(&mut ws.da, &mut ws.db);
            }
        }
    }
}

/// Scratch for [`Mlp::forward_one`]: two buffers as wide as the widest layer.
#[derive(Clone, Debug, Default)]
pub struct InferenceScratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl InferenceScratch {
    /// Scratch sized for `mlp` (so that the forward pass never allocates).
    pub fn for_mlp(mlp: &Mlp) -> Self {
        let w = mlp.max_width();
        Self {
            a: vec![0.0; w],
            b: vec![0.0; w],
        }
    }
}

/// An [`Mlp`] with its weights also laid out for one input at a time:
/// [`PackedMlp::forward_one`] gives [`Mlp::forward_one`]'s bits, and where
/// the CPU has AVX-512F it computes sixteen output units per register
/// instead of reducing each unit's sums across a register's lanes. On a
/// 2-core AMD EPYC Zen 5, a 3 × 256 policy's `act` took 4.5–6.6 µs
/// against 7.6–8.9 µs (`cargo bench -p space-policy --bench inference`, the
/// two builds alternated three times, 2026-12-25). Without AVX-512 it
/// packs nothing and runs [`Mlp::forward_one`]; with it the weights are held
/// twice (the packed copy is as large as the network).
///
/// ```
/// use space_policy::mlp::{InferenceScratch, PackedMlp};
/// use space_policy::{Activation, Mlp, MlpConfig};
///
/// let config = MlpConfig {
///     input_dim: 5,
///     hidden: vec![32, 32],
///     output_dim: 3,
///     activation: Activation::Relu,
///     layer_norm: false,
/// };
/// let mlp = Mlp::new(config, 7).unwrap();
/// let packed = PackedMlp::new(mlp.clone());
/// let mut scratch = InferenceScratch::for_mlp(&mlp);
/// let x = [0.1, -0.2, 0.3, 0.0, 1.0];
/// let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
/// mlp.forward_one(&x, &mut scratch, &mut a).unwrap();
/// packed.forward_one(&x, &mut scratch, &mut b).unwrap();
/// assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
/// ```
#[derive(Clone, Debug)]
pub struct PackedMlp {
    mlp: Mlp,
    /// The hidden layers' weights, then the output layer's; `None` where
    /// the CPU has no AVX-512F.
    layers: Option<Vec<PackedWeight>>,
}

impl PackedMlp {
    /// Packs `mlp`'s weights (a copy as large as the network) where the
    /// CPU has AVX-512F.
    pub fn new(mlp: Mlp) -> Self {
        let layers = mlp
            .hidden
            .iter()
            .map(|h| h.lin)
            .chain([mlp.out])
            .map(|l| {
                let w = &mlp.params[l.w..l.w + l.n_in * l.n_out];
                PackedWeight::for_this_cpu(w, l.n_out, l.n_in)
            })
            .collect();
        Self { mlp, layers }
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// [`Mlp::forward_one`] through the packed weights: the same checks and
    /// the same bits, no allocation.
    pub fn forward_one(
        &self,
        x: &[f32],
        scratch: &mut InferenceScratch,
        out: &mut [f32],
    ) -> Result<()> {
        let Some(layers) = &self.layers else {
            return self.mlp.forward_one(x, scratch, out);
        };
        self.mlp
            .forward_one_with(x, scratch, out, |i, l, p, input, y| {
                let w = &layers[i];
                debug_assert_eq!((w.rows(), w.cols()), (l.n_out, l.n_in));
                w.gemv(input, &p[l.b..l.b + l.n_out], y)
            })
    }
}

/// Buffers of a batched forward/backward pass.
#[derive(Clone, Debug, Default)]
pub(crate) struct Workspace {
    rows: usize,
    pre: Vec<Vec<f32>>,
    post: Vec<Vec<f32>>,
    xhat: Vec<Vec<f32>>,
    rstd: Vec<Vec<f32>>,
    out: Vec<f32>,
    da: Vec<f32>,
    db: Vec<f32>,
    /// Per hidden layer: the dropout scale of each unit of the last
    /// [`Mlp::forward_train`] (0 or `1 / (1 − p)`), grown on first use.
    keep: Vec<Vec<f32>>,
    /// Whether the last forward pass applied dropout.
    dropout: bool,
}

/// Dropout of one training batch (see [`Mlp::forward_train`]). The mask of
/// unit `j` of hidden layer `i` in batch row `r` is a hash of (`key`,
/// `first_row + r`, `i`, `j`): the same bits however the batch is split
/// across threads, and no RNG state to carry.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dropout {
    /// Drop probability, in [0, 1).
    pub(crate) p: f32,
    /// Seed of the batch (derived from the training seed and step).
    pub(crate) key: u64,
    /// Batch row of the first row of this pass.
    pub(crate) first_row: usize,
}

impl Dropout {
    /// A unit is dropped when its 16-bit draw is below this.
    fn threshold(&self) -> u32 {
        (self.p.clamp(0.0, 1.0) * 65536.0).round().min(65535.0) as u32
    }

    /// Fill `keep` (rows × `width`) with the scales of layer `layer`.
    fn fill(&self, keep: &mut [f32], width: usize, layer: usize) {
        let th = self.threshold();
        // the exact keep probability of a 16-bit draw, so E[scale] = 1
        let scale = 65536.0 / (65536 - th) as f32;
        for (r, row) in keep.chunks_exact_mut(width).enumerate() {
            let row_key = splitmix64(
                self.key ^ ((self.first_row + r) as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93),
            ) ^ (layer as u64).wrapping_mul(0xA076_1D64_78BD_642F);
            for (c, quad) in row.chunks_mut(4).enumerate() {
                let bits = splitmix64(row_key.wrapping_add(c as u64));
                for (lane, k) in quad.iter_mut().enumerate() {
                    let u = ((bits >> (16 * lane)) & 0xFFFF) as u32;
                    *k = if u < th { 0.0 } else { scale };
                }
            }
        }
    }
}

/// SplitMix64's output function: a well-mixed 64-bit hash of `x`.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Workspace {
    fn ensure(&mut self, mlp: &Mlp, rows: usize) {
        let nh = mlp.hidden.len();
        if self.rows >= rows && self.pre.len() == nh {
            return;
        }
        let widths: Vec<usize> = mlp.hidden.iter().map(|h| h.lin.n_out).collect();
        self.rows = rows;
        self.pre = widths.iter().map(|w| vec![0.0; rows * w]).collect();
        self.post = widths.iter().map(|w| vec![0.0; rows * w]).collect();
        let ln = mlp.config.layer_norm;
        self.xhat = widths
            .iter()
            .map(|w| vec![0.0; if ln { rows * w } else { 0 }])
            .collect();
        self.rstd = widths
            .iter()
            .map(|_| vec![0.0; if ln { rows } else { 0 }])
            .collect();
        self.out = vec![0.0; rows * mlp.config.output_dim];
        let w = mlp.max_width();
        self.da = vec![0.0; rows * w];
        self.db = vec![0.0; rows * w];
        self.keep = vec![Vec::new(); nh];
    }
}

fn fill_rows(dst: &mut [f32], row: &[f32]) {
    for r in dst.chunks_exact_mut(row.len()) {
        r.copy_from_slice(row);
    }
}

fn col_sums(m: &[f32], cols: usize, out: &mut [f32]) {
    out.fill(0.0);
    for r in m.chunks_exact(cols) {
        for (o, v) in out.iter_mut().zip(r) {
            *o += v;
        }
    }
}

/// Normalise one row in place to zero mean, unit variance; returns `1/σ`.
#[inline]
fn normalize_row(x: &mut [f32]) -> f32 {
    let n = x.len() as f32;
    let mean = x.iter().sum::<f32>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
    let rstd = 1.0 / (var + LAYER_NORM_EPS).sqrt();
    for v in x.iter_mut() {
        *v = (*v - mean) * rstd;
    }
    rstd
}

#[inline]
fn layer_norm_row(x: &mut [f32], gamma: &[f32], beta: &[f32]) {
    normalize_row(x);
    for ((v, g), b) in x.iter_mut().zip(gamma).zip(beta) {
        *v = *v * g + b;
    }
}

const GELU_C: f32 = 0.797_884_6; // √(2/π)
const GELU_A: f32 = 0.044_715;

/// `tanh` as a rational approximation (Eigen's `generic_fast_tanh_float`,
/// within a few ulp of `f32::tanh`), branch-free so it vectorises.
#[inline(always)]
#[allow(clippy::excessive_precision)]
pub(crate) fn fast_tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = x2 * -2.760_768_5e-16 + 2.000_187_9e-13;
    p = x2 * p + -8.604_671_5e-11;
    p = x2 * p + 5.122_297e-8;
    p = x2 * p + 1.485_722_4e-5;
    p = x2 * p + 6.372_619_3e-4;
    p = x2 * p + 4.893_524_6e-3;
    p *= x;
    let mut q = x2 * 1.198_258_4e-6 + 1.185_347e-4;
    q = x2 * q + 2.268_434_6e-3;
    q = x2 * q + 4.893_525e-3;
    p / q
}

fn activate(act: Activation, x: &mut [f32]) {
    match act {
        Activation::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::Tanh => x.iter_mut().for_each(|v| *v = fast_tanh(*v)),
        Activation::Gelu => x.iter_mut().for_each(|v| {
            let u = *v;
            *v = 0.5 * u * (1.0 + fast_tanh(GELU_C * (u + GELU_A * u * u * u)));
        }),
    }
}

/// `d ← d ⊙ f'(pre)`; `post = f(pre)` when given (else recomputed where
/// the derivative needs it).
fn activation_backward(act: Activation, pre: &[f32], post: Option<&[f32]>, d: &mut [f32]) {
    match act {
        Activation::Relu => {
            for (g, p) in d.iter_mut().zip(pre) {
                *g = if *p > 0.0 { *g } else { 0.0 };
            }
        }
        Activation::Tanh => match post {
            Some(post) => {
                for (g, y) in d.iter_mut().zip(post) {
                    *g *= 1.0 - y * y;
                }
            }
            None => {
                for (g, &x) in d.iter_mut().zip(pre) {
                    let y = fast_tanh(x);
                    *g *= 1.0 - y * y;
                }
            }
        },
        Activation::Gelu => {
            for (g, &x) in d.iter_mut().zip(pre) {
                let t = fast_tanh(GELU_C * (x + GELU_A * x * x * x));
                let dt = (1.0 - t * t) * GELU_C * (1.0 + 3.0 * GELU_A * x * x);
                *g *= 0.5 * (1.0 + t) + 0.5 * x * dt;
            }
        }
    }
}

#[cfg(test)]
mod tests;
