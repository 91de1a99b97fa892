//! The layer rule, read from the source: no file of `src/` imports a file that
//! imports it back (directly or round a longer loop), and every import points
//! down the layers
//!
//! ```text
//! sim ← app::state ← app::commands ← app::view ← app::panels ← app (mod.rs) ← web
//! sim ← cli/batch
//! ```
//!
//! How it reads the tree (see docs/architecture.md):
//! - `mod name;` lines build the module tree (which file a path names); they are
//!   not imports themselves. `mod name { … }` blocks (the tests) belong to their file.
//! - Imports are the `use` trees and every `crate::…`, `super::…`, `self::…` and
//!   `haemolab::…` path in the code (comments and strings are skipped). A path is
//!   followed module by module to the file that holds it; a name a module brought in
//!   with `use` (a re-export like `sim::Network`) is followed to the file that
//!   defines it.
//!
//! `HAEMOLAB_ARCH_SRC=/some/checkout/src cargo test --test all architecture::` checks
//! another tree (that is how the old, single-folder app was seen to fail).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Imports against the rules that are still tolerated, as (from, to) file pairs
/// relative to `src/`. Printed on every run; the list only ever shrinks.
const ALLOWED: &[(&str, &str)] = &[];

/// The layer a file belongs to, by its place in the tree.
fn layer(file: &str) -> &'static str {
    if file.starts_with("sim/") {
        "sim"
    } else if file.starts_with("app/state/") {
        "state"
    } else if file == "app/commands.rs" {
        "commands"
    } else if file.starts_with("app/view/") {
        "view"
    } else if file.starts_with("app/panels/") {
        "panels"
    } else if file.starts_with("app/") {
        "app"
    } else if file == "cli.rs" || file == "batch.rs" {
        "cli"
    } else if file == "web.rs" || file == "web_mirror.rs" {
        "web"
    } else {
        // lib.rs (declares the modules), main.rs and the Python binding: the tops.
        "top"
    }
}

