//! Legend text: the bundled DejaVu Sans (assets/fonts, a subset with Latin-1, Greek,
//! sub- and superscripts) rasterised by fontdue with coverage anti-aliasing.

use super::Image;
use std::sync::OnceLock;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");

/// The text colour.
pub(super) const INK: [u8; 3] = [20, 20, 20];

fn font() -> Option<&'static fontdue::Font> {
    static PARSED: OnceLock<Option<fontdue::Font>> = OnceLock::new();
    PARSED
        .get_or_init(|| fontdue::Font::from_bytes(FONT, fontdue::FontSettings::default()).ok())
        .as_ref()
}

/// Characters the font lacks are drawn as '?', never dropped silently.
fn shown(c: char) -> char {
    match font() {
        Some(f) if f.has_glyph(c) => c,
        _ => '?',
    }
}

/// Width of `s` at `px` pixels per em.
pub(super) fn width(s: &str, px: f32) -> f32 {
    let Some(f) = font() else { return 0.0 };
    let mut w = 0.0;
    let mut prev: Option<char> = None;
    for c in s.chars().map(shown) {
        if let Some(p) = prev {
            w += f.horizontal_kern(p, c, px).unwrap_or(0.0);
        }
        w += f.metrics(c, px).advance_width;
        prev = Some(c);
    }
    w
}

/// (ascent, descent) at `px`, descent positive below the baseline.
pub(super) fn line(px: f32) -> (f32, f32) {
    font()
        .and_then(|f| f.horizontal_line_metrics(px))
        .map_or((px * 0.8, px * 0.2), |m| (m.ascent, -m.descent))
}

/// Draws `s` with its baseline at `baseline` and its left edge at `x`.
pub(super) fn draw(img: &mut Image, x: f32, baseline: f32, s: &str, px: f32, colour: [u8; 3]) {
    let Some(f) = font() else { return };
    let mut pen = x;
    let mut prev: Option<char> = None;
    for c in s.chars().map(shown) {
        if let Some(p) = prev {
            pen += f.horizontal_kern(p, c, px).unwrap_or(0.0);
        }
        let (m, coverage) = f.rasterize(c, px);
        let left = pen.round() as i64 + m.xmin as i64;
        let top = baseline.round() as i64 - m.ymin as i64 - m.height as i64;
        for row in 0..m.height {
            for col in 0..m.width {
                let a = coverage[row * m.width + col];
                if a > 0 {
                    img.blend(
                        left + col as i64,
                        top + row as i64,
                        colour,
                        a as f32 / 255.0,
                    );
                }
            }
        }
        pen += m.advance_width;
        prev = Some(c);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_bundled_font_parses_and_has_the_legend_characters() {
        let f = super::font().expect("font");
        for c in "ADF, t = 1/32 φ₀₁₂₃₄₅₆₇₈₉ segments: −0.5×10⁻⁴".chars()
        {
            assert!(f.has_glyph(c), "{c:?}");
        }
    }
}
