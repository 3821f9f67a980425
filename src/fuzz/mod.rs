//! A robustness harness for every reader of outside input, on stable Rust: it mutates valid
//! seed inputs (bit flips, truncation, splices, huge declared sizes, wrong bit depth or channels,
//! NaN and Inf) and checks that each reader returns an error naming its input or a valid value,
//! and never panics, hangs or makes an unbounded allocation.
//!
//! `cargo run --release --example fuzz -- --iters 10000` runs it at length (docs/reliability.md
//! has a result); `tests/fuzz.rs` runs a short round of every target with the suite. The
//! targets are in [`targets`]. Everything is a pure function of the seed, so a finding is
//! reproduced by its target, seed and iteration (it is also saved under the crash folder).

pub mod targets;

use crate::error::{Error, Result};
use depthfuse_core::Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// An input: one or more files by relative path (one for a file reader, a whole tree for a
/// dataset layout or a checkpoint folder).
pub type Input = Vec<(String, Vec<u8>)>;

/// What a reader made of an input.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Read, and the value passed the target's checks.
    Accepted,
    /// Refused with this error message (which names the input).
    Rejected(String),
}

/// A reader under test: its seeds and the call that reads an input written under a folder.
pub struct Target {
    /// Name on the command line and in reports.
    pub name: &'static str,
    /// Valid (and deliberately odd) inputs that mutations start from.
    pub seeds: Vec<Input>,
    /// Reads the input written under the folder. `Err` is a finding: a value that fails the
    /// target's checks, or an error that does not name the input.
    pub check: fn(&Path) -> std::result::Result<Verdict, String>,
    /// A single allocation larger than this is a finding ([`ALLOC_LIMIT`] but for a reader whose
    /// library reserves more; the target says why).
    pub alloc_limit: usize,
}

/// A single allocation larger than this is a finding: no input of a few kilobytes needs it
/// (the readers cap declared sizes well below).
pub const ALLOC_LIMIT: usize = 1 << 30;
/// An input that takes longer than this to read is a finding (a hang).
pub const SLOW_SECONDS: f64 = 10.0;

/// A global allocator that records the largest single allocation request (install it with
/// `#[global_allocator]` in the binary that runs the harness; without it allocations are not
/// checked).
pub struct PeakAlloc;

static PEAK: AtomicUsize = AtomicUsize::new(0);
static INSTALLED: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only records the request size.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        INSTALLED.store(1, Ordering::Relaxed);
        PEAK.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr came from System.alloc with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        INSTALLED.store(1, Ordering::Relaxed);
        PEAK.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as alloc.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        PEAK.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: as alloc; ptr came from this allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// How a run is set up.
#[derive(Clone, Debug)]
pub struct Options {
    /// Mutated inputs per target (the seeds themselves are read first, on top).
    pub iters: usize,
    /// Seed of the mutations.
    pub seed: u64,
    /// Run only the targets with these names (None = all).
    pub only: Option<Vec<String>>,
    /// Where inputs that gave a finding are saved (`TARGET-ITER/`), if anywhere.
    pub crash_dir: Option<PathBuf>,
}

/// A finding: an input that made a reader panic, hang, allocate without bound, or return a bad
/// value or an anonymous error.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Finding {
    /// Iteration (0-based; the seeds come first).
    pub iter: usize,
    /// What went wrong.
    pub problem: String,
    /// Where the input was saved, if it was.
    pub saved: Option<PathBuf>,
}

/// One target's result.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TargetReport {
    /// Target name.
    pub name: String,
    /// Inputs tried (seeds included).
    pub inputs: usize,
    /// Inputs read as a valid value.
    pub accepted: usize,
    /// Inputs refused with an error.
    pub rejected: usize,
    /// Panics, hangs, unbounded allocations, bad values, anonymous errors.
    pub findings: Vec<Finding>,
    /// The slowest input, milliseconds.
    pub slowest_ms: f64,
    /// The largest single allocation, bytes (0 when [`PeakAlloc`] is not installed).
    pub largest_alloc: usize,
    /// Why the first seed (always a valid input) was refused, if it was: a broken harness.
    pub first_seed_rejected: Option<String>,
}

