//! docs/cli.md, the command-line reference, is generated from the binary's own help by
//! scripts/cli_docs.sh. This test builds the same text by the same rule (written at the top of
//! the script; the page's header is read from the script, so it lives in one place) from this
//! build's binary, and fails when the page differs: a flag, command or doc comment changed
//! without the page being regenerated.

use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `depthfuse ARGS --help` as the script takes it: plain text (no colour), the spaces at the end
/// of each line removed, the empty lines at the end dropped.
fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .args(args)
        .arg("--help")
        .env("NO_COLOR", "1")
        .env_remove("CLICOLOR_FORCE")
        .output()
        .expect("the depthfuse binary runs");
    assert!(
        out.status.success(),
        "depthfuse {} --help failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("help is UTF-8");
    let mut lines: Vec<&str> = text.lines().map(str::trim_end).collect();
    while lines.last() == Some(&"") {
        lines.pop();
    }
    lines.join("\n")
}

/// The commands `depthfuse --help` lists under "Commands:", in order, without clap's `help`.
fn commands(top: &str) -> Vec<String> {
    top.lines()
        .skip_while(|l| *l != "Commands:")
        .skip(1)
        .take_while(|l| !l.is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(String::from)
        .collect()
}

/// The page's header: the here-document of scripts/cli_docs.sh (`cat <<'EOF'` ... `EOF`).
fn header() -> String {
    let script = std::fs::read_to_string(root().join("scripts/cli_docs.sh"))
        .expect("scripts/cli_docs.sh is readable");
    let start = script
        .find("cat <<'EOF'\n")
        .expect("scripts/cli_docs.sh holds the header in a here-document")
        + "cat <<'EOF'\n".len();
    let len = script[start..]
        .find("\nEOF\n")
        .expect("the header's here-document ends with EOF");
    script[start..start + len].to_string()
}

/// The page as scripts/cli_docs.sh writes it.
fn expected() -> String {
    let top = help(&[]);
    let mut page = header();
    // The script's command substitution drops the header's trailing newlines; the blocks follow
    // one empty line after it.
    page.truncate(page.trim_end_matches('\n').len());
    page.push_str("\n\n");
    page.push_str(&format!("## `depthfuse`\n\n```text\n{top}\n```\n"));
    for c in commands(&top) {
        page.push_str(&format!(
            "\n## `depthfuse {c}`\n\n```text\n{}\n```\n",
            help(&[&c])
        ));
    }
    page
}

#[test]
fn docs_cli_md_is_the_binarys_help() {
    let path = root().join("docs/cli.md");
    let actual = std::fs::read_to_string(&path).unwrap_or_default();
    let expected = expected();
    if actual != expected {
        let first = actual
            .lines()
            .zip(expected.lines())
            .position(|(a, e)| a != e)
            .unwrap_or_else(|| actual.lines().count().min(expected.lines().count()));
        panic!(
            "docs/cli.md is out of date: run bash scripts/cli_docs.sh\n\
             (first difference at line {}: the page has {:?}, the binary's help gives {:?})",
            first + 1,
            actual.lines().nth(first).unwrap_or("<end of file>"),
            expected.lines().nth(first).unwrap_or("<end of file>"),
        );
    }
}

#[test]
fn every_listed_command_is_documented() {
    let top = help(&[]);
    let listed = commands(&top);
    assert!(
        listed.len() >= 10,
        "too few commands parsed from --help: {listed:?}"
    );
    for c in ["synth", "train", "eval", "complete", "demo", "bench"] {
        assert!(listed.iter().any(|l| l == c), "{c} missing from {listed:?}");
    }
}
