//! The layout of depthfuse-core: its top-level modules form a strict stack (each imports only
//! modules below it in [`LAYERS`], test code aside), and no source file is over
//! [`MAX_LINES`] lines (the checks are in `support/layout.rs`, shared with the root crate).

#[path = "support/layout.rs"]
mod layout;

use layout::{MAX_LINES, imports, layering_violations, long_files, module_graph, root_reexports};
use std::collections::BTreeMap;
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

fn crate_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_top_level_modules_form_a_strict_stack() {
    let root = crate_root();
    let graph = module_graph(&root.join("src"), "lib.rs", &[]);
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
    let long = long_files(&crate_root(), &["src"]);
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
