//! Sharing and export: compact links (`#m=six&s=aortic-stenosis&p=lv.ees:1.2`,
//! a named model and scenario and the parameters changed from it), the long
//! `#scenario=` links of a whole netlist (URL-safe base64; files and old
//! links), netlist parsing with readable errors, CSV of the last beat, and PNG
//! encoding of screenshots (the `png` crate, deflate-compressed).

use std::fmt::Write as _;

use egui_plot::PlotPoint;

use crate::sim::Netlist;

/// The URL fragment key of a whole shared netlist (the long form).
pub const FRAGMENT_KEY: &str = "scenario=";
/// Compact link: the model's key.
pub const MODEL_KEY: &str = "m=";
/// Compact link: the scenario's key (absent: the model as it is).
pub const SCENARIO_KEY: &str = "s=";
/// Compact link: the changed parameters, `path:value` joined by commas.
pub const PARAMS_KEY: &str = "p=";

/// What a compact link names: a built-in model and scenario and the
/// parameters changed from the scenario's values (clinical units).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkScenario {
    /// Model name (`six`).
    pub model: String,
    /// Scenario name (`healthy` when the link names none).
    pub scenario: String,
    /// (parameter path, value); +∞ for a competent valve.
    pub params: Vec<(String, f64)>,
}

/// What a link carries.
#[derive(Clone, Debug, PartialEq)]
pub enum Link {
    /// A built-in scenario with changes.
    Named(LinkScenario),
    /// A whole netlist (a file's scenario, or an old link); boxed, as it is
    /// far larger than a named scenario's few changes.
    Netlist(Box<Netlist>),
}

/// The compact fragment of a built-in scenario with changed parameters:
/// `#m=MODEL[&s=SCENARIO][&p=PATH:VALUE,...]`; values are the shortest text
/// that reads back to the same number (`inf` for +∞).
pub fn compact_fragment(model: &str, scenario: &str, params: &[(String, f64)]) -> String {
    let mut out = format!("#{MODEL_KEY}{model}");
    if scenario != crate::sim::presets::HEALTHY {
        let _ = write!(out, "&{SCENARIO_KEY}{scenario}");
    }
    if !params.is_empty() {
        let list: Vec<String> = params.iter().map(|(path, v)| format!("{path}:{}", number_text(*v))).collect();
        let _ = write!(out, "&{PARAMS_KEY}{}", list.join(","));
    }
    out
}

fn number_text(v: f64) -> String {
    if v == f64::INFINITY { "inf".into() } else { format!("{v}") }
}

/// `%XX` escapes decoded (a browser or a chat program may add them).
pub(super) fn percent_decode(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads a link, a fragment or bare base64: a compact link (checked against
/// the built-in models and scenarios), a long `#scenario=` link, or `Ok(None)`
/// when the text carries no scenario at all. Errors are in plain words.
pub fn parse_link(text: &str) -> Result<Option<Link>, String> {
    let text = text.trim();
    if text.len() > MAX_LINK_BYTES {
        return Err(format!(
            "the link is {:.0} kB long; a HaemoLab link is at most {} kB",
            text.len() as f64 / 1024.0,
            MAX_LINK_BYTES / 1024
        ));
    }
    let field = |key: &str| fragment_parts(text).find_map(|part| part.strip_prefix(key));
    if let Some(model) = field(MODEL_KEY) {
        let model = percent_decode(model);
        let scenario = field(SCENARIO_KEY).map_or(crate::sim::presets::HEALTHY.to_string(), percent_decode);
        return named_link(model, scenario, field(PARAMS_KEY).map(percent_decode).as_deref()).map(Some);
    }
    netlist_from_link(text).map(|n| n.map(|n| Link::Netlist(Box::new(n))))
}

/// The `&`-separated parts of a link's fragment (what follows its `#`; the
/// whole text when it has none), still percent-encoded: the one tokenizer of
/// the share links and the embed keys.
pub fn fragment_parts(text: &str) -> std::str::Split<'_, char> {
    let text = text.trim();
    text.split_once('#').map_or(text, |(_, f)| f).split('&')
}

/// Longest link or fragment \[bytes\]: a 1 MiB model file in base64, and room to spare.
pub const MAX_LINK_BYTES: usize = crate::sim::netlist::MAX_NETLIST_BYTES / 3 * 4 + 64 * 1024;
/// Longest name a link's message quotes \[characters\].
const QUOTED_NAME_CHARS: usize = 60;

/// `name`, cut to [`QUOTED_NAME_CHARS`] characters for a message.
fn quoted(name: &str) -> String {
    match name.char_indices().nth(QUOTED_NAME_CHARS) {
        Some((cut, _)) => format!("{}…", &name[..cut]),
        None => name.to_string(),
    }
}

fn named_link(model: String, scenario: String, params: Option<&str>) -> Result<Link, String> {
    use crate::sim::presets;
    if !presets::model_names().contains(&model.as_str()) {
        return Err(format!(
            "the link is for a model called \"{}\", which this version of HaemoLab does not have (it has {})",
            quoted(&model),
            presets::model_names().join(", ")
        ));
    }
    let known = scenario == presets::HEALTHY || presets::scenarios_for(&model).iter().any(|s| s.name == scenario);
    if !known {
        return Err(format!(
            "the link asks for a scenario \"{}\" that the model {model} does not offer",
            quoted(&scenario)
        ));
    }
    let mut list = Vec::new();
    for item in params.unwrap_or_default().split(',').filter(|i| !i.is_empty()) {
        let Some((path, value)) = item.split_once(':') else {
            return Err(format!("the link is damaged: \"{}\" should read name:value", quoted(item)));
        };
        let v = match value {
            "inf" => f64::INFINITY,
            _ => value.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                format!("the link is damaged: the value of {} (\"{}\") is not a number", quoted(path), quoted(value))
            })?,
        };
        list.push((path.to_string(), v));
    }
    Ok(Link::Named(LinkScenario { model, scenario, params: list }))
}
/// File name of a saved scenario (native: in the working directory).
pub const SCENARIO_FILE: &str = "haemolab-scenario.json";

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";

