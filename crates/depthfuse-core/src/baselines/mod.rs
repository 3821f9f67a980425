//! Classical, learning-free completion baselines: nearest-neighbour fill ([`nearest`]) and
//! IP-Basic ([`ipbasic`], Ku, Harakeh & Waslander, CRV 2018). They give the learned models a floor
//! to beat and need no GPU.
//!
//! Both treat a sparse pixel as observed when its depth is finite and > 0 (IP-Basic: > 0.1 m, as
//! in the original). [`Baseline`] is the one list of baselines; the CLI's choices come from
//! [`Baseline::ALL`] and [`Baseline::name`].

pub mod ipbasic;
pub mod nearest;

use crate::error::{Error, Result};
use crate::image::DepthMap;

/// A classical baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Baseline {
    /// Every pixel takes the depth of the nearest observed pixel ([`nearest::fill`]).
    Nearest,
    /// IP-Basic's fast pipeline ([`ipbasic::complete`]).
    IpBasic,
}

impl Baseline {
    /// Every baseline, in the order the CLI lists them.
    pub const ALL: [Baseline; 2] = [Baseline::Nearest, Baseline::IpBasic];

    /// The name used on the command line, in CSV files and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Baseline::Nearest => "nearest",
            Baseline::IpBasic => "ipbasic",
        }
    }

    /// Completes `sparse` into a dense map. `max_depth` (metres) is the data set's largest depth;
    /// only IP-Basic uses it (see [`ipbasic::IpBasicConfig::for_max_depth`]).
    ///
    /// # Errors
    /// [`Error::Invalid`] when `sparse` has no observed pixel, or `max_depth` is not a positive
    /// finite number (IP-Basic).
    pub fn complete(&self, sparse: &DepthMap, max_depth: f32) -> Result<DepthMap> {
        match self {
            Baseline::Nearest => nearest::fill(sparse),
            Baseline::IpBasic => {
                ipbasic::complete(sparse, &ipbasic::IpBasicConfig::for_max_depth(max_depth))
            }
        }
    }
}

impl Baseline {
    /// [`Baseline::complete`] with the largest depth taken from the frame itself
    /// ([`ipbasic::inversion_depth`]): what `eval` and `complete` use.
    ///
    /// # Errors
    /// As [`Baseline::complete`].
    pub fn complete_frame(&self, sparse: &DepthMap) -> Result<DepthMap> {
        self.complete(sparse, ipbasic::inversion_depth(sparse))
    }
}

impl std::fmt::Display for Baseline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Baseline {
    type Err = Error;

    /// Parses a [`Baseline::name`]; the error lists the valid names.
    fn from_str(s: &str) -> Result<Self> {
        Baseline::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Baseline::ALL.iter().map(|b| b.name()).collect();
                Error::spec(
                    s,
                    "baseline",
                    format!("unknown baseline, expected one of {}", names.join(", ")),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_an_error() {
        for b in Baseline::ALL {
            assert_eq!(b.name().parse::<Baseline>().unwrap(), b);
        }
        let err = "bilateral".parse::<Baseline>().unwrap_err().to_string();
        assert!(
            err.contains("bilateral") && err.contains("nearest, ipbasic"),
            "{err}"
        );
    }

    #[test]
    fn every_baseline_densifies_and_rejects_an_empty_map() {
        let mut sparse = DepthMap::zeros(20, 10);
        sparse.set(3, 2, 5.0);
        sparse.set(15, 7, 9.0);
        for b in Baseline::ALL {
            let dense = b.complete(&sparse, 80.0).unwrap();
            assert_eq!((dense.width(), dense.height()), (20, 10));
            assert!(
                dense
                    .data()
                    .iter()
                    .all(|&d| d >= 5.0 - 1e-3 && d <= 9.0 + 1e-3),
                "{b}"
            );
            let err = b
                .complete(&DepthMap::zeros(4, 4), 80.0)
                .unwrap_err()
                .to_string();
            assert!(err.contains("no valid depth points"), "{b}: {err}");
        }
    }
}