/// A whole run's result.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Report {
    /// The mutation seed.
    pub seed: u64,
    /// Per target.
    pub targets: Vec<TargetReport>,
    /// Wall time, seconds.
    pub seconds: f64,
}

impl Report {
    /// Findings over all targets.
    pub fn findings(&self) -> usize {
        self.targets.iter().map(|t| t.findings.len()).sum()
    }

    /// Inputs over all targets.
    pub fn inputs(&self) -> usize {
        self.targets.iter().map(|t| t.inputs).sum()
    }

    /// A Markdown table of the run.
    pub fn table(&self) -> String {
        let mut s = String::from(
            "| target | inputs | accepted | rejected | findings | slowest ms | largest alloc MB |\n|---|---|---|---|---|---|---|\n",
        );
        for t in &self.targets {
            s += &format!(
                "| {} | {} | {} | {} | {} | {:.1} | {:.1} |\n",
                t.name,
                t.inputs,
                t.accepted,
                t.rejected,
                t.findings.len(),
                t.slowest_ms,
                t.largest_alloc as f64 / 1e6
            );
        }
        s += &format!(
            "\n{} inputs in {:.0} s (seed {}), {} findings\n",
            self.inputs(),
            self.seconds,
            self.seed,
            self.findings()
        );
        s
    }
}

/// The message of the last panic, recorded by the hook [`run`] installs.
static PANIC: Mutex<Option<String>> = Mutex::new(None);

thread_local! {
    /// Set on the thread that runs the harness, while it runs.
    static FUZZING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs every selected target: its seeds, then `iters` mutations of them. `progress` is called
/// after each input with the target's name.
///
/// # Errors
/// An unknown target name, or a scratch folder that cannot be written.
pub fn run(opts: &Options, progress: &dyn Fn(&str)) -> Result<Report> {
    let started = Instant::now();
    let scratch = tempdir()?;
    let all = targets::all(&scratch.join("seeds"))?;
    if let Some(only) = &opts.only {
        for name in only {
            if !all.iter().any(|t| t.name == name) {
                let names: Vec<&str> = all.iter().map(|t| t.name).collect();
                return Err(Error::Invalid(format!(
                    "no fuzz target `{name}` (targets: {})",
                    names.join(", ")
                )));
            }
        }
    }
    // Every seed of every target, for splices across formats.
    let pool: Vec<Vec<u8>> = all
        .iter()
        .flat_map(|t| t.seeds.iter().flatten().map(|(_, b)| b.clone()))
        .collect();
    // Panics of the readers under test are recorded, not printed; any other thread's (a test
    // running beside the harness) still reach the hook that was there.
    let previous_hook: std::sync::Arc<dyn Fn(&std::panic::PanicHookInfo<'_>) + Send + Sync> =
        std::panic::take_hook().into();
    let chained = previous_hook.clone();
    std::panic::set_hook(Box::new(move |info| {
        if FUZZING.get() {
            *PANIC.lock().unwrap_or_else(|e| e.into_inner()) = Some(info.to_string());
        } else {
            chained(info);
        }
    }));
    FUZZING.set(true);
    let mut report = Report {
        seed: opts.seed,
        ..Report::default()
    };
    for (t_index, target) in all.iter().enumerate() {
        if opts
            .only
            .as_ref()
            .is_some_and(|o| !o.iter().any(|n| n == target.name))
        {
            continue;
        }
        let mut rng = Rng::fork(opts.seed, t_index as u64);
        let mut tr = TargetReport {
            name: target.name.to_string(),
            ..TargetReport::default()
        };
        let work = scratch.join(target.name);
        for iter in 0..target.seeds.len() + opts.iters {
            let input = match target.seeds.get(iter) {
                Some(seed) => seed.clone(),
                None => {
                    let seed = &target.seeds[rng.below(target.seeds.len())];
                    mutate_input(seed, &pool, &mut rng)
                }
            };
            let problem = try_one(target, &input, &work, &mut tr);
            if let Some(problem) = problem {
                let saved = opts.crash_dir.as_ref().and_then(|d| {
                    let dir = d.join(format!("{}-{iter}", target.name));
                    write_input(&dir, &input).ok().map(|_| dir)
                });
                tr.findings.push(Finding {
                    iter,
                    problem,
                    saved,
                });
            }
            tr.inputs += 1;
            progress(target.name);
        }
        report.targets.push(tr);
    }
    FUZZING.set(false);
    let _ = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| previous_hook(info)));
    report.seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Reads a saved input (a folder under the crash folder) with target `name`, without catching
/// anything: to reproduce a finding with its backtrace.
///
/// # Errors
/// An unknown target, or the target's finding as an error.
pub fn replay(name: &str, input: &Path) -> Result<Verdict> {
    let scratch = tempdir()?;
    let all = targets::all(&scratch.join("seeds"))?;
    let target = all
        .iter()
        .find(|t| t.name == name)
        .ok_or_else(|| Error::Invalid(format!("no fuzz target `{name}`")))?;
    (target.check)(input).map_err(Error::Invalid)
}

/// Reads one input; returns the problem if it is a finding.
fn try_one(target: &Target, input: &Input, work: &Path, tr: &mut TargetReport) -> Option<String> {
    let _ = std::fs::remove_dir_all(work);
    if let Err(e) = write_input(work, input) {
        return Some(format!("the harness could not write the input: {e}"));
    }
    PEAK.store(0, Ordering::Relaxed);
    let t0 = Instant::now();
    let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| (target.check)(work)));
    if tr.inputs == 0
        && let Ok(Ok(Verdict::Rejected(why))) = &outcome
    {
        tr.first_seed_rejected = Some(why.clone());
    }
    let seconds = t0.elapsed().as_secs_f64();
    let peak = PEAK.load(Ordering::Relaxed);
    tr.slowest_ms = tr.slowest_ms.max(seconds * 1e3);
    tr.largest_alloc = tr.largest_alloc.max(peak);
    let problem = match outcome {
        Err(_) => Some(format!(
            "panic: {}",
            PANIC
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .take()
                .unwrap_or_default()
        )),
        Ok(Err(bad)) => Some(bad),
        Ok(Ok(Verdict::Accepted)) => {
            tr.accepted += 1;
            None
        }
        Ok(Ok(Verdict::Rejected(_))) => {
            tr.rejected += 1;
            None
        }
    };
    problem
        .or_else(|| (seconds > SLOW_SECONDS).then(|| format!("took {seconds:.1} s")))
        .or_else(|| {
            (INSTALLED.load(Ordering::Relaxed) == 1 && peak > target.alloc_limit)
                .then(|| format!("allocated {peak} bytes at once"))
        })
}