/// URL-safe base64 (RFC 4648 §5) without padding.
pub fn base64_encode(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk.first().copied().unwrap_or(0),
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        let chars = chunk.len() + 1;
        for k in 0..chars {
            let idx = ((n >> (18 - 6 * k)) & 63) as usize;
            out.push(char::from(ALPHABET[idx]));
        }
    }
    out
}

/// Decodes URL-safe (or standard) base64, padding optional.
pub fn base64_decode(text: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let mut acc: u32 = 0;
    let mut bits = 0;
    for (pos, c) in text.trim().trim_end_matches('=').bytes().enumerate() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'-' | b'+' => 62,
            b'_' | b'/' => 63,
            _ => {
                return Err(format!("the link is damaged: unexpected character {:?} at position {pos}", char::from(c)));
            }
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push(((acc >> bits) & 0xff) as u8);
        }
    }
    if bits >= 6 {
        return Err("the link is damaged: it was cut off".into());
    }
    Ok(out)
}

/// A netlist from JSON text, with a message a person can act on (no parser jargon).
pub fn parse_netlist(text: &str) -> Result<Netlist, String> {
    if let Err(e) = serde_json::from_str::<serde_json::Value>(text) {
        return Err(if e.is_eof() {
            "it is incomplete: the end is missing (was it cut off when copied?)".into()
        } else {
            "it is not a HaemoLab scenario: its text is garbled".into()
        });
    }
    let netlist = Netlist::from_json(text).map_err(|e| {
        let detail = e.message.split(" at line ").next().unwrap_or_default().to_string();
        format!("it is not a HaemoLab scenario this version can read ({detail})")
    })?;
    crate::sim::Network::new(netlist.clone()).map_err(|e| format!("the scenario is not a valid model: {e}"))?;
    Ok(netlist)
}

/// The `#scenario=...` fragment for a netlist.
pub fn fragment_for(netlist: &Netlist) -> String {
    format!("#{FRAGMENT_KEY}{}", base64_encode(netlist.to_json().as_bytes()))
}

/// The netlist in a link, a fragment (`#scenario=...`) or bare base64.
/// `Ok(None)` when the text carries no scenario at all.
pub fn netlist_from_link(text: &str) -> Result<Option<Netlist>, String> {
    let text = text.trim();
    let Some(data) = fragment_parts(text).find_map(|part| part.strip_prefix(FRAGMENT_KEY)) else {
        return if text.contains('#') || text.is_empty() {
            Ok(None)
        } else {
            Err("this is not a HaemoLab link (it has no #m=... or #scenario=...)".into())
        };
    };
    let bytes = base64_decode(data)?;
    let json = String::from_utf8(bytes).map_err(|_| "the link is damaged: its data is not text".to_string())?;
    parse_netlist(&json).map(Some).map_err(|e| format!("the link does not work: {e}"))
}

/// A CSV table: one `time_s` column and one column per trace, one row per sample.
pub fn traces_csv(header: &[String], columns: &[&[PlotPoint]]) -> String {
    let mut out = String::from("time_s");
    for h in header {
        out.push(',');
        out.push_str(h);
    }
    out.push('\n');
    let rows = columns.iter().map(|c| c.len()).min().unwrap_or(0);
    for r in 0..rows {
        let t = columns.first().and_then(|c| c.get(r)).map_or(f64::NAN, |p| p.x);
        let _ = write!(out, "{t:.4}");
        for c in columns {
            let y = c.get(r).map_or(f64::NAN, |p| p.y);
            let _ = write!(out, ",{y}");
        }
        out.push('\n');
    }
    out
}

