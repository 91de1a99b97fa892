//! The app ships its typefaces subset to the characters it writes
//! (`assets/fonts`): every character of every string the app can show — the
//! string literals of `src/`, the names and texts of the models and scenarios —
//! must be in them, or it would be drawn as a box.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::BTreeSet;
use std::path::Path;

use egui::epaint::text::{Fonts, TextOptions};
use egui::{FontFamily, FontId};
use haemolab::app::view::fonts;

/// The characters inside `"…"` on the code lines (not comments) of a Rust file.
fn string_literal_chars(source: &str, out: &mut BTreeSet<char>) {
    for line in source.lines() {
        let code = line.trim_start();
        if code.starts_with("//") {
            continue;
        }
        let mut inside = false;
        let mut escaped = false;
        for c in code.chars() {
            match (inside, escaped, c) {
                (true, false, '\\') => escaped = true,
                (true, true, _) => escaped = false,
                (_, false, '"') => inside = !inside,
                (true, false, c) => {
                    out.insert(c);
                }
                _ => {}
            }
        }
    }
}

fn json_string_chars(value: &serde_json::Value, out: &mut BTreeSet<char>) {
    match value {
        serde_json::Value::String(s) => out.extend(s.chars()),
        serde_json::Value::Array(items) => items.iter().for_each(|v| json_string_chars(v, out)),
        serde_json::Value::Object(map) => map.iter().for_each(|(k, v)| {
            out.extend(k.chars());
            json_string_chars(v, out);
        }),
        _ => {}
    }
}

fn visit(dir: &Path, ext: &str, f: &mut dyn FnMut(&Path)) {
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            visit(&path, ext, f);
        } else if path.extension().is_some_and(|e| e == ext) {
            f(&path);
        }
    }
}

fn shown_characters() -> BTreeSet<char> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut chars = BTreeSet::new();
    visit(&root.join("src"), "rs", &mut |p| string_literal_chars(&std::fs::read_to_string(p).unwrap(), &mut chars));
    for dir in ["assets/models", "assets/scenarios", "assets/protocols"] {
        visit(&root.join(dir), "json", &mut |p| {
            let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
            json_string_chars(&value, &mut chars);
        });
    }
    chars.retain(|c| !c.is_control());
    chars
}

/// Characters that are written only to files or the terminal, never drawn:
/// the plain-text folding of super- and subscripts the fonts lack.
const NOT_DRAWN: &[char] = &['ⁿ', 'ᵢ'];

#[test]
fn every_character_the_app_writes_is_in_its_fonts() {
    let mut fonts = Fonts::new(TextOptions::default(), fonts::definitions());
    let chars = shown_characters();
    assert!(
        chars.contains(&'Δ') && chars.contains(&'–') && chars.len() > 100,
        "the scan found {} characters",
        chars.len()
    );
    let missing: Vec<String> = chars
        .iter()
        .filter(|c| !NOT_DRAWN.contains(c))
        .flat_map(|&c| [FontFamily::Proportional, FontFamily::Monospace].map(|family| (c, family)))
        .filter(|(c, family)| !fonts.has_glyph(&FontId::new(14.0, family.clone()), *c))
        .map(|(c, family)| format!("{c:?} (U+{:04X}) in {family:?}", c as u32))
        .collect();
    assert!(missing.is_empty(), "no glyph for: {missing:?}");
}

/// The subset keeps what it must and drops what it may: a character the app
/// never writes (Cyrillic) is gone, so the check above can fail.
#[test]
fn the_subset_has_greek_and_no_cyrillic() {
    let mut fonts = Fonts::new(TextOptions::default(), fonts::definitions());
    let body = FontId::proportional(14.0);
    assert!(fonts.has_glyph(&body, 'λ') && fonts.has_glyph(&body, '≥'));
    assert!(!fonts.has_glyph(&body, 'Ж'), "the subset should not carry Cyrillic");
}