fn write_input(dir: &Path, input: &Input) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (rel, bytes) in input {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(path, bytes)?;
    }
    Ok(())
}

/// A scratch folder under the system temp dir, removed when dropped.
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tempdir() -> Result<Scratch> {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "depthfuse-fuzz-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| depthfuse_core::Error::io(&dir, e))?;
    Ok(Scratch(dir))
}

/// A mutant of `seed`: mostly one file's bytes changed, sometimes a file removed, emptied or
/// swapped for another's.
fn mutate_input(seed: &Input, pool: &[Vec<u8>], rng: &mut Rng) -> Input {
    let mut input = seed.clone();
    let i = rng.below(input.len());
    match rng.below(20) {
        0 if input.len() > 1 => {
            input.remove(i);
        }
        1 => input[i].1.clear(),
        2 if input.len() > 1 => {
            let j = rng.below(input.len());
            input[i].1 = input[j].1.clone();
        }
        _ => {
            for _ in 0..1 + rng.below(3) {
                mutate_bytes(&mut input[i].1, pool, rng);
            }
            if input[i].1.starts_with(PNG_MAGIC) && rng.chance(0.7) {
                // Most mutants would otherwise stop at a checksum.
                fix_png_crcs(&mut input[i].1);
            }
        }
    }
    input
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

/// Numbers a text mutation puts in place of a number.
const ODD_NUMBERS: [&str; 14] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e309",
    "-1",
    "0",
    "-0",
    "1e30",
    "4294967296",
    "18446744073709551616",
    "99999999999",
    "0.0000001",
    "",
];