/// A PNG of an RGBA image (8 bits per channel, `width × height × 4` bytes,
/// rows top to bottom), deflate-compressed with the `png` crate's fast mode
/// (a 1400×900 screenshot of flat plots: a few hundred kB instead of 5 MB).
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> Result<Vec<u8>, String> {
    let expected = width as usize * height as usize * 4;
    if width == 0 || height == 0 || rgba.len() != expected {
        return Err(format!("cannot encode a {width}×{height} PNG from {} bytes (expected {expected})", rgba.len()));
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let fail = |e: png::EncodingError| format!("could not encode the PNG: {e}");
    let mut writer = encoder.write_header().map_err(fail)?;
    writer.write_image_data(rgba).map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(out)
}

/// The pixels of `image` inside `[x0, x1) × [y0, y1)` (in pixels, clamped to
/// the image) as RGBA bytes with their width and height; `None` if empty.
pub fn crop_rgba(image: &egui::ColorImage, x0: usize, y0: usize, x1: usize, y1: usize) -> Option<(u32, u32, Vec<u8>)> {
    let [w, h] = image.size;
    let (x1, y1) = (x1.min(w), y1.min(h));
    if x0 >= x1 || y0 >= y1 {
        return None;
    }
    let mut rgba = Vec::with_capacity((x1 - x0) * (y1 - y0) * 4);
    for y in y0..y1 {
        let row = image.pixels.get(y * w + x0..y * w + x1)?;
        rgba.extend(row.iter().flat_map(|c| c.to_array()));
    }
    Some(((x1 - x0) as u32, (y1 - y0) as u32, rgba))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips() {
        for n in 0..40 {
            let data: Vec<u8> = (0..n).map(|i| (i * 37 + 11) as u8).collect();
            assert_eq!(base64_decode(&base64_encode(&data)).ok(), Some(data));
        }
        assert_eq!(base64_encode(b"Man"), "TWFu");
        assert_eq!(base64_encode(b"Ma"), "TWE");
        assert!(base64_decode("ab$c").is_err());
    }

    #[test]
    fn compact_links_round_trip_and_errors_are_plain() {
        let params = vec![("lv.ees".to_string(), 1.234_567_890_123), ("av.backflow_factor".to_string(), f64::INFINITY)];
        let fragment = compact_fragment("six", "aortic-stenosis", &params);
        assert_eq!(fragment, "#m=six&s=aortic-stenosis&p=lv.ees:1.234567890123,av.backflow_factor:inf");
        let want = Link::Named(LinkScenario { model: "six".into(), scenario: "aortic-stenosis".into(), params });
        assert_eq!(parse_link(&format!("https://example.org/app/{fragment}")), Ok(Some(want.clone())));
        // Percent-escaped by a chat program: the same.
        assert_eq!(parse_link(&fragment.replace(',', "%2C").replace(':', "%3A")), Ok(Some(want)));
        assert_eq!(compact_fragment("three", "healthy", &[]), "#m=three");
        for (bad, says) in [
            ("#m=nine", "does not have"),
            ("#m=three&s=tamponade", "does not offer"),
            ("#m=three&p=lv.ees:abc", "not a number"),
            ("#m=three&p=lv.ees", "name:value"),
            ("#scenario=eyJuYW1lIjog", "cut off"),
        ] {
            let e = parse_link(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
            assert!(!e.contains("line") && !e.contains("column") && !e.contains("EOF"), "{bad}: {e}");
        }
        assert_eq!(parse_link("#other=1"), Ok(None));
    }

    #[test]
    fn png_round_trips_and_compresses() {
        // A plot-like picture: flat background, a few lines, one noisy corner.
        let (w, h) = (300u32, 200u32);
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                let on_line = (x + 2 * y) % 97 < 2 || y == 150;
                let noisy = x < 20 && y < 20;
                let v = if noisy {
                    ((x * 31 + y * 17) % 251) as u8
                } else if on_line {
                    30
                } else {
                    245
                };
                rgba.extend_from_slice(&[v, v, if on_line { 200 } else { v }, 255]);
            }
        }
        let png = encode_png(w, h, &rgba).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert!(png.len() < rgba.len() / 10, "compressed: {} bytes of {}", png.len(), rgba.len());
        let decoder = png::Decoder::new(std::io::Cursor::new(&png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgba);
        assert_eq!(&buf[..info.buffer_size()], &rgba[..], "pixels round-trip exactly");
    }

    #[test]
    fn png_rejects_a_wrong_buffer_size() {
        assert!(encode_png(10, 10, &[0; 399]).unwrap_err().contains("expected 400"));
        assert!(encode_png(0, 10, &[]).is_err());
    }

    #[test]
    fn crop_clamps_to_the_image() {
        let mut image = egui::ColorImage::filled([4, 3], egui::Color32::WHITE);
        image.pixels[4 + 1] = egui::Color32::RED; // (x 1, y 1)
        let (w, h, rgba) = crop_rgba(&image, 1, 1, 99, 99).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(&rgba[..4], &[255, 0, 0, 255]);
        assert!(crop_rgba(&image, 4, 0, 9, 9).is_none());
    }
}
