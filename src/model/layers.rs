//! Building blocks shared by every network: a convolution that can count its multiply-adds,
//! conv + optional BatchNorm, the paper's residual block (RB) and the sparsity-invariant
//! convolution of Uhrig et al.

use std::cell::Cell;
use tch::nn::{self, Init, ModuleT};
use tch::{Kind, Tensor};

thread_local! {
    /// Multiply-accumulates of the convolutions run on this thread while counting is enabled.
    static MACS: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` and returns its result with the number of multiply-accumulates its convolutions did
/// on this thread (FLOPs = 2 x MACs).
pub fn count_macs<T>(f: impl FnOnce() -> T) -> (T, u64) {
    MACS.with(|m| m.set(Some(0)));
    let out = f();
    let macs = MACS.with(|m| m.replace(None)).unwrap_or(0);
    (out, macs)
}

thread_local! {
    /// Set while a network is built only to receive a checkpoint's weights ([`for_weights`]).
    static WEIGHTS_FOLLOW: Cell<bool> = const { Cell::new(false) };
}

/// Builds a network with `build` whose every variable a checkpoint will overwrite: its layers
/// start at zero instead of drawing random weights ([`init`]; the draws were 7% of a one-frame
/// `complete`'s profile).
pub fn for_weights<T>(build: impl FnOnce() -> T) -> T {
    with_set(&WEIGHTS_FOLLOW, true, build)
}

/// Runs `f` with the thread-local `cell` set to `value`, then restores what it held (also when
/// `f` panics).
fn with_set<V: Copy + 'static, T>(
    cell: &'static std::thread::LocalKey<Cell<V>>,
    value: V,
    f: impl FnOnce() -> T,
) -> T {
    struct Restore<V: Copy + 'static>(&'static std::thread::LocalKey<Cell<V>>, V);
    impl<V: Copy + 'static> Drop for Restore<V> {
        fn drop(&mut self) {
            self.0.with(|c| c.set(self.1));
        }
    }
    let _restore = Restore(cell, cell.with(|c| c.replace(value)));
    f()
}

/// `init`, or zeros inside [`for_weights`].
pub fn init(init: Init) -> Init {
    if WEIGHTS_FOLLOW.with(Cell::get) {
        Init::Const(0.0)
    } else {
        init
    }
}

thread_local! {
    /// The kind folded weights are stored in ([`fold_as`]).
    static FOLD_KIND: Cell<Kind> = const { Cell::new(Kind::Float) };
}

/// Runs `fold` (a `fold_batch_norm` walk) with the folded weights and biases stored as `kind`:
/// bf16 for a network that runs under bf16 autocast, which would otherwise cast every folded
/// weight at every call (a tenth of the shipped network's forward at batch 1).
pub fn fold_as<T>(kind: Kind, fold: impl FnOnce() -> T) -> T {
    with_set(&FOLD_KIND, kind, fold)
}

/// A folded weight and bias, stored as [`fold_as`] says (channels-last like the activations, or
/// every call would convert the weight).
pub(crate) fn store_folded(weight: &Tensor, bias: &Tensor) -> (Tensor, Tensor) {
    let kind = FOLD_KIND.with(Cell::get);
    (
        channels_last(&weight.detach()).to_kind(kind),
        bias.detach().to_kind(kind),
    )
}

/// The folded `weight` and `bias` for input `x`: as stored, unless they are of another kind and
/// no autocast will cast them (a network whose precision changed to fp32 without a new fold).
pub(crate) fn folded_for(x: &Tensor, weight: &Tensor, bias: &Tensor) -> (Tensor, Tensor) {
    if weight.kind() != x.kind() && !crate::precision::autocast_enabled(x.device()) {
        (weight.to_kind(x.kind()), bias.to_kind(x.kind()))
    } else {
        (weight.shallow_clone(), bias.shallow_clone())
    }
}

pub(crate) fn add_macs(n: u64) {
    MACS.with(|m| {
        if let Some(v) = m.get() {
            m.set(Some(v + n));
        }
    });
}

/// The kind of the activations between layers: bf16 under autocast (CPU or CUDA), fp32
/// otherwise. Autocast's convolutions cast their inputs to bf16 anyway; keeping the work
/// between them (masks, sums, concatenations) in bf16 spares a cast before every convolution
/// and another in the backward pass, where an fp32 operand would promote them back to fp32.
///
/// `device` is where the activations are: autocast's state is per device type.
pub fn activation_kind(device: tch::Device) -> Kind {
    if crate::precision::autocast_enabled(device) {
        Kind::BFloat16
    } else {
        Kind::Float
    }
}

/// Whether `t` (N, C, H, W) is stored channels-last (NHWC strides): C innermost, then W, H.
pub fn is_channels_last(t: &Tensor) -> bool {
    let (size, stride) = (t.size(), t.stride());
    size.len() == 4 && stride[1] == 1 && stride[3] == size[1] && stride[2] == size[1] * size[3]
}

/// `t` (N, C, H, W) stored channels-last (NHWC), the layout the networks run in. oneDNN runs
/// bf16 convolutions in NHWC: given NCHW it converts the input, and the output back, a copy as
/// long as the convolution itself at 16 channels. In fp32 its NCHW kernels for the
/// full-resolution 16-channel convolutions of the depth and fusion networks are 2-3x slower
/// than NHWC at batch 8 (forward and backward), and no other shape measured slower in NHWC
/// (docs/speed.md). A no-op when `t` already is or has one channel; other ranks are returned
/// as they are.
pub fn channels_last(t: &Tensor) -> Tensor {
    // One channel: both layouts are the same order of values.
    if t.dim() != 4 || t.size()[1] == 1 || is_channels_last(t) {
        t.shallow_clone()
    } else {
        t.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
    }
}

/// `f` applied to the NHWC view of `t` (N, C, H, W), whose result (N, H', W', C') is returned as
/// (N, C', H', W'): layout-building ops (concatenation, unpooling, repeats) written this way
/// give channels-last results.
pub fn in_nhwc(t: &Tensor, f: impl FnOnce(Tensor) -> Tensor) -> Tensor {
    f(t.permute([0, 2, 3, 1])).permute([0, 3, 1, 2])
}

/// Concatenates (N, C_i, H, W) tensors along the channels into a channels-last
/// (N, sum C_i, H, W), whatever the parts' layouts.
pub fn cat_channels(parts: &[Tensor]) -> Tensor {
    let nhwc: Vec<Tensor> = parts.iter().map(|t| t.permute([0, 2, 3, 1])).collect();
    Tensor::cat(&nhwc, 3).permute([0, 3, 1, 2])
}

/// A 2-D convolution (stride, "same" padding) that reports its cost to [`count_macs`].
#[derive(Debug)]
pub struct Conv {
    inner: nn::Conv2D,
    per_output: u64,
    stride: i64,
    padding: i64,
}

/// torchvision's ResNet conv init: Kaiming normal, fan_out, ReLU gain (std sqrt(2 / fan_out),
/// fan_out = c_out k^2).
pub const KAIMING_FAN_OUT: Init = Init::Kaiming {
    dist: nn::init::NormalOrUniform::Normal,
    fan: nn::init::FanInOut::FanOut,
    non_linearity: nn::init::NonLinearity::ReLU,
};

impl Conv {
    /// `k` x `k` convolution from `c_in` to `c_out` channels with padding `k / 2`, tch's default
    /// init (Kaiming uniform, fan_in, ReLU gain).
    pub fn new(p: nn::Path, c_in: i64, c_out: i64, k: i64, stride: i64, bias: bool) -> Self {
        Self::with_init(
            p,
            c_in,
            c_out,
            k,
            stride,
            bias,
            nn::init::DEFAULT_KAIMING_UNIFORM,
        )
    }

    /// As [`Conv::new`] with the weight drawn from `ws_init` (the bias starts at 0).
    pub fn with_init(
        p: nn::Path,
        c_in: i64,
        c_out: i64,
        k: i64,
        stride: i64,
        bias: bool,
        ws_init: Init,
    ) -> Self {
        let cfg = nn::ConvConfig {
            stride,
            padding: k / 2,
            bias,
            ws_init: init(ws_init),
            ..Default::default()
        };
        Conv {
            inner: nn::conv2d(p, c_in, c_out, k, cfg),
            per_output: (c_in * k * k) as u64,
            stride,
            padding: k / 2,
        }
    }

    /// A `k` x `k` convolution with dilation `dilation` (padding keeps the size), tch's default
    /// init: a wider view at the same cost.
    pub fn dilated(p: nn::Path, c_in: i64, c_out: i64, k: i64, dilation: i64) -> Self {
        let cfg = nn::ConvConfig {
            padding: dilation * (k / 2),
            dilation,
            ws_init: init(nn::init::DEFAULT_KAIMING_UNIFORM),
            ..Default::default()
        };
        Conv {
            inner: nn::conv2d(p, c_in, c_out, k, cfg),
            per_output: (c_in * k * k) as u64,
            stride: 1,
            padding: dilation * (k / 2),
        }
    }

    /// A convolution whose weight and bias start at 0: an output head whose output is exactly 0
    /// at initialisation.
    pub fn zeros(p: nn::Path, c_in: i64, c_out: i64, k: i64) -> Self {
        let cfg = nn::ConvConfig {
            padding: k / 2,
            ws_init: Init::Const(0.0),
            bs_init: Init::Const(0.0),
            ..Default::default()
        };
        Conv {
            inner: nn::conv2d(p, c_in, c_out, k, cfg),
            per_output: (c_in * k * k) as u64,
            stride: 1,
            padding: k / 2,
        }
    }

    /// Applies the convolution to `x` stored channels-last (converted first if it is not; see
    /// [`channels_last`]).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let y = channels_last(x).apply(&self.inner);
        add_macs(y.numel() as u64 * self.per_output);
        y
    }

    /// The convolution with another weight and bias of the same shapes (BatchNorm folded in).
    fn forward_with(&self, x: &Tensor, weight: &Tensor, bias: &Tensor) -> Tensor {
        let y = channels_last(x).conv2d(
            weight,
            Some(bias),
            [self.stride, self.stride],
            [self.padding, self.padding],
            [1, 1],
            1,
        );
        add_macs(y.numel() as u64 * self.per_output);
        y
    }

    /// The weight tensor (c_out, c_in, k, k).
    pub fn weight(&self) -> &Tensor {
        &self.inner.ws
    }
}

/// BatchNorm's epsilon (PyTorch's default), set explicitly so folding uses the same one.
const BN_EPS: f64 = 1e-5;

/// BatchNorm over `c` channels starting as the identity, as in PyTorch: weight 1, bias 0.
/// (tch's `BatchNormConfig::default()` draws the weight uniformly in [0, 1].)
pub fn batch_norm(p: nn::Path, c: i64) -> nn::BatchNorm {
    let cfg = nn::BatchNormConfig {
        eps: BN_EPS,
        ws_init: Init::Const(1.0),
        bs_init: Init::Const(0.0),
        ..Default::default()
    };
    nn::batch_norm2d(p, c, cfg)
}

/// Conv followed by BatchNorm when enabled (the conv then has no bias, as in torchvision).
/// For inference the BatchNorm can be folded into the convolution
/// ([`ConvBn::fold_batch_norm`]): one convolution instead of a convolution and a pass over its
/// output.
#[derive(Debug)]
pub struct ConvBn {
    conv: Conv,
    bn: Option<nn::BatchNorm>,
    /// The folded weight and bias, used by eval-mode forwards once set.
    folded: Option<(Tensor, Tensor)>,
}

impl ConvBn {
    /// `p / "conv"` and `p / "bn"` unless `names` gives other sub-paths.
    pub fn new(
        p: &nn::Path,
        names: (&str, &str),
        c_in: i64,
        c_out: i64,
        k: i64,
        stride: i64,
        batch_norm: bool,
    ) -> Self {
        let conv = Conv::new(p / names.0, c_in, c_out, k, stride, !batch_norm);
        let bn = batch_norm.then(|| self::batch_norm(p / names.1, c_out));
        Self::from_parts(conv, bn)
    }

    /// A convolution and the BatchNorm that follows it (made by [`batch_norm`]).
    pub fn from_parts(conv: Conv, bn: Option<nn::BatchNorm>) -> Self {
        ConvBn {
            conv,
            bn,
            folded: None,
        }
    }

    /// Folds the BatchNorm's current statistics and affine parameters into the convolution for
    /// eval-mode forwards: w' = w g / sqrt(var + eps), b' = (b - mean) g / sqrt(var + eps) + beta.
    /// The variables themselves are unchanged (training forwards and checkpoints use them); the
    /// fold is a snapshot, to take again after the weights change.
    pub fn fold_batch_norm(&mut self) {
        let Some(bn) = &self.bn else { return };
        tch::no_grad(|| {
            let inv_std = (&bn.running_var + BN_EPS).rsqrt();
            let scale = match &bn.ws {
                Some(g) => g * &inv_std,
                None => inv_std,
            };
            let weight = &self.conv.inner.ws * scale.view([-1, 1, 1, 1]);
            let conv_bias = match &self.conv.inner.bs {
                Some(b) => b.shallow_clone(),
                None => bn.running_mean.zeros_like(),
            };
            let mut bias = (conv_bias - &bn.running_mean) * &scale;
            if let Some(beta) = &bn.bs {
                bias += beta;
            }
            self.folded = Some(store_folded(&weight, &bias));
        });
    }

    /// Conv then BatchNorm (in training mode when `train`).
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        if !train && let Some((w, b)) = &self.folded {
            let (w, b) = folded_for(x, w, b);
            return self.conv.forward_with(x, &w, &b);
        }
        let y = self.conv.forward(x);
        match &self.bn {
            Some(bn) => bn.forward_t(&y, train),
            None => y,
        }
    }
}

/// The paper's residual block RB(k): conv(k) -> conv1x1 -> conv(k), plus the identity
/// (a 1x1 projection when the channel count changes), ReLU between and after.
#[derive(Debug)]
pub struct ResidualBlock {
    c1: Conv,
    c2: Conv,
    c3: Conv,
    proj: Option<Conv>,
}

impl ResidualBlock {
    /// RB with kernel `k` from `c_in` to `c_out` channels; the branch's last conv starts scaled
    /// by `branch_scale` (see [`ResidualStack::new`]).
    pub fn new(p: &nn::Path, c_in: i64, c_out: i64, k: i64, branch_scale: f64) -> Self {
        let c3 = Conv::new(p / "conv3", c_out, c_out, k, 1, true);
        tch::no_grad(|| {
            let _ = c3.weight().shallow_clone().g_mul_scalar_(branch_scale);
        });
        ResidualBlock {
            c1: Conv::new(p / "conv1", c_in, c_out, k, 1, true),
            c2: Conv::new(p / "conv2", c_out, c_out, 1, 1, true),
            c3,
            proj: (c_in != c_out).then(|| Conv::new(p / "proj", c_in, c_out, 1, 1, false)),
        }
    }

    /// Applies the block.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let y = self
            .c3
            .forward(&self.c2.forward(&self.c1.forward(x).relu()).relu());
        let identity = match &self.proj {
            Some(p) => p.forward(x),
            None => x.shallow_clone(),
        };
        (y + identity).relu()
    }
}

/// A chain of residual blocks with the given kernels, named `p / "0"`, `p / "1"`, ...
#[derive(Debug)]
pub struct ResidualStack {
    blocks: Vec<ResidualBlock>,
}

impl ResidualStack {
    /// Blocks of `kernels[i]`, the first from `c_in`, all to `c` channels.
    ///
    /// These stacks have no normalisation, and a Kaiming-initialised branch adds about twice its
    /// input's second moment at each block: nine blocks multiplied the activations' scale by
    /// tens at init (the late-fusion output saturated softplus at 0 or hundreds of metres). Each
    /// branch's last conv therefore starts scaled by `1 / sqrt(blocks)`, so the whole stack
    /// grows the scale by a bounded factor (Fixup's idea, Zhang et al. 2019), with a gradient
    /// for every weight (unlike a zero init).
    pub fn new(p: &nn::Path, c_in: i64, c: i64, kernels: &[i64]) -> Self {
        let branch_scale = 1.0 / (kernels.len().max(1) as f64).sqrt();
        let blocks = kernels
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                ResidualBlock::new(&(p / i), if i == 0 { c_in } else { c }, c, k, branch_scale)
            })
            .collect();
        ResidualStack { blocks }
    }

    /// Applies every block in order.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.blocks
            .iter()
            .fold(x.shallow_clone(), |h, b| b.forward(&h))
    }
}

/// Sparsity-invariant convolution (Uhrig et al., 3DV 2017):
/// `out = conv(x * m) / conv_ones(m) + b` where the window holds an observation (0 where it
/// holds none), and the mask propagated by a stride-1 max-pool of the same kernel. The
/// normaliser counts observed pixels in each window, so the output is a weighted mean of the
/// observed inputs, whatever the density.
///
/// Initialisation: a normal conv's init is scaled for a *sum* over `c_in k^2` taps, but this
/// layer takes a *mean* over the `n` observed taps of each window, so it shrank activations about
/// tenfold per layer (five layers: the depth path all but dead at init). With i.i.d. zero-mean
/// weights of variance `s^2` the output's variance is `s^2 c_in E[x^2] / n` whatever the inputs'
/// correlation, and `n` runs from 1 (an isolated point) to `k^2` (a dense window). The weights are
/// drawn Kaiming-normal with fan `c_in k`, i.e. `s^2 = gain^2 k / c_in`, matched to `n = k`, the
/// geometric middle: the gain stays within `sqrt(k)^(+-1)` at every density. (A kernel constant over
/// its taps would keep the scale exactly but, on positive depth, makes each channel a signed copy
/// of the local mean depth: half the channels dead everywhere.)
#[derive(Debug)]
pub struct SparseConv {
    conv: Conv,
    bias: Tensor,
    k: i64,
}

impl SparseConv {
    /// `k` x `k` sparse convolution from `c_in` to `c_out` channels. `gain` is Kaiming's for the
    /// input: 1 for raw depth, `sqrt(2)` for features that went through a ReLU (which halves
    /// their second moment).
    pub fn new(p: &nn::Path, c_in: i64, c_out: i64, k: i64, gain: f64) -> Self {
        let init = Init::Randn {
            mean: 0.0,
            stdev: gain * (k as f64 / c_in as f64).sqrt(),
        };
        let conv = Conv::with_init(p / "conv", c_in, c_out, k, 1, false, init);
        let bias = p.zeros("bias", &[1, c_out, 1, 1]);
        SparseConv { conv, bias, k }
    }

    /// Applies it to features `x` (N, C, H, W) with mask `m` (N, 1, H, W, values 0/1); returns
    /// the features (before any non-linearity; 0 where no observation reached) and the
    /// propagated mask.
    pub fn forward(&self, x: &Tensor, m: &Tensor) -> (Tensor, Tensor) {
        self.forward_masked(&(x * m.to_kind(x.kind())), m)
    }

    /// [`SparseConv::forward`] for features already 0 wherever `m` is (as every layer's output
    /// is), which saves a pass over them.
    pub fn forward_masked(&self, x: &Tensor, m: &Tensor) -> (Tensor, Tensor) {
        let num = self.conv.forward(x);
        // The observed count in each window as a mean pool times k^2 (padding counted as
        // unobserved; in fp32, where counts are exact): one cheap pass instead of a ones-kernel
        // convolution, and the propagated mask (a max-pool of the mask) is just "count > 0".
        // The mask carries no gradient. Counts are whole numbers; 0.5 separates "none" from
        // "one" whatever the rounding.
        let (mask, inv_count) = tch::no_grad(|| {
            let count = m.to_kind(Kind::Float).avg_pool2d(
                [self.k, self.k],
                [1, 1],
                [self.k / 2, self.k / 2],
                false,
                true,
                None::<i64>,
            ) * (self.k * self.k) as f64;
            let mask = count.gt(0.5).to_kind(Kind::Float);
            let inv_count = &mask / count.clamp_min(1.0);
            (mask, inv_count)
        });
        // (Mask and normaliser in the features' precision: an fp32 factor would promote bf16
        // features to fp32, only for the next convolution to cast them back.)
        let kind = num.kind();
        // The weighted mean of the observed inputs plus the bias where any was observed, 0
        // where none was: two passes over the features (a product, then a fused add of bias x
        // mask) where a division, a bias add and a masking took three.
        let bias = self.bias.to_kind(kind);
        let out = if kind == Kind::BFloat16 {
            // In bf16, a product broadcasting a per-pixel factor over the channels of a
            // channels-last tensor runs 16-value inner loops (half an AVX-512 bf16 vector) and
            // measured 6x slower than a same-shape one; the factors are expanded first.
            let full = |t: &Tensor| channels_last(&t.to_kind(kind).expand_as(&num));
            (bias * full(&mask)).addcmul(&num, &full(&inv_count))
        } else {
            (num * inv_count.to_kind(kind)).addcmul(&bias, &mask.to_kind(kind))
        };
        (out, mask.to_kind(m.kind()))
    }

    /// The convolution weight (c_out, c_in, k, k).
    pub fn weight(&self) -> &Tensor {
        self.conv.weight()
    }
}