/// One mutation of a byte string.
fn mutate_bytes(b: &mut Vec<u8>, pool: &[Vec<u8>], rng: &mut Rng) {
    let n = b.len();
    match rng.below(8) {
        // Bit flips.
        0 if n > 0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(n);
                b[i] ^= 1 << rng.below(8);
            }
        }
        // Interesting bytes.
        1 if n > 0 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(n);
                b[i] = [0u8, 0xff, 0x7f, 0x80, 0x01][rng.below(5)];
            }
        }
        // Truncation.
        2 => b.truncate(rng.below(n + 1)),
        // A splice from any seed of any target.
        3 => {
            let other = &pool[rng.below(pool.len())];
            if !other.is_empty() {
                let (s, len) = range(other.len(), rng);
                let at = rng.below(n + 1);
                let cut = rng.below(n - at + 1);
                b.splice(at..at + cut, other[s..s + len].iter().copied());
            }
        }
        // A chunk repeated.
        4 if n > 0 => {
            let (s, len) = range(n, rng);
            let chunk = b[s..s + len].to_vec();
            let at = rng.below(n + 1);
            b.splice(at..at, chunk);
        }
        // A huge integer over 4 or 8 bytes (declared sizes, lengths, offsets).
        5 if n >= 8 => {
            let v: u64 = [
                u32::MAX as u64,
                0x7fff_ffff,
                0x8000_0000,
                0x0001_0000,
                0,
                u64::MAX,
                1 << 40,
            ][rng.below(7)];
            let at = rng.below(n - 7);
            let bytes = if rng.chance(0.5) {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            let width = if rng.chance(0.5) { 4 } else { 8 };
            let src = if bytes[0] == 0 && width == 4 {
                &bytes[4..]
            } else {
                &bytes[..width]
            };
            b[at..at + width].copy_from_slice(src);
        }
        // A number in a text swapped for an odd one.
        6 => {
            let starts: Vec<usize> = (0..n)
                .filter(|&i| b[i].is_ascii_digit() && (i == 0 || !b[i - 1].is_ascii_alphanumeric()))
                .collect();
            if !starts.is_empty() {
                let s = starts[rng.below(starts.len())];
                let e = (s..n)
                    .find(|&i| !(b[i].is_ascii_digit() || b[i] == b'.' || b[i] == b'e'))
                    .unwrap_or(n);
                let odd = ODD_NUMBERS[rng.below(ODD_NUMBERS.len())];
                b.splice(s..e, odd.bytes());
            }
        }
        // A range removed.
        _ if n > 0 => {
            let (s, len) = range(n, rng);
            b.drain(s..s + len);
        }
        _ => b.push(rng.below(256) as u8),
    }
}

/// A random sub-range (start, length) of a string of length `n` > 0, mostly short.
fn range(n: usize, rng: &mut Rng) -> (usize, usize) {
    let s = rng.below(n);
    let max = (n - s).min(if rng.chance(0.8) { 16 } else { n });
    (s, 1 + rng.below(max))
}

/// Recomputes the CRC of every chunk of a PNG whose framing is intact.
pub fn fix_png_crcs(b: &mut [u8]) {
    let mut at = PNG_MAGIC.len();
    while at + 12 <= b.len() {
        let len = u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]) as usize;
        let Some(end) = (at + 8).checked_add(len).filter(|&e| e + 4 <= b.len()) else {
            return;
        };
        let crc = crc32fast::hash(&b[at + 4..end]);
        b[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixing_crcs_restores_a_png_whose_checksums_were_zeroed() {
        let img =
            ::image::RgbImage::from_fn(5, 3, |x, y| ::image::Rgb([x as u8 * 40, y as u8 * 80, 7]));
        let mut png = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut png),
            ::image::ImageFormat::Png,
        )
        .unwrap();
        let mut broken = png.clone();
        // Zero every chunk's CRC (IHDR's sits at 29..33, IEND's in the last 4 bytes).
        for range in [29..33, png.len() - 4..png.len()] {
            broken[range].fill(0);
        }
        assert_ne!(broken, png);
        fix_png_crcs(&mut broken);
        assert_eq!(broken, png);
    }

    #[test]
    fn mutations_are_a_function_of_the_seed() {
        let seed: Input = vec![("a".into(), b"width = 64\nheight = 48\n".to_vec())];
        let pool = vec![b"splice me".to_vec()];
        let run = |s| {
            let mut rng = Rng::new(s);
            (0..50)
                .map(|_| mutate_input(&seed, &pool, &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        assert!(run(1).iter().any(|m| m != &seed));
    }
}
