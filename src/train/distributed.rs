//! Data-parallel training on libtorch's own distributed engine (c10d), as PyTorch's DDP uses it:
//! a TCPStore rendezvous at `MASTER_ADDR:MASTER_PORT`, a Gloo process group on CPU tensors
//! (NCCL on CUDA tensors where built), and the collectives a data-parallel step needs. The C++
//! side is `src/ffi/distributed.cpp`. See docs/distributed.md.
//!
//! The launch environment is torchrun's (`RANK`, `WORLD_SIZE`, `LOCAL_RANK`, `MASTER_ADDR`,
//! `MASTER_PORT`), so torchrun, SLURM (with the wrapper in docs/distributed.md), a Kubernetes
//! job or `depthfuse train --nproc N` all start the same workers.

use crate::error::{Error, Result};
use std::ffi::{CString, c_char, c_int, c_long, c_void};
use std::time::Duration;
use tch::{Device, Kind, Tensor};

unsafe extern "C" {
    fn depthfuse_dist_init(
        backend: *const c_char,
        host: *const c_char,
        bind_host: *const c_char,
        port: c_int,
        rank: c_int,
        world: c_int,
        timeout_ms: c_long,
        err: *mut c_char,
        err_len: c_int,
    ) -> *mut c_void;
    fn depthfuse_dist_allreduce_sum(
        g: *mut c_void,
        ts: *const *mut c_void,
        n: c_int,
        err: *mut c_char,
        err_len: c_int,
    ) -> c_int;
    fn depthfuse_dist_broadcast(
        g: *mut c_void,
        ts: *const *mut c_void,
        n: c_int,
        root: c_int,
        err: *mut c_char,
        err_len: c_int,
    ) -> c_int;
    fn depthfuse_dist_barrier(g: *mut c_void, err: *mut c_char, err_len: c_int) -> c_int;
    fn depthfuse_dist_free(g: *mut c_void);
}

/// Where this process sits in a group, from the launch environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Launch {
    /// This process's rank, 0..world_size.
    pub rank: usize,
    /// Processes in the group.
    pub world_size: usize,
    /// Rank on this machine (picks the GPU).
    pub local_rank: usize,
    /// Host of rank 0's store.
    pub master_addr: String,
    /// Port of rank 0's store.
    pub master_port: u16,
    /// Where rank 0's store listens: `DEPTHFUSE_RDZV_BIND` (`train --rdzv-bind`), else
    /// `MASTER_ADDR`. Never every interface unless asked for (`0.0.0.0`).
    pub bind_addr: String,
}

impl Launch {
    /// The group described by `RANK`, `WORLD_SIZE`, `LOCAL_RANK` (default: `RANK`),
    /// `MASTER_ADDR` (default 127.0.0.1) and `MASTER_PORT` (default 29500), as torchrun sets
    /// them, and [`RDZV_BIND`] (default: `MASTER_ADDR`); None when `WORLD_SIZE` is unset (a
    /// single process).
    ///
    /// # Errors
    /// A variable that is not a number, or a rank outside the world.
    pub fn from_env() -> Result<Option<Launch>> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// [`Launch::from_env`] over any variable lookup (for tests).
    ///
    /// # Errors
    /// As [`Launch::from_env`].
    pub fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<Option<Launch>> {
        let Some(world) = var("WORLD_SIZE") else {
            return Ok(None);
        };
        let num = |name: &str, text: &str| -> Result<usize> {
            text.trim().parse().map_err(|_| {
                Error::Invalid(format!(
                    "launch environment: {name}={text} is not a whole number"
                ))
            })
        };
        let world_size = num("WORLD_SIZE", &world)?;
        let rank = num(
            "RANK",
            &var("RANK").ok_or_else(|| {
                Error::Invalid("launch environment: WORLD_SIZE is set but RANK is not".into())
            })?,
        )?;
        let local_rank = match var("LOCAL_RANK") {
            Some(l) => num("LOCAL_RANK", &l)?,
            None => rank,
        };
        if world_size == 0 || rank >= world_size {
            return Err(Error::Invalid(format!(
                "launch environment: RANK={rank} is outside WORLD_SIZE={world_size}"
            )));
        }
        let master_port = match var("MASTER_PORT") {
            Some(p) => p.trim().parse().map_err(|_| {
                Error::Invalid(format!("launch environment: MASTER_PORT={p} is not a port"))
            })?,
            None => 29500,
        };
        let master_addr = var("MASTER_ADDR").unwrap_or_else(|| "127.0.0.1".into());
        Ok(Some(Launch {
            rank,
            world_size,
            local_rank,
            bind_addr: var(RDZV_BIND).unwrap_or_else(|| master_addr.clone()),
            master_addr,
            master_port,
        }))
    }
}

