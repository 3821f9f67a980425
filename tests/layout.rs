//! The layout docs/architecture.md states, for the root crate: the library's top-level modules
//! form a strict stack ([`LIB_LAYERS`]: utilities, then model < infer < eval < train), the
//! commands live in the binary and not in the library ([`BIN_LAYERS`]), `main.rs` only parses
//! and dispatches, and no source file of either crate is over the line limit. The checks are
//! the core crate's (`crates/depthfuse-core/tests/support/layout.rs`).

#[path = "../crates/depthfuse-core/tests/support/layout.rs"]
mod layout;

use layout::{MAX_LINES, layering_violations, long_files, module_graph};
use std::path::{Path, PathBuf};

/// The library's top-level modules, lowest first: each may import only those before it.
/// The live node runs inference only; training sits above evaluation because it validates
/// through it; `fuzz` (a test harness
/// behind a feature) reads through everything.
const LIB_LAYERS: [&str; 14] = [
    "error",
    "precision",
    "device",
    "convert",
    "ui",
    "profile",
    "optim",
    "loader",
    "model",
    "infer",
    "node",
    "eval",
    "train",
    "fuzz",
];

/// The binary's modules (declared in `main.rs`), lowest first: the work behind three commands,
/// then the commands.
const BIN_LAYERS: [&str; 4] = ["bench", "demo", "reproduce", "cmd"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn check(layers: &[&str], crate_root: &str, skip: &[&str]) {
    let root = root();
    let graph = module_graph(&root.join("src"), crate_root, skip);
    let bad = layering_violations(&graph, layers, &root);
    assert!(
        bad.is_empty(),
        "the layering of src/{crate_root} (lowest first: {}) is broken:\n  {}",
        layers.join(", "),
        bad.join("\n  ")
    );
}

#[test]
fn the_library_modules_form_a_strict_stack() {
    check(&LIB_LAYERS, "lib.rs", &BIN_LAYERS);
    let graph = module_graph(&root().join("src"), "lib.rs", &BIN_LAYERS);
    // The arrows the stack exists for.
    assert!(graph["infer"].contains_key("model") && graph["eval"].contains_key("infer"));
    assert!(graph["train"].contains_key("eval") && graph["train"].contains_key("model"));
}

#[test]
fn the_commands_are_the_binarys_not_the_librarys() {
    let lib = std::fs::read_to_string(root().join("src/lib.rs")).unwrap();
    for m in BIN_LAYERS {
        assert!(
            !lib.contains(&format!("mod {m};")),
            "src/lib.rs declares `{m}`: commands belong to the binary (src/main.rs)"
        );
    }
    let main = std::fs::read_to_string(root().join("src/main.rs")).unwrap();
    for m in BIN_LAYERS {
        assert!(
            main.contains(&format!("mod {m};")),
            "src/main.rs lacks `mod {m};`"
        );
    }
    let lib_modules: Vec<&str> = LIB_LAYERS.to_vec();
    check(&BIN_LAYERS, "main.rs", &lib_modules);
}

#[test]
fn main_only_parses_and_dispatches() {
    let main = std::fs::read_to_string(root().join("src/main.rs")).unwrap();
    let lines = main.lines().count();
    assert!(lines < 300, "src/main.rs has {lines} lines");
}

#[test]
fn no_source_file_of_either_crate_is_over_the_line_limit() {
    let root = root();
    let long = long_files(&root, &["src", "examples", "crates/depthfuse-core/src"]);
    assert!(
        long.is_empty(),
        "source files over {MAX_LINES} lines (split them by subject): {}",
        long.join(", ")
    );
    assert!(Path::new(&root.join("src/infer/mod.rs")).is_file());
}
