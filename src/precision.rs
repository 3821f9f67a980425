//! Numeric precision of the network's arithmetic: fp32, or bf16 with autocast semantics.
//!
//! bf16 is libtorch's autocast (PyTorch's `torch.autocast(device_type, torch.bfloat16)`):
//! convolutions and matrix products run in bf16, on the CPU's AMX / AVX512-BF16 units where it
//! has them, while the weights, BatchNorm statistics, the loss and the optimizer state stay fp32
//! (the autograd graph casts gradients back to each weight's fp32). tch 0.27 switches only CUDA's
//! autocast, so the switch comes from a small C++ shim (src/ffi/autocast.cpp, built by build.rs).

use serde::{Deserialize, Serialize};
use tch::Device;

unsafe extern "C" {
    fn depthfuse_autocast_enter_bf16(cuda: i32) -> i32;
    fn depthfuse_autocast_exit(cuda: i32, previous: i32);
    fn depthfuse_autocast_is_enabled(cuda: i32) -> i32;
    fn depthfuse_inference_mode_enter() -> *mut std::ffi::c_void;
    fn depthfuse_inference_mode_exit(guard: *mut std::ffi::c_void);
}

/// The arithmetic of the network's forward pass (and so of its backward pass).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Everything in fp32.
    #[default]
    Fp32,
    /// Autocast to bf16: convolutions and matmuls in bf16, everything that accumulates in fp32.
    Bf16,
}

impl Precision {
    /// bf16 where the hardware computes it natively (a CUDA device, or a CPU with AMX-BF16 or
    /// AVX512-BF16), fp32 elsewhere: on a CPU without them bf16 is emulated and slower than fp32.
    pub fn auto(device: Device) -> Precision {
        if device.is_cuda() || cpu_has_bf16() {
            Precision::Bf16
        } else {
            Precision::Fp32
        }
    }

    /// Parses `auto`, `fp32` or `bf16` (the CLI's `--precision`); `auto` is [`Precision::auto`].
    pub fn parse(text: &str, device: Device) -> Result<Precision, String> {
        match <PrecisionSpec as clap::ValueEnum>::from_str(text, false) {
            Ok(spec) => Ok(spec.resolve(device)),
            Err(_) => Err(format!(
                "unknown precision `{text}` (expected auto, fp32 or bf16)"
            )),
        }
    }

    /// Switches this precision on for the current thread on `device` until the guard drops.
    /// fp32 changes nothing (an enclosing bf16 region stays bf16).
    pub fn enter(self, device: Device) -> AutocastGuard {
        let cuda = i32::from(device.is_cuda());
        let previous = match self {
            Precision::Fp32 => None,
            // SAFETY: the shim only flips libtorch's thread-local autocast state.
            Precision::Bf16 => Some(unsafe { depthfuse_autocast_enter_bf16(cuda) }),
        };
        AutocastGuard { cuda, previous }
    }

    /// Runs `f` under this precision on `device`.
    pub fn run<T>(self, device: Device, f: impl FnOnce() -> T) -> T {
        let _guard = self.enter(device);
        f()
    }
}

/// A precision as asked for (`--precision`), before the device is known. The default, `auto`,
/// is bf16 where the hardware has it: a bf16-trained model scored within 2% of the fp32 one on
/// the reproduction benchmark, and bf16 inference within 1% of fp32 on the shipped model
/// (docs/speed.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PrecisionSpec {
    /// bf16 where the device computes it natively (a CUDA GPU, a CPU with AVX512-BF16/AMX), else
    /// fp32.
    Auto,
    /// fp32 throughout.
    Fp32,
    /// bf16 autocast.
    Bf16,
}

impl PrecisionSpec {
    /// The precision on `device`.
    pub fn resolve(self, device: Device) -> Precision {
        match self {
            PrecisionSpec::Auto => Precision::auto(device),
            PrecisionSpec::Fp32 => Precision::Fp32,
            PrecisionSpec::Bf16 => Precision::Bf16,
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        })
    }
}

/// Restores the autocast state it found (and drops autocast's cache of cast weights, which go
/// stale when the optimizer steps) when dropped.
#[must_use = "autocast ends when the guard drops"]
pub struct AutocastGuard {
    cuda: i32,
    previous: Option<i32>,
}

impl Drop for AutocastGuard {
    fn drop(&mut self) {
        if let Some(previous) = self.previous {
            // SAFETY: restores the state `enter` read on this same thread.
            unsafe { depthfuse_autocast_exit(self.cuda, previous) }
        }
    }
}

/// Whether libtorch's autocast is on for this thread on `device`.
pub fn autocast_enabled(device: Device) -> bool {
    // SAFETY: reads libtorch's thread-local autocast state.
    unsafe { depthfuse_autocast_is_enabled(i32::from(device.is_cuda())) != 0 }
}

