//! Where the time goes: libtorch's operator profiler (the one `torch.profiler` drives;
//! src/ffi/profiler.cpp), with a table of self time per operator and a Chrome trace.
//!
//! Self time is an operator's time less that of the operators it called (an `aten::conv2d`
//! that only dispatches to `aten::mkldnn_convolution` has almost none), so the table's rows add
//! up to the profiled time and show the kernels that cost it.

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char};
use std::path::Path;

unsafe extern "C" {
    fn depthfuse_profiler_start() -> *mut c_char;
    fn depthfuse_profiler_stop(trace: *const c_char, error: *mut *mut c_char) -> *mut c_char;
    fn depthfuse_profiler_free(text: *mut c_char);
}

/// Takes ownership of a string the shim allocated.
fn take(text: *mut c_char) -> Option<String> {
    if text.is_null() {
        return None;
    }
    // SAFETY: a NUL-terminated string from the shim, freed once here.
    let s = unsafe { CStr::from_ptr(text) }
        .to_string_lossy()
        .into_owned();
    unsafe { depthfuse_profiler_free(text) };
    Some(s)
}

/// One recorded operator call.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Operator name, e.g. `aten::mkldnn_convolution`.
    pub name: String,
    /// Thread that ran it.
    pub thread: u64,
    /// Start and end, nanoseconds.
    pub start_ns: u64,
    pub end_ns: u64,
    /// Input shapes, e.g. `[1,16,228,304] [16,16,3,3]`.
    pub shapes: String,
}

/// One row of [`self_times`]: an operator (and input shapes, when grouped by them).
#[derive(Clone, Debug, PartialEq)]
pub struct OpTime {
    pub name: String,
    pub shapes: String,
    pub calls: usize,
    /// Time in the operator itself, not in the operators it called (ns).
    pub self_ns: u64,
}

/// Runs `f` with the profiler on and returns its result with the operators it ran; writes a
/// Chrome trace to `trace` when given. One profile at a time per process.
pub fn profile<T>(trace: Option<&Path>, f: impl FnOnce() -> T) -> Result<(T, Vec<Event>)> {
    let trace_c = trace
        .map(|p| CString::new(p.to_string_lossy().as_bytes()))
        .transpose()
        .map_err(|_| Error::Invalid("the trace path contains a NUL byte".into()))?;
    // SAFETY: starts the profiler on this thread; an error comes back as an owned string.
    if let Some(e) = take(unsafe { depthfuse_profiler_start() }) {
        return Err(Error::Invalid(e));
    }
    let out = f();
    let mut error = std::ptr::null_mut();
    // SAFETY: stops the profiler started above; both returned strings are owned by us.
    let text = take(unsafe {
        depthfuse_profiler_stop(
            trace_c.as_ref().map_or(std::ptr::null(), |c| c.as_ptr()),
            &mut error,
        )
    });
    if let Some(e) = take(error) {
        return Err(Error::Invalid(e));
    }
    let events = parse_events(&text.unwrap_or_default())?;
    Ok((out, events))
}

fn parse_events(text: &str) -> Result<Vec<Event>> {
    text.lines()
        .filter(|l| !l.is_empty())
        .map(|line| {
            let f: Vec<&str> = line.split('\t').collect();
            let bad = || Error::Invalid(format!("profiler: unreadable event line {line:?}"));
            if f.len() != 5 {
                return Err(bad());
            }
            let num = |s: &str| s.parse::<u64>().map_err(|_| bad());
            Ok(Event {
                name: f[0].to_string(),
                thread: num(f[1])?,
                start_ns: num(f[2])?,
                end_ns: num(f[3])?,
                shapes: f[4].to_string(),
            })
        })
        .collect()
}

/// Self time per operator (per operator and input shapes when `by_shape`), largest first.
/// Events nest by time on each thread: an event's children are those that start and end
/// inside it, and its self time is its duration less its direct children's.
pub fn self_times(events: &[Event], by_shape: bool) -> Vec<OpTime> {
    let mut sorted: Vec<&Event> = events.iter().collect();
    // Parents before their children: by thread, then start, then the longer first.
    sorted.sort_by_key(|e| (e.thread, e.start_ns, std::cmp::Reverse(e.end_ns)));
    let mut selfs = vec![0u64; sorted.len()];
    // Open events on the current thread: (index, end).
    let mut stack: Vec<(usize, u64)> = Vec::new();
    let mut thread = None;
    for (i, e) in sorted.iter().enumerate() {
        if thread != Some(e.thread) {
            stack.clear();
            thread = Some(e.thread);
        }
        while stack.last().is_some_and(|&(_, end)| end <= e.start_ns) {
            stack.pop();
        }
        let dur = e.end_ns.saturating_sub(e.start_ns);
        selfs[i] = dur;
        if let Some(&(parent, _)) = stack.last() {
            selfs[parent] = selfs[parent].saturating_sub(dur);
        }
        stack.push((i, e.end_ns));
    }
    let mut rows: HashMap<(&str, &str), OpTime> = HashMap::new();
    for (e, &s) in sorted.iter().zip(&selfs) {
        let shapes = if by_shape { e.shapes.as_str() } else { "" };
        let row = rows.entry((&e.name, shapes)).or_insert_with(|| OpTime {
            name: e.name.clone(),
            shapes: shapes.to_string(),
            calls: 0,
            self_ns: 0,
        });
        row.calls += 1;
        row.self_ns += s;
    }
    let mut rows: Vec<OpTime> = rows.into_values().collect();
    rows.sort_by(|a, b| b.self_ns.cmp(&a.self_ns).then(a.name.cmp(&b.name)));
    rows
}

