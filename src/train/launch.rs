//! How a `train` process takes part in a run ([`role`]): alone; as one rank of a data-parallel
//! group started by torchrun, srun or `--nproc`; or as the `--nproc N` launcher itself, a local
//! process supervisor that starts the N ranks on this machine and waits for them.

use super::distributed::{Launch, ProcessGroup, timeout};
use crate::device::parse_device;
use crate::error::{Error, Result};
use std::sync::Arc;
use tch::Device;

/// Set by `--nproc` in its ranks' environment: the launcher's pid.
const NPROC_PARENT: &str = "DEPTHFUSE_NPROC_PARENT";

/// What this process does.
pub enum Role {
    /// It launched `--nproc N` ranks and they finished: nothing is left to do here.
    Launched,
    /// It trains on `device`, alone (no group) or as one rank of `group`.
    Train {
        /// The device, one GPU per local rank under CUDA.
        device: Device,
        /// The group (None: a single process).
        group: Option<Arc<ProcessGroup>>,
    },
}

impl Role {
    /// Whether this process writes the run folder and shows progress (a single process, or
    /// rank 0).
    pub fn lead(&self) -> bool {
        match self {
            Role::Launched => false,
            Role::Train { group, .. } => group.as_ref().is_none_or(|g| g.launch.rank == 0),
        }
    }
}

/// Decides this process's [`Role`]: with `nproc` > 1 it starts that many ranks of this same
/// command and waits (`launch_local`); under a launcher's environment (`WORLD_SIZE` > 1) it
/// joins the group, its rendezvous store bound to `rdzv_bind` when given.
///
/// # Errors
/// `--nproc` under torchrun or srun, `--nproc 0`, a rank that failed, a group that cannot be
/// joined.
pub fn role(nproc: Option<usize>, rdzv_bind: Option<&str>, device: Device) -> Result<Role> {
    if let Some(n) = nproc {
        if std::env::var_os("WORLD_SIZE").is_some() {
            return Err(Error::Invalid(
                "--nproc starts its own group: leave it out under torchrun or srun (WORLD_SIZE is set)"
                    .into(),
            ));
        }
        if n == 0 {
            return Err(Error::Invalid("--nproc must be at least 1".into()));
        }
        if n > 1 {
            launch_local(n)?;
            return Ok(Role::Launched);
        }
    }
    die_with_launcher();
    let launch = Launch::from_env()?
        .filter(|l| l.world_size > 1)
        .map(|mut l| {
            if let Some(addr) = rdzv_bind {
                l.bind_addr = addr.to_string();
            }
            l
        });
    let mut device = device;
    if let (Some(l), true) = (&launch, device.is_cuda()) {
        // One GPU per local rank, as torchrun's LOCAL_RANK means.
        device = parse_device(&format!("cuda:{}", l.local_rank))?;
    }
    let group = launch
        .map(|l| ProcessGroup::join(l, device, timeout()).map(Arc::new))
        .transpose()?;
    Ok(Role::Train { device, group })
}

/// A rank started by `--nproc` dies with its launcher: a killed launcher leaves no orphaned
/// group training on.
fn die_with_launcher() {
    let Some(parent) = std::env::var(NPROC_PARENT)
        .ok()
        .and_then(|p| p.parse::<i32>().ok())
    else {
        return;
    };
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets this process's parent-death signal.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        if libc::getppid() != parent {
            std::process::exit(1);
        }
    }
}

/// `train --nproc N`: runs this same command as N worker processes on this machine (ranks 0..N,
/// a free local port for the rendezvous), as torchrun would, and waits for them. When one fails,
/// the others are stopped, and the error names the rank.
fn launch_local(n: usize) -> Result<()> {
    let io = |what: &str, e: std::io::Error| Error::Invalid(format!("--nproc {n}: {what}: {e}"));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| io("no free local port", e))?
        .port();
    let exe = std::env::current_exe().map_err(|e| io("cannot find this program", e))?;
    // The same arguments without --nproc N / --nproc=N.
    let mut args: Vec<std::ffi::OsString> = Vec::new();
    let mut skip = false;
    for arg in std::env::args_os().skip(1) {
        if skip {
            skip = false;
            continue;
        }
        match arg.to_str() {
            Some("--nproc") => skip = true,
            Some(a) if a.starts_with("--nproc=") => {}
            _ => args.push(arg),
        }
    }
    // The ranks share this machine's cores: give each its share of libtorch's threads (as
    // torchrun does), unless the caller chose.
    let threads = std::env::var("OMP_NUM_THREADS").unwrap_or_else(|_| {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        (cores / n).max(1).to_string()
    });
    eprintln!("starting {n} ranks (gloo rendezvous at 127.0.0.1:{port}, {threads} threads each)");
    let mut children = Vec::new();
    for rank in 0..n {
        let child = std::process::Command::new(&exe)
            .args(&args)
            .env("OMP_NUM_THREADS", &threads)
            .env(NPROC_PARENT, std::process::id().to_string())
            .env("RANK", rank.to_string())
            .env("LOCAL_RANK", rank.to_string())
            .env("WORLD_SIZE", n.to_string())
            .env("MASTER_ADDR", "127.0.0.1")
            .env("MASTER_PORT", port.to_string())
            .spawn()
            .map_err(|e| io(&format!("starting rank {rank}"), e))?;
        children.push(Some(child));
    }
    let mut failed: Option<String> = None;
    let mut stop_at: Option<std::time::Instant> = None;
    while children.iter().any(Option::is_some) {
        for (rank, slot) in children.iter_mut().enumerate() {
            let Some(child) = slot else { continue };
            let status = child
                .try_wait()
                .map_err(|e| io(&format!("waiting for rank {rank}"), e))?;
            if let Some(status) = status {
                *slot = None;
                if !status.success() && failed.is_none() {
                    use std::os::unix::process::ExitStatusExt;
                    let how = match status.signal() {
                        Some(sig) => format!("was killed by signal {sig}"),
                        None => format!("exited with {status}"),
                    };
                    failed = Some(format!("rank {rank} of {n} {how}"));
                    // The others see the broken group at their next collective; give them
                    // that long to stop cleanly before they are killed.
                    stop_at = Some(std::time::Instant::now() + std::time::Duration::from_secs(30));
                }
            }
        }
        if let Some(t) = stop_at
            && std::time::Instant::now() > t
        {
            for child in children.iter_mut().flatten() {
                let _ = child.kill();
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    match failed {
        Some(why) => Err(Error::Invalid(format!(
            "{why}; the group stopped (resume with --resume --nproc {n})"
        ))),
        None => Ok(()),
    }
}
