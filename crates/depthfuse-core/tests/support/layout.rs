//! Reading a crate's module structure from its source, for the layout tests of both crates
//! (`tests/layout_core.rs` here, `tests/layout.rs` in the root crate): the top-level modules
//! each file imports (comments and test code left out), checked against a strict stack, and
//! the length of every source file.

#![allow(dead_code)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The most lines a source file may have (test files aside).
pub const MAX_LINES: usize = 1000;

/// Source without comments and without `#[cfg(test)]` modules (test code may reach anywhere).
/// The approach of the root crate's `tests/layout.rs`, also for test modules with a visibility.
pub fn code(text: &str) -> String {
    let mut out = String::new();
    let mut skip_depth: Option<usize> = None;
    let mut depth = 0usize;
    let mut pending_cfg_test = false;
    for line in text.lines() {
        let line = line.split("//").next().unwrap_or("");
        if skip_depth.is_none() && line.trim() == "#[cfg(test)]" {
            pending_cfg_test = true;
            continue;
        }
        if pending_cfg_test && is_inline_mod(line) {
            skip_depth = Some(depth);
        }
        pending_cfg_test = false;
        for c in line.chars() {
            match c {
                '{' => depth += 1,
                '}' => depth = depth.saturating_sub(1),
                _ => {}
            }
        }
        if let Some(d) = skip_depth {
            if depth <= d {
                skip_depth = None;
            }
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// `mod NAME {`, with or without a visibility (`pub(crate) mod tests {`).
pub fn is_inline_mod(line: &str) -> bool {
    let mut rest = line.trim_start();
    if let Some(r) = rest.strip_prefix("pub") {
        rest = match r.trim_start().strip_prefix('(') {
            Some(r) => r.split_once(')').map_or("", |(_, r)| r),
            None => r,
        }
        .trim_start();
    }
    rest.starts_with("mod ") && line.contains('{')
}

pub fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The module path of a source file: `data/folder.rs` -> [data, folder], `robot/bag/mod.rs` ->
/// [robot, bag], `lib.rs` -> [].
pub fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_str().unwrap().to_string())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_string());
    }
    parts
}

/// What the crate root re-exports (`pub use image::{DepthMap, ...}` in lib.rs): name -> module,
/// so `crate::DepthMap` counts as an import of `image`.
pub fn root_reexports(lib: &str) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    for line in code(lib).lines() {
        let Some(rest) = line.trim().strip_prefix("pub use ") else {
            continue;
        };
        let Some((module, names)) = rest.trim_end_matches(';').split_once("::") else {
            continue;
        };
        for name in names.trim_matches(|c| c == '{' || c == '}').split(',') {
            let name = name.trim();
            if !name.is_empty() {
                map.insert(name.to_string(), module.to_string());
            }
        }
    }
    map
}

pub fn ident_at(text: &str) -> String {
    text.chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect()
}

/// The top-level modules a file's code (comments and test modules left out) names through
/// `crate::NAME` or through `super::` chains that climb to the crate root.
pub fn imports(
    text: &str,
    path: &[String],
    reexports: &BTreeMap<String, String>,
) -> BTreeSet<String> {
    let text = code(text);
    let mut out = BTreeSet::new();
    let resolve = |name: String, out: &mut BTreeSet<String>| {
        let module = reexports.get(&name).cloned().unwrap_or(name);
        if !module.is_empty() {
            out.insert(module);
        }
    };
    for (i, _) in text.match_indices("crate::") {
        // Not the tail of another path (`depthfuse_core::...` has no `crate::`, but `$crate::` does).
        if text[..i].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        resolve(ident_at(&text[i + 7..]), &mut out);
    }
    for (i, _) in text.match_indices("super::") {
        if text[..i].ends_with("super::")
            || text[..i].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
        {
            continue;
        }
        let mut rest = &text[i..];
        let mut ups = 0;
        while let Some(r) = rest.strip_prefix("super::") {
            rest = r;
            ups += 1;
        }
        if ups == path.len() {
            resolve(ident_at(rest), &mut out);
        }
    }
    out
}

/// Per top-level module of the crate whose root is `src/ROOT` (`lib.rs`, `main.rs`): the other
/// top-level modules it imports, each with the first file that does. Modules named in `skip`
/// (another crate root's, in the same `src/`) are left out.
pub fn module_graph(
    src: &Path,
    root: &str,
    skip: &[&str],
) -> BTreeMap<String, BTreeMap<String, PathBuf>> {
    let reexports = root_reexports(&std::fs::read_to_string(src.join(root)).unwrap());
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort();
    let mut graph: BTreeMap<String, BTreeMap<String, PathBuf>> = BTreeMap::new();
    for file in &files {
        if file == &src.join(root) {
            continue;
        }
        let path = module_path(src, file);
        let Some(top) = path.first().cloned() else {
            continue; // the other crate root
        };
        if skip.contains(&top.as_str()) {
            continue;
        }
        let deps = graph.entry(top.clone()).or_default();
        // A file that is a test module as a whole (`robot/bag/tests.rs`).
        if file.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(file).unwrap();
        for dep in imports(&text, &path, &reexports) {
            if dep != top {
                deps.entry(dep).or_insert_with(|| file.clone());
            }
        }
    }
    let known: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        deps.retain(|d, _| known.contains(d));
    }
    graph
}

/// Every import that does not point down the stack, as a readable line.
pub fn layering_violations(
    graph: &BTreeMap<String, BTreeMap<String, PathBuf>>,
    layers: &[&str],
    root: &Path,
) -> Vec<String> {
    let rank = |m: &str| layers.iter().position(|l| *l == m);
    let mut bad = Vec::new();
    for module in graph.keys() {
        if rank(module).is_none() {
            bad.push(format!(
                "module `{module}` is not in LAYERS: place it in the stack"
            ));
        }
    }
    for layer in layers {
        if !graph.contains_key(*layer) {
            bad.push(format!(
                "LAYERS names `{layer}`, which is not a module of the crate"
            ));
        }
    }
    for (module, deps) in graph {
        let Some(from) = rank(module) else { continue };
        for (dep, file) in deps {
            let Some(to) = rank(dep) else { continue };
            if to >= from {
                bad.push(format!(
                    "`{module}` imports `{dep}` ({}), but `{dep}` is not below `{module}` in LAYERS",
                    file.strip_prefix(root).unwrap_or(file).display()
                ));
            }
        }
    }
    bad
}

/// The source files under `dirs` over [`MAX_LINES`] lines, with their counts; files that are
/// test modules as a whole (`tests.rs`) are left out.
pub fn long_files(root: &Path, dirs: &[&str]) -> Vec<String> {
    let mut files = Vec::new();
    for d in dirs {
        rust_files(&root.join(d), &mut files);
    }
    files.sort();
    assert!(files.len() > 20, "files found: {files:?}");
    files
        .iter()
        .filter(|f| f.file_name().is_some_and(|n| n != "tests.rs"))
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > MAX_LINES)
                .then(|| format!("{} ({n} lines)", f.strip_prefix(root).unwrap().display()))
        })
        .collect()
}
