//! Embeds an rpath to libtorch so the binary and tests run without LD_LIBRARY_PATH, and compiles
//! the autocast and distributed shims (src/ffi/) against libtorch's headers. The binary does not
//! link libtorch's CUDA part: loading it and the CUDA libraries behind it took 0.17 s and 370 MB
//! at every start, GPU or not. `depthfuse::device` opens `libtorch_cuda.so` when a command asks
//! for a CUDA device (its path is `DEPTHFUSE_TORCH_LIB`), and the NCCL backend is a shared library
//! of its own (`libdepthfuse_nccl.so`, which links it) that a GPU process group opens.

use std::path::PathBuf;
use std::process::Command;

fn libtorch_lib_dir() -> Option<PathBuf> {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=VIRTUAL_ENV");
    if let Some(root) = std::env::var_os("LIBTORCH") {
        return Some(PathBuf::from(root).join("lib"));
    }
    // Same interpreter choice as torch-sys with LIBTORCH_USE_PYTORCH=1.
    let python = if std::env::var_os("VIRTUAL_ENV").is_some() {
        "python"
    } else {
        "python3"
    };
    let out = Command::new(python)
        .args([
            "-c",
            "import torch, os; print(os.path.join(os.path.dirname(torch.__file__), 'lib'))",
        ])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

fn main() {
    println!("cargo:rerun-if-changed=src/ffi/autocast.cpp");
    println!("cargo:rerun-if-changed=src/ffi/inference_mode.cpp");
    println!("cargo:rerun-if-changed=src/ffi/profiler.cpp");
    let Some(lib) = libtorch_lib_dir() else {
        panic!(
            "libtorch not found: run `make setup` (or set LIBTORCH, or VIRTUAL_ENV with torch installed)"
        );
    };
    // <root>/lib and <root>/include, in the wheel as in a libtorch archive.
    let include = lib.parent().expect("lib has a parent").join("include");
    cc::Build::new()
        .cpp(true)
        .file("src/ffi/autocast.cpp")
        .file("src/ffi/inference_mode.cpp")
        .file("src/ffi/profiler.cpp")
        .include(&include)
        // libtorch 2.15's c10 headers need C++20.
        .flag("-std=c++20")
        .warnings(false)
        .compile("depthfuse_autocast");
    // c10d (the distributed engine) is inside libtorch_cpu. Its Gloo header includes gloo's,
    // which the wheel lacks; scripts/setup.sh puts them in .venv/gloo-include. Without them the
    // shim is built with no backend (training then runs on one process only).
    println!("cargo:rerun-if-changed=src/ffi/distributed.cpp");
    println!("cargo:rerun-if-env-changed=DEPTHFUSE_GLOO_INCLUDE");
    let gloo = std::env::var_os("DEPTHFUSE_GLOO_INCLUDE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("VIRTUAL_ENV").map(|v| PathBuf::from(v).join("gloo-include")))
        .unwrap_or_else(|| PathBuf::from(".venv/gloo-include"));
    let mut dist = cc::Build::new();
    dist.cpp(true)
        .file("src/ffi/distributed.cpp")
        .include(&include)
        .include(include.join("torch/csrc/api/include"))
        .define("USE_DISTRIBUTED", None)
        // ATen's headers need C++20.
        .flag("-std=c++20")
        .warnings(false);
    if gloo.join("gloo/config.h").is_file() {
        println!(
            "cargo:rerun-if-changed={}",
            gloo.join("gloo/config.h").display()
        );
        dist.include(&gloo)
            .define("USE_C10D_GLOO", None)
            .define("DEPTHFUSE_GLOO", None);
    } else {
        println!(
            "cargo:warning=no gloo headers at {}: distributed training is not built (run make setup)",
            gloo.display()
        );
    }
    // NCCL, for CUDA tensors: ProcessGroupNCCL's headers include CUDA's runtime headers.
    println!("cargo:rerun-if-changed=src/ffi/distributed_nccl.cpp");
    let nvidia = lib
        .parent()
        .and_then(|t| t.parent())
        .map(|sp| sp.join("nvidia"));
    let cuda_include = nvidia.as_ref().map(|n| n.join("cu13/include"));
    let nccl_include = nvidia.as_ref().map(|n| n.join("nccl/include"));
    match (cuda_include, nccl_include) {
        (Some(cuda), Some(nccl))
            if cuda.join("crt/host_config.h").is_file()
                && nccl.join("nccl.h").is_file()
                && lib.join("libtorch_cuda.so").exists() =>
        {
            let so = nccl_library(&lib, &include, &cuda, &nccl);
            dist.define("DEPTHFUSE_NCCL", None).define(
                "DEPTHFUSE_NCCL_SO",
                Some(format!("\"{}\"", so.display()).as_str()),
            );
        }
        _ => println!(
            "cargo:warning=no CUDA/NCCL headers in the venv: distributed training on GPUs (NCCL) is not built"
        ),
    }
    dist.compile("depthfuse_distributed");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    println!("cargo:rustc-env=DEPTHFUSE_TORCH_LIB={}", lib.display());
}

/// Builds src/ffi/distributed_nccl.cpp into `OUT_DIR/libdepthfuse_nccl.so`, linked against
/// libtorch's CUDA part with an rpath to it; returns its path.
fn nccl_library(
    lib: &std::path::Path,
    include: &std::path::Path,
    cuda: &std::path::Path,
    nccl: &std::path::Path,
) -> PathBuf {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let so = out.join("libdepthfuse_nccl.so");
    let compiler = cc::Build::new().cpp(true).get_compiler();
    let status = Command::new(compiler.path())
        .args(["-shared", "-fPIC", "-O2", "-std=c++20", "-w"])
        .args(["-DUSE_C10D_NCCL", "-DUSE_CUDA", "-DUSE_DISTRIBUTED"])
        .arg("-I")
        .arg(include)
        .arg("-I")
        .arg(include.join("torch/csrc/api/include"))
        .arg("-I")
        .arg(cuda)
        .arg("-I")
        .arg(nccl)
        .arg("src/ffi/distributed_nccl.cpp")
        .arg("-o")
        .arg(&so)
        .arg(format!("-L{}", lib.display()))
        .args(["-ltorch_cuda", "-lc10_cuda", "-ltorch_cpu", "-lc10"])
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .status()
        .expect("the C++ compiler runs");
    assert!(status.success(), "building {} failed", so.display());
    so
}