/// The variable naming the address rank 0's store listens on (set by `train --rdzv-bind`).
pub const RDZV_BIND: &str = "DEPTHFUSE_RDZV_BIND";

/// How long a collective waits for the other ranks before it fails (`DEPTHFUSE_DIST_TIMEOUT`
/// seconds; default 600).
pub fn timeout() -> Duration {
    let s = std::env::var("DEPTHFUSE_DIST_TIMEOUT")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(600);
    Duration::from_secs(s.max(1))
}

/// A joined process group.
pub struct ProcessGroup {
    handle: *mut c_void,
    /// This process's place.
    pub launch: Launch,
}

// SAFETY: c10d's backends are thread-safe; depthfuse calls them from the training thread.
unsafe impl Send for ProcessGroup {}
// SAFETY: as Send.
unsafe impl Sync for ProcessGroup {}

const ERR_LEN: usize = 2048;

fn message(buf: &[u8]) -> String {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

impl ProcessGroup {
    /// Joins the group `launch` describes, on Gloo for `Device::Cpu` and NCCL for CUDA.
    ///
    /// # Errors
    /// The store or a peer cannot be reached within `timeout`, naming this rank and the address.
    pub fn join(launch: Launch, device: Device, timeout: Duration) -> Result<ProcessGroup> {
        let backend = if device.is_cuda() { "nccl" } else { "gloo" };
        let c = |s: &str| {
            CString::new(s).map_err(|_| Error::Invalid(format!("`{s}` holds a NUL byte")))
        };
        let (b, host, bind) = (c(backend)?, c(&launch.master_addr)?, c(&launch.bind_addr)?);
        let mut err = vec![0u8; ERR_LEN];
        // SAFETY: valid C strings and an error buffer of ERR_LEN bytes.
        let handle = unsafe {
            depthfuse_dist_init(
                b.as_ptr(),
                host.as_ptr(),
                bind.as_ptr(),
                launch.master_port as c_int,
                launch.rank as c_int,
                launch.world_size as c_int,
                timeout.as_millis() as c_long,
                err.as_mut_ptr() as *mut c_char,
                ERR_LEN as c_int,
            )
        };
        if handle.is_null() {
            return Err(Error::Invalid(format!(
                "rank {} of {}: cannot join the {backend} group at {}:{}: {}",
                launch.rank,
                launch.world_size,
                launch.master_addr,
                launch.master_port,
                message(&err)
            )));
        }
        Ok(ProcessGroup { handle, launch })
    }

    fn check(&self, rc: c_int, what: &str, err: &[u8]) -> Result<()> {
        if rc == 0 {
            return Ok(());
        }
        Err(Error::Invalid(format!(
            "rank {} of {}: {what} failed (a rank died, hung or cannot be reached): {}",
            self.launch.rank,
            self.launch.world_size,
            message(err)
        )))
    }

    fn pointers(tensors: &[Tensor]) -> Vec<*mut c_void> {
        tensors.iter().map(|t| t.as_ptr() as *mut c_void).collect()
    }

    /// Runs one C collective, handing it an error buffer of ERR_LEN bytes; a non-zero return
    /// becomes an error naming `what` and this rank.
    fn collective(&self, what: &str, call: impl FnOnce(*mut c_char, c_int) -> c_int) -> Result<()> {
        let mut err = vec![0u8; ERR_LEN];
        let rc = call(err.as_mut_ptr() as *mut c_char, ERR_LEN as c_int);
        self.check(rc, what, &err)
    }

    /// Sums each tensor over the ranks, in place.
    ///
    /// # Errors
    /// A peer that died or timed out.
    pub fn all_reduce_sum(&self, tensors: &[Tensor]) -> Result<()> {
        let ptrs = Self::pointers(tensors);
        let n = ptrs.len() as c_int;
        // SAFETY: live tensor handles for the duration of the call; `err` holds `len` bytes.
        self.collective("all-reduce", |err, len| unsafe {
            depthfuse_dist_allreduce_sum(self.handle, ptrs.as_ptr(), n, err, len)
        })
    }

    /// Copies each tensor from rank `root` to every rank, in place.
    ///
    /// # Errors
    /// A peer that died or timed out.
    pub fn broadcast(&self, tensors: &[Tensor], root: usize) -> Result<()> {
        let ptrs = Self::pointers(tensors);
        let n = ptrs.len() as c_int;
        // SAFETY: as all_reduce_sum.
        self.collective("broadcast", |err, len| unsafe {
            depthfuse_dist_broadcast(self.handle, ptrs.as_ptr(), n, root as c_int, err, len)
        })
    }

    /// Waits for every rank.
    ///
    /// # Errors
    /// A peer that died or timed out.
    pub fn barrier(&self) -> Result<()> {
        // SAFETY: `err` holds `len` bytes.
        self.collective("barrier", |err, len| unsafe {
            depthfuse_dist_barrier(self.handle, err, len)
        })
    }

    /// Sums `tensors` over the ranks in buckets of about `bucket_bytes`, as DDP does: each
    /// bucket is flattened into one buffer, reduced in one collective and copied back.
    ///
    /// # Errors
    /// A peer that died or timed out.
    pub fn all_reduce_sum_bucketed(&self, tensors: &[Tensor], bucket_bytes: usize) -> Result<()> {
        let mut start = 0;
        while start < tensors.len() {
            let (mut end, mut bytes) = (start, 0usize);
            while end < tensors.len() && (end == start || bytes < bucket_bytes) {
                bytes += tensors[end].numel() * 4;
                end += 1;
            }
            let group = &tensors[start..end];
            let flat = flatten(group);
            self.all_reduce_sum(std::slice::from_ref(&flat))?;
            unflatten(&flat, group);
            start = end;
        }
        Ok(())
    }
}

impl ProcessGroup {
    /// Copies `tensors` from rank 0 to every rank as one flattened buffer (the network's
    /// variables at the start, BatchNorm's running statistics after each step, as DDP does).
    ///
    /// # Errors
    /// A peer that died or timed out.
    pub fn broadcast_from_lead(&self, tensors: &[Tensor]) -> Result<()> {
        if tensors.is_empty() {
            return Ok(());
        }
        let flat = flatten(tensors);
        self.broadcast(std::slice::from_ref(&flat), 0)?;
        unflatten(&flat, tensors);
        Ok(())
    }

    /// Fails unless `tensors` are bit-identical to rank 0's (every rank calls it at the same
    /// step): the replicas of a data-parallel run must never drift apart.
    ///
    /// # Errors
    /// A replica that differs (naming the rank and the largest difference), or a dead peer.
    pub fn check_replicas(&self, tensors: &[Tensor]) -> Result<()> {
        let mine = flatten(tensors);
        let lead = mine.copy();
        self.broadcast(std::slice::from_ref(&lead), 0)?;
        let differ = (&mine - &lead).abs().max().double_value(&[]);
        if differ != 0.0 {
            return Err(Error::Invalid(format!(
                "rank {} of {}: its weights differ from rank 0's by up to {differ:e}: the replicas drifted apart",
                self.launch.rank, self.launch.world_size
            )));
        }
        Ok(())
    }
}

fn flatten(tensors: &[Tensor]) -> Tensor {
    Tensor::cat(
        &tensors
            .iter()
            .map(|t| t.detach().to_kind(Kind::Float).reshape([-1]))
            .collect::<Vec<_>>(),
        0,
    )
}

fn unflatten(flat: &Tensor, tensors: &[Tensor]) {
    tch::no_grad(|| {
        let mut offset = 0;
        for t in tensors {
            let n = t.numel() as i64;
            let mut dst = t.shallow_clone();
            dst.copy_(&flat.narrow(0, offset, n).view_as(t).to_kind(t.kind()));
            offset += n;
        }
    });
}

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        // SAFETY: the handle came from depthfuse_dist_init and is freed once.
        unsafe { depthfuse_dist_free(self.handle) }
    }
}

