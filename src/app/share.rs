//! Sharing and export: URL-safe base64 for `#scenario=` links, netlist
//! parsing with readable errors, CSV of the last beat, and a minimal PNG
//! encoder for screenshots (stored deflate blocks: no compression crate).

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

/// A PNG of an RGBA image (8 bits per channel), uncompressed deflate.
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> Vec<u8> {
    let row = width as usize * 4;
    let mut raw = Vec::with_capacity((row + 1) * height as usize);
    for y in 0..height as usize {
        raw.push(0); // filter: none
        raw.extend_from_slice(rgba.get(y * row..(y + 1) * row).unwrap_or(&[]));
    }
    let mut z = vec![0x78, 0x01];
    let mut blocks = raw.chunks(65_535).peekable();
    if blocks.peek().is_none() {
        z.extend_from_slice(&[1, 0, 0, 0xff, 0xff]);
    }
    while let Some(block) = blocks.next() {
        let last = blocks.peek().is_none();
        let len = block.len() as u16;
        z.push(u8::from(last));
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(block);
    }
    z.extend_from_slice(&adler32(&raw).to_be_bytes());
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    for (kind, data) in [(b"IHDR", &ihdr[..]), (b"IDAT", &z[..]), (b"IEND", &[][..])] {
        png.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let start = png.len();
        png.extend_from_slice(kind);
        png.extend_from_slice(data);
        let crc = crc32(png.get(start..).unwrap_or(&[]));
        png.extend_from_slice(&crc.to_be_bytes());
    }
    png
}

fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in data.chunks(5552) {
        for &x in chunk {
            a += u32::from(x);
            b += a;
        }
        a %= 65_521;
        b %= 65_521;
    }
    (b << 16) | a
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &x in data {
        crc ^= u32::from(x);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
        }
    }
    !crc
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
    fn crc_and_adler_known_values() {
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
        assert_eq!(adler32(b"Wikipedia"), 0x11e6_0398);
    }
}
