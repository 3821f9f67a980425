//! The device a network runs on, from its name: `cpu`, `cuda` or `cuda:N`; and libtorch's CUDA
//! part, which the binary does not link: it is opened on the first CUDA request, so a CPU run
//! never loads CUDA's libraries (they cost 0.17 s and 370 MB at start).

use crate::error::{Error, Result};
use std::sync::OnceLock;
use tch::Device;

/// Where libtorch's libraries are (the build's).
const TORCH_LIB: &str = env!("DEPTHFUSE_TORCH_LIB");

/// Opens libtorch's CUDA part (once; its static initialisers register the CUDA backend with
/// libtorch). Ok when it is loaded; else why not (a CPU-only libtorch, or CUDA's libraries
/// missing). Whether a GPU is there is [`tch::Cuda::is_available`]'s to say, after this.
pub fn load_cuda() -> std::result::Result<(), String> {
    static LOADED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let path = std::path::Path::new(TORCH_LIB).join("libtorch_cuda.so");
            if !path.exists() {
                return Err(format!(
                    "{}: no such file (a CPU-only libtorch)",
                    path.display()
                ));
            }
            let c = std::ffi::CString::new(path.to_string_lossy().as_bytes())
                .map_err(|e| e.to_string())?;
            // SAFETY: dlopen with a NUL-terminated path; the handle is kept for the process.
            let handle = unsafe { libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
            if handle.is_null() {
                // SAFETY: dlerror returns a NUL-terminated message after a failed dlopen.
                let why = unsafe { std::ffi::CStr::from_ptr(libc::dlerror()) };
                return Err(format!("{}: {}", path.display(), why.to_string_lossy()));
            }
            Ok(())
        })
        .clone()
}

/// `cuda:0` when a GPU is there, else the CPU (`tch::Device::cuda_if_available` after loading
/// libtorch's CUDA part).
pub fn cuda_if_available() -> Device {
    if load_cuda().is_ok() {
        Device::cuda_if_available()
    } else {
        Device::Cpu
    }
}

/// Parses `cpu`, `cuda` or `cuda:N`, checking that CUDA is there.
///
/// # Errors
/// [`Error::Invalid`] for another name or a CUDA device this machine does not have.
pub fn parse_device(s: &str) -> Result<Device> {
    let device = match s {
        "cpu" => Device::Cpu,
        "cuda" => Device::Cuda(0),
        other => match other.strip_prefix("cuda:").and_then(|n| n.parse().ok()) {
            Some(n) => Device::Cuda(n),
            None => {
                return Err(Error::Invalid(format!(
                    "`{s}`: expected cpu, cuda or cuda:N"
                )));
            }
        },
    };
    if let Device::Cuda(_) = device
        && let Err(why) = load_cuda()
    {
        return Err(Error::Invalid(format!(
            "`{s}`: this libtorch's CUDA part cannot be loaded: {why}"
        )));
    }
    if let Device::Cuda(n) = device
        && (!tch::Cuda::is_available() || n as i64 >= tch::Cuda::device_count())
    {
        return Err(Error::Invalid(format!(
            "`{s}`: CUDA device not available ({} found)",
            tch::Cuda::device_count()
        )));
    }
    Ok(device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuda_loads_on_request_and_registers_its_backend() {
        load_cuda().expect("the wheel's libtorch has a CUDA part");
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
        assert!(maps.contains("libtorch_cuda.so"));
        if !tch::Cuda::is_available() {
            // With the backend registered, a CUDA tensor fails for want of a GPU or driver, not
            // for want of a CUDA backend ("Could not run ... with arguments from the 'CUDA'
            // backend").
            let err = tch::Tensor::f_zeros([1], (tch::Kind::Float, Device::Cuda(0)))
                .unwrap_err()
                .to_string();
            eprintln!("a CUDA tensor without a GPU: {err}");
            assert!(!err.contains("from the 'CUDA' backend"), "{err}");
            assert_eq!(cuda_if_available(), Device::Cpu);
        }
    }

    #[test]
    fn device_parsing() {
        assert_eq!(parse_device("cpu").unwrap(), Device::Cpu);
        assert!(parse_device("tpu").is_err());
        if !tch::Cuda::is_available() {
            assert!(
                parse_device("cuda")
                    .unwrap_err()
                    .to_string()
                    .contains("not available")
            );
        }
    }
}