/// DDP's default bucket size.
pub const BUCKET_BYTES: usize = 25 << 20;

#[cfg(test)]
mod tests {
    use super::*;

    fn launch(vars: &[(&str, &str)]) -> Result<Option<Launch>> {
        Launch::from_vars(|k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn the_launch_environment_is_torchruns() {
        assert_eq!(launch(&[]).unwrap(), None);
        let l = launch(&[("WORLD_SIZE", "4"), ("RANK", "3"), ("MASTER_ADDR", "node0")])
            .unwrap()
            .unwrap();
        assert_eq!(
            l,
            Launch {
                rank: 3,
                world_size: 4,
                local_rank: 3,
                master_addr: "node0".into(),
                master_port: 29500,
                bind_addr: "node0".into(),
            }
        );
        // A host with several interfaces: the store listens where --rdzv-bind says.
        let l = launch(&[
            ("WORLD_SIZE", "2"),
            ("RANK", "0"),
            ("MASTER_ADDR", "node0"),
            (RDZV_BIND, "10.0.0.5"),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(
            (l.master_addr.as_str(), l.bind_addr.as_str()),
            ("node0", "10.0.0.5")
        );
        let l = launch(&[
            ("WORLD_SIZE", "2"),
            ("RANK", "1"),
            ("LOCAL_RANK", "0"),
            ("MASTER_PORT", "1234"),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(
            (
                l.local_rank,
                l.master_port,
                l.master_addr.as_str(),
                l.bind_addr.as_str()
            ),
            (0, 1234, "127.0.0.1", "127.0.0.1")
        );
        for (vars, says) in [
            (&[("WORLD_SIZE", "2")][..], "RANK is not"),
            (
                &[("WORLD_SIZE", "2"), ("RANK", "2")][..],
                "outside WORLD_SIZE=2",
            ),
            (
                &[("WORLD_SIZE", "two"), ("RANK", "0")][..],
                "WORLD_SIZE=two",
            ),
            (
                &[("WORLD_SIZE", "2"), ("RANK", "0"), ("MASTER_PORT", "99999")][..],
                "MASTER_PORT=99999",
            ),
        ] {
            let err = launch(vars).unwrap_err().to_string();
            assert!(err.contains(says), "{err}");
        }
    }

    #[test]
    fn a_group_that_cannot_rendezvous_fails_naming_the_rank_and_address() {
        // Rank 1 of 2 with nobody serving the store: the join times out with a clear error.
        let l = Launch {
            rank: 1,
            world_size: 2,
            local_rank: 1,
            master_addr: "127.0.0.1".into(),
            master_port: 9, // discard: nothing listens
            bind_addr: "127.0.0.1".into(),
        };
        let err = ProcessGroup::join(l, Device::Cpu, Duration::from_secs(2))
            .err()
            .expect("no store")
            .to_string();
        assert!(
            err.contains("rank 1 of 2") && err.contains("127.0.0.1:9"),
            "{err}"
        );
    }

    #[test]
    fn rank_zero_refuses_a_bind_address_it_cannot_listen_on_naming_it() {
        // 192.0.2.1 (TEST-NET-1) is on no interface of this machine: binding fails before any
        // store starts, and the error says where.
        let l = Launch {
            rank: 0,
            world_size: 2,
            local_rank: 0,
            master_addr: "127.0.0.1".into(),
            master_port: 29999,
            bind_addr: "192.0.2.1".into(),
        };
        let err = ProcessGroup::join(l, Device::Cpu, Duration::from_secs(2))
            .err()
            .expect("no such interface")
            .to_string();
        assert!(err.contains("cannot listen on 192.0.2.1:29999"), "{err}");
    }
}
