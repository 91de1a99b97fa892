//! The documentation stands alone and stays in step with the code: every built-in model has
//! its page in `docs/models/`, every scenario its entry in the catalogue of
//! `docs/scenarios.md` (the app's Help links to both), every relative link in the README,
//! CONTRIBUTING, CHANGELOG and `docs/` points at a file of the repository, and nothing in
//! the repository points outside it or cites a tracker number instead of saying why.
//! Core only: `cargo test --no-default-features --test all docs::`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};

use haemolab::sim::presets;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// Every file under `dir` whose name ends with one of `endings`, skipping build output and
/// installed packages.
fn files_under(dir: &Path, endings: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            if !matches!(name.as_str(), ".git" | "target" | "node_modules" | "dist" | "wheels") {
                files_under(&path, endings, out);
            }
        } else if endings.iter().any(|e| name.ends_with(e)) {
            out.push(path);
        }
    }
}

fn markdown_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md"), root().join("CONTRIBUTING.md"), root().join("CHANGELOG.md")];
    files_under(&root().join("docs"), &[".md"], &mut files);
    files
}

/// The targets of the Markdown links `[text](target)` and images `![alt](target)` in `text`,
/// outside code blocks and code spans.
fn link_targets(text: &str) -> Vec<String> {
    let mut targets = Vec::new();
    let mut in_block = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            continue;
        }
        // Drop code spans: a `](` inside backticks is not a link.
        let plain: String = line.split('`').step_by(2).collect::<Vec<_>>().join("");
        let mut rest = plain.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            targets.push(after[..end].trim().to_owned());
            rest = &after[end..];
        }
    }
    targets
}

/// A heading's anchor as code forges (and the app's docs viewer, web/docs.js) make it: lower
/// case, punctuation dropped, each space a hyphen.
fn slug(heading: &str) -> String {
    let kept: String = heading
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || c.is_whitespace() || *c == '-' || *c == '_')
        .collect();
    kept.trim().chars().map(|c| if c.is_whitespace() { '-' } else { c }).collect()
}

/// The anchors of a Markdown file's headings (outside code blocks).
fn anchors(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_block = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
        } else if !in_block && line.starts_with('#') {
            out.push(slug(line.trim_start_matches('#')));
        }
    }
    out
}

#[test]
fn every_built_in_model_has_a_page() {
    for model in presets::model_names() {
        let page = root().join("docs/models").join(format!("{model}.md"));
        assert!(page.is_file(), "model {model} has no page {}", page.display());
        let index = read(&root().join("docs/models/README.md"));
        assert!(index.contains(&format!("({model}.md)")), "docs/models/README.md does not link to {model}.md");
    }
}

#[test]
fn every_scenario_has_an_entry_in_the_catalogue() {
    let catalogue = read(&root().join("docs/scenarios.md"));
    for (name, _) in presets::SCENARIO_FILES {
        assert!(
            catalogue.contains(&format!("\n#### `{name}`\n")),
            "scenario {name} has no entry in docs/scenarios.md: run python3 .ci/scenario-docs.py"
        );
    }
}

#[test]
fn every_relative_link_points_at_a_file_of_the_repository() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in markdown_files() {
        let dir = file.parent().unwrap_or(Path::new("."));
        let text = read(&file);
        for target in link_targets(&text) {
            if target.starts_with("http://") || target.starts_with("https://") || target.starts_with("mailto:") {
                continue;
            }
            let path = target.split('#').next().unwrap_or("");
            if path.is_empty() {
                // An anchor on the same page.
                checked += 1;
                if !anchors(&text).iter().any(|a| *a == target[1..]) {
                    broken.push(format!(
                        "{}: {target} (no such heading)",
                        file.strip_prefix(root()).unwrap_or(&file).display()
                    ));
                }
                continue;
            }
            checked += 1;
            let resolved = dir.join(path);
            let anchor = target.split_once('#').map(|(_, a)| a);
            if !resolved.exists() {
                broken.push(format!("{}: {target}", file.strip_prefix(root()).unwrap_or(&file).display()));
            } else if !resolved.canonicalize().map(|p| p.starts_with(root().canonicalize().unwrap())).unwrap_or(false) {
                broken.push(format!("{}: {target} (outside the repository)", file.display()));
            } else if let Some(anchor) = anchor.filter(|_| path.ends_with(".md"))
                && !anchors(&read(&resolved)).iter().any(|a| a == anchor)
            {
                broken.push(format!(
                    "{}: {target} (no such heading)",
                    file.strip_prefix(root()).unwrap_or(&file).display()
                ));
            }
        }
    }
    assert!(checked > 100, "only {checked} links found: the link reader is broken");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_link_reader_finds_links_and_skips_code() {
    let text = "see [a](a.md) and ![b](img/b.png#x)\n`not [c](c.md)`\n```\n[d](d.md)\n```\n[e](e.md#f)";
    assert_eq!(link_targets(text), ["a.md", "img/b.png#x", "e.md#f"]);
    assert_eq!(
        slug(" `smith-fitted`: Smith fitted to its own Wiggers targets"),
        "smith-fitted-smith-fitted-to-its-own-wiggers-targets"
    );
    assert_eq!(anchors("# A\n```\n# not a heading\n```\n## B c"), ["a", "b-c"]);
}

#[test]
fn nothing_points_outside_the_repository_or_cites_a_tracker_number() {
    // Built at run time so that this file does not match itself.
    let outside = ["..", "/shared"].concat();
    let tracker = ["iss", "ue "].concat();
    let mut files = markdown_files();
    let code = ["src", "tests", "benches", ".ci", "assets", "web"];
    for dir in code {
        files_under(
            &root().join(dir),
            &[".rs", ".mjs", ".js", ".json", ".py", ".toml", ".sh", ".c", ".md"],
            &mut files,
        );
    }
    for name in [
        "bench",
        "bench-live",
        "desktop",
        "e2e",
        "env.sh",
        "fuzz-long",
        "long-run",
        "python",
        "run",
        "serve",
        "setup",
        "tab-long-run",
        "test",
    ] {
        files.push(root().join(".ci").join(name));
    }
    files.extend(["Cargo.toml", "Trunk.toml", "index.html"].map(|f| root().join(f)));
    let mut found = Vec::new();
    for file in &files {
        let Ok(text) = fs::read_to_string(file) else { continue };
        let shown = file.strip_prefix(root()).unwrap_or(file).display().to_string();
        let is_code = code.iter().any(|d| shown.starts_with(&format!("{d}/")));
        for (n, line) in text.lines().enumerate() {
            if line.contains(&outside) {
                found.push(format!("{shown}:{}: {}", n + 1, line.trim()));
            }
            let lower = line.to_lowercase();
            let cites_number = lower
                .match_indices(&tracker)
                .any(|(at, m)| lower[at + m.len()..].chars().next().is_some_and(|c| c.is_ascii_digit()));
            let tag = (0..10).any(|d| line.contains(&format!("(H{d})")));
            if is_code && (cites_number || tag) {
                found.push(format!("{shown}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(files.len() > 100, "only {} files read", files.len());
    assert!(
        found.is_empty(),
        "lines pointing outside the repository or citing a tracker number:\n{}",
        found.join("\n")
    );
}