/// The layers a file of `layer` may import from (its own and those below it).
fn may_import(layer: &str) -> &'static [&'static str] {
    match layer {
        "sim" => &["sim"],
        "state" => &["sim", "state"],
        "commands" => &["sim", "state", "commands"],
        "view" => &["sim", "state", "commands", "view"],
        "panels" => &["sim", "state", "commands", "view", "panels"],
        "app" => &["sim", "state", "commands", "view", "panels", "app"],
        "cli" => &["sim", "cli"],
        "web" => &["sim", "state", "commands", "view", "panels", "app", "web"],
        _ => &["sim", "state", "commands", "view", "panels", "app", "cli", "web", "top"],
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Path,
    Punct(char),
}

/// Tokens with their line numbers; comments, strings, chars, lifetimes and numbers dropped.
fn lex(text: &str) -> Vec<(Tok, usize)> {
    let s: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    let at = |i: usize| s.get(i).copied().unwrap_or('\0');
    while i < s.len() {
        let c = s[i];
        if c == '\n' {
            line += 1;
            i += 1;
        } else if c.is_whitespace() {
            i += 1;
        } else if c == '/' && at(i + 1) == '/' {
            while i < s.len() && s[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < s.len() {
                if s[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if s[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if s[i] == '\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
        } else if (c == 'r' || (c == 'b' && at(i + 1) == 'r')) && {
            let j = if c == 'b' { i + 2 } else { i + 1 };
            let mut k = j;
            while at(k) == '#' {
                k += 1;
            }
            at(k) == '"'
        } {
            // Raw string: r"…", r#"…"#, br"…".
            let mut j = if c == 'b' { i + 2 } else { i + 1 };
            let mut hashes = 0;
            while at(j) == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= s.len() {
                    break;
                }
                if s[j] == '\n' {
                    line += 1;
                }
                if s[j] == '"' && (0..hashes).all(|h| at(j + 1 + h) == '#') {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            i = j;
        } else if c == '"' || (c == 'b' && at(i + 1) == '"') {
            let mut j = if c == 'b' { i + 2 } else { i + 1 };
            while j < s.len() && s[j] != '"' {
                if s[j] == '\\' {
                    j += 1;
                }
                if at(j) == '\n' {
                    line += 1;
                }
                j += 1;
            }
            i = j + 1;
        } else if c == '\'' {
            // A char literal ('a', '\n', '\u{..}') or a lifetime ('a).
            if at(i + 1) == '\\' {
                let mut j = i + 2;
                while j < s.len() && s[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
            } else if at(i + 2) == '\'' {
                i += 3;
            } else {
                i += 1;
                while at(i).is_alphanumeric() || at(i) == '_' {
                    i += 1;
                }
            }
        } else if c.is_ascii_digit() {
            while at(i).is_alphanumeric() || at(i) == '_' || (at(i) == '.' && at(i + 1).is_ascii_digit()) {
                i += 1;
            }
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while at(i).is_alphanumeric() || at(i) == '_' {
                i += 1;
            }
            let word: String = s[start..i].iter().collect();
            // b'x' byte literals.
            if word == "b" && at(i) == '\'' {
                continue;
            }
            out.push((Tok::Ident(word), line));
        } else if c == ':' && at(i + 1) == ':' {
            out.push((Tok::Path, line));
            i += 2;
        } else {
            out.push((Tok::Punct(c), line));
            i += 1;
        }
    }
    out
}

/// A module path: crate name first (`haemolab`, or the binary's own name).
type ModPath = Vec<String>;

/// One file's findings, before resolution.
#[derive(Default)]
struct Parsed {
    /// `mod name;` declarations: (module declaring, child name).
    children: Vec<(ModPath, String)>,
    /// Inline `mod name { … }` modules.
    inline: Vec<ModPath>,
    /// `use` items: (module, path as written, name it binds or `*`, line).
    uses: Vec<(ModPath, Vec<String>, String, usize)>,
    /// The (module, path) of those `use` items that are `pub` (or `pub(…)`).
    pub_uses: Vec<(ModPath, Vec<String>)>,
    /// Other `crate::`/`super::`/`self::`/`haemolab::` paths: (module, path, line).
    refs: Vec<(ModPath, Vec<String>, usize)>,
}

fn ident(t: Option<&(Tok, usize)>) -> Option<&str> {
    match t {
        Some((Tok::Ident(w), _)) => Some(w.as_str()),
        _ => None,
    }
}

/// Expands a use tree starting at `toks[*i]` into (path, bound name) pairs.
fn use_tree(toks: &[(Tok, usize)], i: &mut usize, prefix: &[String], out: &mut Vec<(Vec<String>, String)>) {
    let mut path = prefix.to_vec();
    loop {
        match toks.get(*i).map(|t| &t.0) {
            Some(Tok::Ident(w)) => {
                path.push(w.clone());
                *i += 1;
            }
            Some(Tok::Punct('*')) => {
                *i += 1;
                out.push((path, "*".into()));
                return;
            }
            Some(Tok::Punct('{')) => {
                *i += 1;
                loop {
                    match toks.get(*i).map(|t| &t.0) {
                        Some(Tok::Punct('}')) => {
                            *i += 1;
                            return;
                        }
                        Some(Tok::Punct(',')) => *i += 1,
                        None => return,
                        _ => use_tree(toks, i, &path, out),
                    }
                }
            }
            _ => return,
        }
        match toks.get(*i).map(|t| &t.0) {
            Some(Tok::Path) => *i += 1,
            Some(Tok::Ident(w)) if w == "as" => {
                *i += 1;
                let alias = ident(toks.get(*i)).unwrap_or("_").to_string();
                *i += 1;
                out.push((path, alias));
                return;
            }
            _ => {
                // `use a::b::{self, …}` binds `b` to the module a::b.
                let name = path.last().cloned().unwrap_or_default();
                if name == "self" {
                    path.pop();
                    let n = path.last().cloned().unwrap_or_default();
                    out.push((path, n));
                } else {
                    out.push((path, name));
                }
                return;
            }
        }
    }
}

fn parse(text: &str, module: &ModPath) -> Parsed {
    let toks = lex(text);
    let mut p = Parsed::default();
    // Inline modules open at a brace depth.
    let mut stack: Vec<(ModPath, usize)> = vec![(module.clone(), 0)];
    let mut depth = 0usize;
    let mut i = 0;
    while i < toks.len() {
        let here = stack.last().map(|s| s.0.clone()).unwrap_or_default();
        match &toks[i].0 {
            Tok::Punct('{') => {
                depth += 1;
                i += 1;
            }
            Tok::Punct('}') => {
                depth = depth.saturating_sub(1);
                if stack.len() > 1 && stack.last().is_some_and(|s| s.1 == depth) {
                    stack.pop();
                }
                i += 1;
            }
            Tok::Ident(w) if w == "mod" && ident(toks.get(i + 1)).is_some() => {
                let name = ident(toks.get(i + 1)).unwrap_or_default().to_string();
                match toks.get(i + 2).map(|t| &t.0) {
                    Some(Tok::Punct(';')) => p.children.push((here, name)),
                    Some(Tok::Punct('{')) => {
                        let mut inner = here.clone();
                        inner.push(name);
                        p.inline.push(inner.clone());
                        stack.push((inner, depth));
                        depth += 1;
                        i += 1;
                    }
                    _ => {}
                }
                i += 2;
            }
            Tok::Ident(w) if w == "use" => {
                let line = toks[i].1;
                let public = ident(i.checked_sub(1).and_then(|k| toks.get(k))) == Some("pub")
                    || (i >= 4 && toks[i - 1].0 == Tok::Punct(')') && ident(toks.get(i - 4)) == Some("pub"));
                i += 1;
                if matches!(toks.get(i).map(|t| &t.0), Some(Tok::Path)) {
                    i += 1; // `use ::std::…`
                }
                let mut found = Vec::new();
                use_tree(&toks, &mut i, &[], &mut found);
                for (path, name) in found {
                    if public {
                        p.pub_uses.push((here.clone(), path.clone()));
                    }
                    p.uses.push((here.clone(), path, name, line));
                }
            }
            Tok::Ident(w)
                if matches!(w.as_str(), "crate" | "super" | "self" | "haemolab")
                    && toks.get(i + 1).map(|t| &t.0) == Some(&Tok::Path) =>
            {
                let line = toks[i].1;
                let mut path = vec![w.clone()];
                i += 1;
                while toks.get(i).map(|t| &t.0) == Some(&Tok::Path) {
                    match ident(toks.get(i + 1)) {
                        Some(seg) => {
                            path.push(seg.to_string());
                            i += 2;
                        }
                        None => break,
                    }
                }
                p.refs.push((here, path, line));
            }
            _ => i += 1,
        }
    }
    p
}

/// The source tree: which file each module is in, and the imports between files.
struct Tree {
    /// Module → file (relative to `src/`).
    files: BTreeMap<ModPath, String>,
    /// Module → names its `use` lines bind → the absolute path bound.
    bound: BTreeMap<ModPath, BTreeMap<String, ModPath>>,
    /// (from file, to file) → first line of `from` that imports `to`.
    edges: BTreeMap<(String, String), usize>,
}

impl Tree {
    /// An absolute module path for `path` written in `module`, or None for another crate.
    fn absolute(&self, module: &ModPath, path: &[String]) -> Option<ModPath> {
        let first = path.first()?;
        let (mut abs, rest) = match first.as_str() {
            "crate" => (vec![module[0].clone()], &path[1..]),
            "haemolab" => (vec!["haemolab".to_string()], &path[1..]),
            "self" => (module.clone(), &path[1..]),
            "super" => {
                let mut m = module.clone();
                let mut k = 0;
                while path.get(k).map(String::as_str) == Some("super") {
                    m.pop();
                    k += 1;
                }
                (m, &path[k..])
            }
            seg => {
                // 2018 paths: a child module of this one (`use commands::Command` in mod.rs).
                let mut m = module.clone();
                m.push(seg.to_string());
                if !self.files.contains_key(&m) {
                    return None;
                }
                (module.clone(), path)
            }
        };
        abs.extend(rest.iter().cloned());
        Some(abs)
    }

    /// The file that holds what `abs` names (following re-exports).
    fn file_of(&self, abs: &[String], hops: usize) -> Option<String> {
        let mut module: ModPath = vec![abs.first()?.clone()];
        let mut k = 1;
        while k < abs.len() {
            let mut next = module.clone();
            next.push(abs[k].clone());
            if self.files.contains_key(&next) {
                module = next;
                k += 1;
            } else {
                break;
            }
        }
        if k < abs.len()
            && abs[k] != "*"
            && hops < 16
            && let Some(target) = self.bound.get(&module).and_then(|b| b.get(&abs[k]))
        {
            let mut followed = target.clone();
            followed.extend(abs[k + 1..].iter().cloned());
            if let Some(f) = self.file_of(&followed, hops + 1) {
                return Some(f);
            }
        }
        self.files.get(&module).cloned()
    }
}

/// Reads `src` (lib.rs and every module it declares, main.rs, the Python binding).
fn read_tree(src: &Path) -> Tree {
    let mut files: BTreeMap<ModPath, String> = BTreeMap::new();
    let mut parsed: Vec<(String, Parsed)> = Vec::new();
    let mut todo: VecDeque<(ModPath, PathBuf)> = VecDeque::new();
    todo.push_back((vec!["haemolab".into()], src.join("lib.rs")));
    for (name, file) in [("main", "main.rs"), ("python", "python/src/lib.rs")] {
        if src.join(file).exists() {
            todo.push_back((vec![name.into()], src.join(file)));
        }
    }
    while let Some((module, path)) = todo.pop_front() {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let rel = path.strip_prefix(src).unwrap_or(&path).to_string_lossy().replace('\\', "/");
        files.insert(module.clone(), rel.clone());
        let p = parse(&text, &module);
        let dir = match path.file_name().and_then(|n| n.to_str()) {
            Some("mod.rs" | "lib.rs" | "main.rs") => path.parent().map(Path::to_path_buf).unwrap_or_default(),
            _ => path.with_extension(""),
        };
        for (decl_in, child) in &p.children {
            if decl_in != &module {
                continue; // `mod x;` inside an inline module: not used in this tree.
            }
            let mut m = module.clone();
            m.push(child.clone());
            let flat = dir.join(format!("{child}.rs"));
            let nested = dir.join(child).join("mod.rs");
            todo.push_back((m, if flat.exists() { flat } else { nested }));
        }
        for m in &p.inline {
            files.insert(m.clone(), rel.clone());
        }
        parsed.push((rel, p));
    }
    let mut tree = Tree { files, bound: BTreeMap::new(), edges: BTreeMap::new() };
    let mut bound: BTreeMap<ModPath, BTreeMap<String, ModPath>> = BTreeMap::new();
    for (_, p) in &parsed {
        for (module, path, name, _) in &p.uses {
            if name == "*" || name == "_" {
                continue;
            }
            if let Some(abs) = tree.absolute(module, path) {
                bound.entry(module.clone()).or_default().insert(name.clone(), abs);
            }
        }
    }
    tree.bound = bound;
    // A module's `pub use` of an item of its own child (`pub use network::Network` in
    // sim/mod.rs) is its front door, like the `mod` line: followed, not an import.
    let mut front_door: BTreeSet<(ModPath, ModPath)> = BTreeSet::new();
    for (_, p) in &parsed {
        for (module, path, _, _) in p.uses.iter() {
            if let Some(abs) = tree.absolute(module, path) {
                let mut child = module.clone();
                if let Some(seg) = abs.get(module.len()) {
                    child.push(seg.clone());
                }
                if abs.len() > module.len()
                    && abs.starts_with(module)
                    && tree.files.contains_key(&child)
                    && p.pub_uses.contains(&(module.clone(), path.clone()))
                {
                    front_door.insert((module.clone(), abs));
                }
            }
        }
    }
    let mut edges = BTreeMap::new();
    for (rel, p) in &parsed {
        let written = p
            .uses
            .iter()
            .map(|(m, path, _, line)| (m, path, *line))
            .chain(p.refs.iter().map(|(m, path, line)| (m, path, *line)));
        for (module, path, line) in written {
            let Some(abs) = tree.absolute(module, path) else { continue };
            if front_door.contains(&(module.clone(), abs.clone())) {
                continue;
            }
            let Some(target) = tree.file_of(&abs, 0) else { continue };
            if &target != rel {
                edges.entry((rel.clone(), target)).or_insert(line);
            }
        }
    }
    tree.edges = edges;
    tree
}

/// Groups of files that import each other round a loop (strongly connected, > 1 file).
fn loops(edges: &BTreeMap<(String, String), usize>) -> Vec<Vec<String>> {
    let mut out_of: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        out_of.entry(a).or_default().push(b);
        out_of.entry(b).or_default();
    }
    let reach = |from: &str| {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from];
        while let Some(f) = todo.pop() {
            for &t in out_of.get(f).into_iter().flatten() {
                if seen.insert(t) {
                    todo.push(t);
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&str, BTreeSet<&str>> = out_of.keys().map(|&f| (f, reach(f))).collect();
    let mut groups: Vec<Vec<String>> = Vec::new();
    let mut placed = BTreeSet::new();
    for (&f, r) in &reaches {
        if placed.contains(f) || !r.contains(f) {
            continue;
        }
        let group: Vec<String> = r.iter().filter(|&&g| reaches[g].contains(f)).map(|g| g.to_string()).collect();
        if group.len() > 1 {
            placed.extend(group.iter().cloned());
            groups.push(group);
        }
    }
    groups
}

/// One shortest loop through the group's first file, as "a.rs:12 → b.rs:3 → a.rs".
fn one_loop(group: &[String], edges: &BTreeMap<(String, String), usize>) -> String {
    let start = &group[0];
    let mut prev: BTreeMap<&str, &str> = BTreeMap::new();
    let mut todo = VecDeque::from([start.as_str()]);
    'search: while let Some(f) = todo.pop_front() {
        for (a, b) in edges.keys().filter(|(a, b)| a == f && group.contains(b)) {
            if b == start {
                prev.insert(start, a);
                break 'search;
            }
            if !prev.contains_key(b.as_str()) {
                prev.insert(b, a);
                todo.push_back(b);
            }
        }
    }
    // Walk back from the file that closes the loop to the start, then read it forwards.
    let mut back = Vec::new();
    let mut at = prev.get(start.as_str()).copied();
    while let Some(f) = at {
        if f == start || back.contains(&f) {
            break;
        }
        back.push(f);
        at = prev.get(f).copied();
    }
    back.reverse();
    let mut chain = vec![start.as_str()];
    chain.extend(back);
    let mut text = String::new();
    for (k, f) in chain.iter().enumerate() {
        let next = if k + 1 < chain.len() { chain[k + 1] } else { start.as_str() };
        let line = edges.get(&(f.to_string(), next.to_string())).copied().unwrap_or(0);
        let _ = write!(text, "{f}:{line} → ");
    }
    text + start
}

/// Every violation of the rule in `src`, one line each.
fn violations(src: &Path) -> Vec<String> {
    let tree = read_tree(src);
    let mut found = Vec::new();
    for group in loops(&tree.edges) {
        found.push(format!(
            "import loop among {} files [{}]: {}",
            group.len(),
            group.join(", "),
            one_loop(&group, &tree.edges)
        ));
    }
    for ((from, to), line) in &tree.edges {
        let (lf, lt) = (layer(from), layer(to));
        if !may_import(lf).contains(&lt) && !ALLOWED.contains(&(from.as_str(), to.as_str())) {
            found.push(format!("layer: {from}:{line} ({lf}) imports {to} ({lt})"));
        }
    }
    found
}

fn src_dir() -> PathBuf {
    std::env::var_os("HAEMOLAB_ARCH_SRC")
        .map_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("src"), PathBuf::from)
}

#[test]
fn no_import_loops_and_every_import_points_down_the_layers() {
    let src = src_dir();
    let tree = read_tree(&src);
    assert!(tree.files.len() > 20, "read only {} modules under {}", tree.files.len(), src.display());
    for (from, to) in ALLOWED {
        println!("tolerated for now: {from} imports {to}");
    }
    let found = violations(&src);
    assert!(found.is_empty(), "{} violations in {}:\n{}", found.len(), src.display(), found.join("\n"));
}

/// The checker itself: a made-up tree with one loop and one upward import is caught,
/// and the same tree without them passes.
#[test]
fn the_checker_finds_a_planted_loop_and_an_upward_import() {
    let dir = std::env::temp_dir().join(format!("haemolab-arch-{}", std::process::id()));
    let write = |rel: &str, text: &str| {
        let path = dir.join(rel);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    };
    write("lib.rs", "pub mod sim;\npub mod app;\n");
    write("sim/mod.rs", "pub mod a;\npub mod b;\npub use a::Alpha;\n");
    // A string and a comment naming a module are not imports.
    write("sim/a.rs", "pub struct Alpha;\n// use super::b::Beta;\nconst S: &str = \"super::b::Beta\";\n");
    write("sim/b.rs", "use crate::sim::Alpha;\npub struct Beta;\n#[cfg(test)]\nmod tests {\n    use super::*;\n}\n");
    write("app/mod.rs", "pub mod state;\npub mod view;\n");
    write("app/state/mod.rs", "pub mod core;\n");
    write("app/state/core.rs", "use crate::sim::b::Beta;\npub struct Core;\n");
    write("app/view/mod.rs", "pub mod plots;\npub struct Mark;\n");
    write("app/view/plots.rs", "use crate::app::state::core::Core;\n");
    assert_eq!(violations(&dir), Vec::<String>::new());

    // b → a through the re-export, a → b: a loop; state → view: upward.
    write("sim/a.rs", "pub struct Alpha;\nfn f() -> super::b::Beta { todo!() }\n");
    write("app/state/core.rs", "use crate::sim::b::Beta;\nuse crate::app::view::Mark;\n");
    let found = violations(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(found.len(), 2, "{found:#?}");
    assert_eq!(found[0], "import loop among 2 files [sim/a.rs, sim/b.rs]: sim/a.rs:2 → sim/b.rs:1 → sim/a.rs");
    assert_eq!(found[1], "layer: app/state/core.rs:2 (state) imports app/view/mod.rs (view)");
}
