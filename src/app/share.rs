//! Sharing and export: URL-safe base64 for `#scenario=` links, netlist
//! parsing with readable errors, CSV of the last beat, and PNG encoding of
//! screenshots (the `png` crate, deflate-compressed).

use std::fmt::Write as _;

use egui_plot::PlotPoint;

use crate::sim::Netlist;

/// The URL fragment key of a shared scenario.
pub const FRAGMENT_KEY: &str = "scenario=";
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

/// A netlist from JSON text, with a message a person can act on.
pub fn parse_netlist(text: &str) -> Result<Netlist, String> {
    let netlist = Netlist::from_json(text).map_err(|e| format!("not a HaemoLab scenario: {e}"))?;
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
    let fragment = text.split_once('#').map_or(text, |(_, f)| f);
    let Some(data) = fragment.split('&').find_map(|part| part.strip_prefix(FRAGMENT_KEY)) else {
        return if text.contains('#') || text.is_empty() {
            Ok(None)
        } else {
            Err("this is not a HaemoLab link (it has no #scenario=...)".into())
        };
    };
    let bytes = base64_decode(data)?;
    let json = String::from_utf8(bytes).map_err(|_| "the link is damaged: its data is not text".to_string())?;
    parse_netlist(&json).map(Some).map_err(|e| format!("the link is damaged: {e}"))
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
