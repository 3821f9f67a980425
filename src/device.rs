//! The device a network runs on, from its name: `cpu`, `cuda` or `cuda:N`.

use crate::error::{Error, Result};
use tch::Device;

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