/// Whether this CPU has native bf16 arithmetic (AMX-BF16 or AVX512-BF16), which oneDNN uses for
/// bf16 convolutions.
pub fn cpu_has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        // Every CPU with AMX-BF16 (Sapphire Rapids on) also has AVX512-BF16, whose detection
        // is stable Rust (AMX's is not).
        std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `f` under libtorch's inference mode (`torch.inference_mode()`: no autograd graph and
/// no version counters; src/ffi/inference_mode.cpp), for eval and completion. Tensors made
/// inside cannot take part in a later backward pass.
pub fn inference_mode<T>(f: impl FnOnce() -> T) -> T {
    struct Guard(*mut std::ffi::c_void);
    impl Drop for Guard {
        fn drop(&mut self) {
            // SAFETY: the guard came from depthfuse_inference_mode_enter on this thread.
            unsafe { depthfuse_inference_mode_exit(self.0) }
        }
    }
    // SAFETY: returns a new guard; dropped (left) on this thread when `f` returns or unwinds.
    let _guard = Guard(unsafe { depthfuse_inference_mode_enter() });
    f()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    fn conv(x: &Tensor, w: &Tensor) -> Tensor {
        x.conv2d(w, None::<Tensor>, [1, 1], [1, 1], [1, 1], 1)
    }

    #[test]
    fn bf16_runs_convolutions_in_bf16_inside_the_guard_only() {
        tch::manual_seed(1);
        let cpu = Device::Cpu;
        let x = Tensor::rand([1, 4, 6, 6], (Kind::Float, cpu));
        let w = Tensor::rand([3, 4, 3, 3], (Kind::Float, cpu)) - 0.5;
        assert!(!autocast_enabled(cpu));
        let (y, nested_fp32_keeps_bf16) = Precision::Bf16.run(cpu, || {
            let y = conv(&x, &w);
            let nested = Precision::Fp32.run(cpu, || autocast_enabled(cpu));
            // A nested bf16 region restores "on", not "off", when it ends.
            Precision::Bf16.run(cpu, || ());
            (y, nested && autocast_enabled(cpu))
        });
        assert_eq!(y.kind(), Kind::BFloat16);
        assert!(nested_fp32_keeps_bf16);
        assert!(!autocast_enabled(cpu), "the guard restores fp32");
        let exact = conv(&x, &w);
        assert_eq!(exact.kind(), Kind::Float);
        // bf16 keeps 8 significant bits: each product is off by about 2^-8 at most.
        let err = (y.to_kind(Kind::Float) - &exact)
            .abs()
            .max()
            .double_value(&[]);
        let scale = exact.abs().max().double_value(&[]);
        assert!(err > 0.0 && err < 2e-2 * scale, "{err} of {scale}");
    }

    #[test]
    fn bf16_keeps_weights_and_their_gradients_fp32() {
        tch::manual_seed(2);
        let cpu = Device::Cpu;
        let x = Tensor::rand([2, 4, 5, 5], (Kind::Float, cpu));
        let w = (Tensor::rand([2, 4, 3, 3], (Kind::Float, cpu)) - 0.5).set_requires_grad(true);
        // A smooth loss: |y|'s gradient flips sign wherever bf16 rounds y across 0.
        let square_mean = |y: Tensor| (&y * &y).mean(Kind::Float);
        let loss = Precision::Bf16.run(cpu, || square_mean(conv(&x, &w).to_kind(Kind::Float)));
        loss.backward();
        assert_eq!(w.kind(), Kind::Float);
        assert_eq!(w.grad().kind(), Kind::Float);
        // Same gradient as fp32 within bf16's precision.
        let w2 = w.detach().set_requires_grad(true);
        square_mean(conv(&x, &w2)).backward();
        let err = (w.grad() - w2.grad()).abs().max().double_value(&[]);
        let scale = w2.grad().abs().max().double_value(&[]);
        assert!(err < 3e-2 * scale, "{err} of {scale}");
    }

    #[test]
    fn precision_names_parse_and_auto_follows_the_hardware() {
        let cpu = Device::Cpu;
        assert_eq!(Precision::parse("fp32", cpu), Ok(Precision::Fp32));
        assert_eq!(Precision::parse("bf16", cpu), Ok(Precision::Bf16));
        let auto = Precision::parse("auto", cpu).unwrap();
        assert_eq!(auto == Precision::Bf16, cpu_has_bf16());
        assert_eq!(Precision::auto(Device::Cuda(0)), Precision::Bf16);
        let e = Precision::parse("fp16", cpu).unwrap_err();
        assert!(e.contains("fp16") && e.contains("bf16"), "{e}");
        for p in [Precision::Fp32, Precision::Bf16] {
            assert_eq!(Precision::parse(&p.to_string(), cpu), Ok(p));
        }
    }
}