/// A markdown table of the `top` rows of `rows`, with each one's share of `total_ns`, divided
/// by `reps` (the number of profiled repetitions) to give per-call figures.
pub fn table(rows: &[OpTime], total_ns: u64, reps: usize, top: usize) -> String {
    let reps = reps.max(1) as f64;
    let by_shape = rows.iter().any(|r| !r.shapes.is_empty());
    let mut s = String::from(if by_shape {
        "| operator | input shapes | calls | self ms | share |\n|---|---|---|---|---|\n"
    } else {
        "| operator | calls | self ms | share |\n|---|---|---|---|\n"
    });
    for r in rows.iter().take(top) {
        let shapes = if by_shape {
            format!(" {} |", r.shapes)
        } else {
            String::new()
        };
        s.push_str(&format!(
            "| {} |{shapes} {} | {:.2} | {:.1}% |\n",
            r.name,
            (r.calls as f64 / reps).round(),
            r.self_ns as f64 / 1e6 / reps,
            100.0 * r.self_ns as f64 / total_ns.max(1) as f64
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    fn ev(name: &str, thread: u64, start: u64, end: u64) -> Event {
        Event {
            name: name.into(),
            thread,
            start_ns: start,
            end_ns: end,
            shapes: String::new(),
        }
    }

    #[test]
    fn self_time_is_duration_less_direct_children() {
        // conv [0,100] calls conv_impl [10,90], which calls reorder [20,30] and kernel [30,80];
        // then add [100,120]; another thread's op [5,50] is its own.
        let events = vec![
            ev("kernel", 1, 30, 80),
            ev("conv", 1, 0, 100),
            ev("add", 1, 100, 120),
            ev("reorder", 1, 20, 30),
            ev("conv_impl", 1, 10, 90),
            ev("other", 2, 5, 50),
            ev("add", 1, 130, 135),
        ];
        let rows = self_times(&events, false);
        let get = |n: &str| rows.iter().find(|r| r.name == n).unwrap();
        assert_eq!(get("conv").self_ns, 20);
        assert_eq!(get("conv_impl").self_ns, 20);
        assert_eq!(get("reorder").self_ns, 10);
        assert_eq!(get("kernel").self_ns, 50);
        assert_eq!((get("add").calls, get("add").self_ns), (2, 25));
        assert_eq!(get("other").self_ns, 45);
        // Self times add up to the top-level events' durations.
        let total: u64 = rows.iter().map(|r| r.self_ns).sum();
        assert_eq!(total, 100 + 20 + 5 + 45);
        assert_eq!(rows[0].name, "kernel");
    }

    #[test]
    fn profiles_libtorch_operators_with_shapes_and_a_chrome_trace() {
        let dir = tempfile::tempdir().unwrap();
        let trace = dir.path().join("trace.json");
        let x = Tensor::ones([2, 3, 8, 8], (Kind::Float, tch::Device::Cpu));
        let w = Tensor::ones([4, 3, 3, 3], (Kind::Float, tch::Device::Cpu));
        let (y, events) = profile(Some(&trace), || {
            x.conv2d::<Tensor>(&w, None, [1, 1], [1, 1], [1, 1], 1)
                .relu()
        })
        .unwrap();
        assert_eq!(y.size(), [2, 4, 8, 8]);
        let conv = events
            .iter()
            .find(|e| e.name == "aten::conv2d")
            .expect("conv2d recorded");
        assert!(
            conv.shapes.starts_with("[2,3,8,8] [4,3,3,3]"),
            "{}",
            conv.shapes
        );
        assert!(conv.end_ns >= conv.start_ns);
        assert!(events.iter().any(|e| e.name == "aten::relu"));
        // Nothing from before or after the profiled closure.
        assert!(!events.iter().any(|e| e.name == "aten::ones"));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
        assert!(
            json["traceEvents"]
                .as_array()
                .is_some_and(|a| !a.is_empty())
        );
    }

    #[test]
    fn bad_event_lines_and_trace_paths_are_errors() {
        let err = parse_events("aten::add\t1\t5\n").unwrap_err().to_string();
        assert!(
            err.contains("unreadable event line") && err.contains("aten::add"),
            "{err}"
        );
        let err = parse_events("aten::add\tone\t5\t9\t\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unreadable event line"), "{err}");
        let ok = parse_events("aten::add\t1\t5\t9\t[2,3] [2,3]\n").unwrap();
        let want = Event {
            shapes: "[2,3] [2,3]".into(),
            ..ev("aten::add", 1, 5, 9)
        };
        assert_eq!(ok, vec![want]);
        let err = profile(Some(Path::new("a\0b")), || ())
            .unwrap_err()
            .to_string();
        assert!(err.contains("NUL"), "{err}");
    }
}
