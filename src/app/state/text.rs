//! Text for the screen: the model files' text made drawable with egui's default fonts.

/// Text from the model files made drawable with egui's default fonts (which
/// lack arrows and some mathematical signs).
pub fn plain(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '→' => out.push_str("->"),
            '←' => out.push_str("<-"),
            '↑' => out.push_str("up"),
            '↓' => out.push_str("down"),
            '⁻' | '−' => out.push('-'),
            '⁺' => out.push('+'),
            '′' => out.push('\''),
            '∈' => out.push_str(" in "),
            '∓' => out.push_str("-/+"),
            '≡' => out.push('='),
            '⁽' => out.push('('),
            '⁾' => out.push(')'),
            'ⁿ' => out.push('n'),
            'ᵢ' => out.push('i'),
            _ => out.push(c),
        }
    }
    out
}
