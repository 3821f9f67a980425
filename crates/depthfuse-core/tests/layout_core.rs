//! The layout of depthfuse-core: its top-level modules form a strict stack (each imports only
//! modules below it in [`LAYERS`], test code aside), and no source file is over
//! [`MAX_LINES`] lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The top-level modules, lowest first: each may import only those before it.
///
/// `lidar` sits below `data` (the `lidar:` sparsifier), `baselines` and `metrics` below `synth`
/// (its statistics score the classical baselines), `synth` below `robot` (synthetic bags and
/// sequences), and `open` (a dataset from its spec, `synth:` included) above `data` and
/// `synth`, so the data layer knows nothing of the scene generator.
const LAYERS: [&str; 13] = [
    "error",
    "rng",
    "image",
    "lidar",
    "data",
    "baselines",
    "metrics",
    "synth",
    "open",
    "robot",
    "uncertainty",
    "viz",
    "report",
];

/// The most lines a source file may have.
const MAX_LINES: usize = 1000;

/// Source without comments and without `#[cfg(test)]` modules (test code may reach anywhere).
/// The approach of the root crate's `tests/layout.rs`, also for test modules with a visibility.
fn code(text: &str) -> String {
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
fn is_inline_mod(line: &str) -> bool {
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

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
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
fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_str().unwrap().to_string())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib") {
        parts.push(stem.to_string());
    }
    parts
}

/// What the crate root re-exports (`pub use image::{DepthMap, ...}` in lib.rs): name -> module,
/// so `crate::DepthMap` counts as an import of `image`.
fn root_reexports(lib: &str) -> BTreeMap<String, String> {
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

fn ident_at(text: &str) -> String {
    text.chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect()
}

/// The top-level modules a file's code (comments and test modules left out) names through
/// `crate::NAME` or through `super::` chains that climb to the crate root.
fn imports(text: &str, path: &[String], reexports: &BTreeMap<String, String>) -> BTreeSet<String> {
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

/// Per top-level module: the other top-level modules it imports, each with the first file
/// that does.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeMap<String, PathBuf>> {
    let reexports = root_reexports(&std::fs::read_to_string(src.join("lib.rs")).unwrap());
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort();
    let mut graph: BTreeMap<String, BTreeMap<String, PathBuf>> = BTreeMap::new();
    for file in &files {
        let path = module_path(src, file);
        let Some(top) = path.first().cloned() else {
            continue; // lib.rs
        };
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
fn layering_violations(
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

fn crate_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_top_level_modules_form_a_strict_stack() {
    let root = crate_root();
    let graph = module_graph(&root.join("src"));
    assert!(graph.len() >= LAYERS.len(), "modules found: {graph:?}");
    // The arrows the layering exists for.
    assert!(graph["open"].contains_key("data") && graph["open"].contains_key("synth"));
    assert!(graph["synth"].contains_key("data"));
    let bad = layering_violations(&graph, &LAYERS, &root);
    assert!(
        bad.is_empty(),
        "depthfuse-core's layering (lowest first: {}) is broken:\n  {}",
        LAYERS.join(", "),
        bad.join("\n  ")
    );
}

#[test]
fn no_source_file_is_over_the_line_limit() {
    let root = crate_root();
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    files.sort();
    assert!(files.len() > 20, "files found: {files:?}");
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > MAX_LINES)
                .then(|| format!("{} ({n} lines)", f.strip_prefix(&root).unwrap().display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "source files over {MAX_LINES} lines (split them by subject): {}",
        long.join(", ")
    );
}

#[test]
fn the_checks_find_upward_imports_and_ignore_tests_and_comments() {
    let reexports = root_reexports("pub use image::{DepthMap, Rgb};\npub use rng::Rng;\n");
    assert_eq!(reexports["Rgb"], "image");
    assert_eq!(reexports["Rng"], "rng");
    let path = vec!["data".to_string(), "folder".to_string()];
    let text = "use crate::lidar::X;\n// crate::synth\n/// [`crate::viz`]\nfn f(_: crate::Rgb) {}\n\
                use super::super::metrics;\nuse super::Split;\n#[cfg(test)]\nmod tests {\n    use crate::report;\n}\n\
                #[cfg(test)]\npub(crate) mod more_tests {\n    use crate::open;\n}\n";
    let found: Vec<String> = imports(text, &path, &reexports).into_iter().collect();
    assert_eq!(found, ["image", "lidar", "metrics"]);
    // An upward edge and an unplaced module are both reported, naming the file.
    let graph: BTreeMap<String, BTreeMap<String, PathBuf>> = [
        ("a", vec![]),
        ("b", vec![("a", "src/b.rs")]),
        ("c", vec![("b", "src/c/mod.rs")]),
        ("d", vec![]),
    ]
    .into_iter()
    .map(|(m, deps)| {
        (
            m.to_string(),
            deps.into_iter()
                .map(|(d, f)| (d.to_string(), PathBuf::from(f)))
                .collect(),
        )
    })
    .collect();
    assert!(layering_violations(&graph, &["a", "b", "c", "d"], Path::new("")).is_empty());
    let bad = layering_violations(&graph, &["a", "c", "b"], Path::new(""));
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(bad[0].contains("`d` is not in LAYERS"), "{bad:?}");
    assert!(
        bad[1].contains("`c` imports `b` (src/c/mod.rs)") && bad[1].contains("not below"),
        "{bad:?}"
    );
}
