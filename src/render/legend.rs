//! The legend: a column at the right with a title in words ("ADF, t = 1/2", "φ₁₂",
//! "segments: 7"), and a colour bar with its range in plain numbers, or a swatch per segment.

use super::{Image, text};

/// "2", "1/2", "1/32", "3/4", or a plain number.
pub fn format_t(t: f64) -> String {
    if !t.is_finite() || t <= 0.0 {
        return plain_number(t);
    }
    let near = |x: f64| (x - x.round()).abs() <= 1e-9 * x.abs().max(1.0);
    if near(t) && t.round() < 1e6 {
        return format!("{}", t.round() as u64);
    }
    if near(1.0 / t) && (1.0 / t).round() <= 1e6 {
        return format!("1/{}", (1.0 / t).round() as u64);
    }
    for q in 2..=64u64 {
        if near(t * q as f64) {
            return format!("{}/{q}", (t * q as f64).round() as u64);
        }
    }
    plain_number(t)
}

/// The legend title of the ADF at `t`: "ADF, t = 1/2".
pub fn adf_label(t: f64) -> String {
    format!("ADF, t = {}", format_t(t))
}

/// The legend title of eigenvector `i`: "φ₁₂".
pub fn eigenvector_label(i: usize) -> String {
    const SUB: [char; 10] = ['₀', '₁', '₂', '₃', '₄', '₅', '₆', '₇', '₈', '₉'];
    let digits: String = i
        .to_string()
        .chars()
        .map(|c| SUB[c.to_digit(10).unwrap_or(0) as usize])
        .collect();
    format!("φ{digits}")
}

/// Three significant digits without an exponent from 0.001 to 10⁶ ("0.00123", "1.5",
/// "2048"), else "1.23×10⁻⁵"; a true minus sign.
pub fn plain_number(v: f64) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    let sign = if v < 0.0 { "−" } else { "" };
    let a = v.abs();
    if a.is_infinite() {
        return format!("{sign}∞");
    }
    if a == 0.0 {
        return "0".into();
    }
    let exp = a.log10().floor() as i32;
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (-3..6).contains(&exp) {
        let decimals = (2 - exp).max(0) as usize;
        return format!("{sign}{}", trim(format!("{a:.decimals$}")));
    }
    let mut mantissa = a / 10f64.powi(exp);
    let mut exp = exp;
    if format!("{mantissa:.2}").starts_with("10") {
        mantissa /= 10.0;
        exp += 1;
    }
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let power: String = exp
        .unsigned_abs()
        .to_string()
        .chars()
        .map(|c| SUP[c.to_digit(10).unwrap_or(0) as usize])
        .collect();
    format!(
        "{sign}{}×10{}{power}",
        trim(format!("{mantissa:.2}")),
        if exp < 0 { "⁻" } else { "" }
    )
}

enum Key {
    /// A colour bar over `range` (viridis, or blue–white–red when signed).
    Bar { signed: bool, range: (f64, f64) },
    /// One swatch per segment label, `rows` to a column of `column_width` pixels, in
    /// `columns` columns (0: they do not fit, the title alone).
    Swatches {
        labels: Vec<u32>,
        columns: usize,
        rows: usize,
        column_width: f32,
    },
    /// What the skeleton's colours mean.
    Skeleton,
}

/// The skeleton key's rows: colour, drawn as a disc (else a bar), words.
const SKELETON_KEY: [([u8; 3], bool, &str); 4] = [
    (super::BONE, false, "bone"),
    (super::JOINT, true, "joint"),
    (super::IMPROVEMENT, true, "improvement joint"),
    (super::BONE, true, "tip"),
];

/// A laid-out legend for a `width`×`height` picture.
pub(super) struct Legend {
    title: String,
    key: Key,
    px: f32,
    pad: f32,
    margin: u32,
    picture: (u32, u32),
}

/// Text size: legible (≥ 12 px) and growing with the picture.
fn text_px(height: u32) -> f32 {
    (height as f32 / 32.0).clamp(12.0, 40.0)
}

impl Legend {
    pub(super) fn bar(title: String, signed: bool, range: (f64, f64), w: u32, h: u32) -> Legend {
        let labels = Self::bar_labels(signed, range);
        let mut px = text_px(h);
        let fit = |px: f32| {
            let pad = px * 0.6;
            let numbers = labels
                .iter()
                .map(|(_, s)| text::width(s, px))
                .fold(0.0, f32::max);
            let body = px * 0.9 + pad * 0.6 + numbers;
            pad * 2.0 + text::width(&title, px).max(body)
        };
        // Shrink the text (to 8 px at least) rather than cover the mesh with it.
        while fit(px) > w as f32 / 2.0 && px > 8.0 {
            px -= 1.0;
        }
        let margin = (fit(px).ceil() as u32).min(w / 2);
        Legend {
            title,
            key: Key::Bar { signed, range },
            px,
            pad: px * 0.6,
            margin,
            picture: (w, h),
        }
    }

    pub(super) fn swatches(title: String, labels: Vec<u32>, w: u32, h: u32) -> Legend {
        let px = text_px(h);
        let pad = px * 0.6;
        let (ascent, descent) = text::line(px);
        let top = pad + (ascent + descent) * 1.4;
        let row = px * 1.35;
        let rows = (((h as f32 - top - pad) / row).floor() as usize).max(1);
        let widest = labels
            .iter()
            .map(|l| text::width(&l.to_string(), px))
            .fold(0.0, f32::max);
        let column_width = px + pad * 0.6 + widest + pad;
        let columns = labels.len().div_ceil(rows);
        let title_w = text::width(&title, px);
        let with_swatches = pad * 2.0 + title_w.max(columns as f32 * column_width - pad);
        let (columns, margin) = if columns <= 2 && with_swatches <= w as f32 / 2.0 {
            (columns, with_swatches)
        } else {
            // Too many segments to list: the title alone.
            (0, pad * 2.0 + title_w)
        };
        Legend {
            title,
            key: Key::Swatches {
                labels,
                columns,
                rows,
                column_width,
            },
            px,
            pad,
            margin: (margin.ceil() as u32).min(w / 2),
            picture: (w, h),
        }
    }

    pub(super) fn skeleton_key(title: String, w: u32, h: u32) -> Legend {
        let px = text_px(h);
        let pad = px * 0.6;
        let widest = SKELETON_KEY
            .iter()
            .map(|(_, _, s)| text::width(s, px))
            .fold(0.0, f32::max);
        let body = px + pad * 0.6 + widest;
        let margin = pad * 2.0 + text::width(&title, px).max(body);
        Legend {
            title,
            key: Key::Skeleton,
            px,
            pad,
            margin: (margin.ceil() as u32).min(w / 2),
            picture: (w, h),
        }
    }

    /// Keeps at least `margin` pixels (the legend stays at the left of its column).
    pub(super) fn widen_to(&mut self, margin: u32) {
        self.margin = self.margin.max(margin);
    }

    /// Pixels the legend takes at the right edge.
    pub(super) fn width(&self) -> u32 {
        self.margin
    }

    fn bar_labels(signed: bool, range: (f64, f64)) -> Vec<(f64, String)> {
        let mut v = vec![(1.0, plain_number(range.1)), (0.0, plain_number(range.0))];
        if signed {
            v.push((0.5, "0".into()));
        }
        v
    }

    pub(super) fn draw(&self, img: &mut Image) {
        let (w, h) = (self.picture.0 as f32, self.picture.1 as f32);
        let (px, pad) = (self.px, self.pad);
        let x0 = w - self.margin as f32 + pad;
        let (ascent, descent) = text::line(px);
        text::draw(img, x0, pad + ascent, &self.title, px, text::INK);
        let top = pad + (ascent + descent) * 1.4;
        match &self.key {
            Key::Bar { signed, range } => {
                let bw = (px * 0.9).round() as i64;
                let y0 = (top + ascent * 0.5).max(h * 0.2).round() as i64;
                let y1 = (h - pad - ascent).min(h * 0.8).round() as i64;
                let bh = (y1 - y0).max(2);
                let bx = x0.round() as i64;
                for y in 0..bh {
                    let t = 1.0 - y as f32 / (bh - 1) as f32;
                    let c = if *signed {
                        super::cpu::diverging(t)
                    } else {
                        super::cpu::viridis(t)
                    };
                    let c = c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
                    for x in 0..bw {
                        img.put(bx + x, y0 + y, c);
                    }
                }
                for y in -1..=bh {
                    img.put(bx - 1, y0 + y, text::INK);
                    img.put(bx + bw, y0 + y, text::INK);
                }
                for x in -1..=bw {
                    img.put(bx + x, y0 - 1, text::INK);
                    img.put(bx + x, y0 + bh, text::INK);
                }
                let lx = (bx + bw) as f32 + pad * 0.6;
                for (at, s) in Self::bar_labels(*signed, *range) {
                    // Each number centred on its height along the bar.
                    let y = y0 as f32 + (1.0 - at as f32) * (bh - 1) as f32;
                    text::draw(img, lx, y + ascent * 0.35, &s, px, text::INK);
                }
            }
            Key::Skeleton => {
                let row = px * 1.35;
                for (i, &(colour, disc, words)) in SKELETON_KEY.iter().enumerate() {
                    let (cx, cy) = (x0 + px * 0.5, top + i as f32 * row + px * 0.5);
                    // A disc (joints, tips: as big as they are drawn relative to a bone) or a
                    // short thick bar (bones).
                    let r = if words == "tip" { px * 0.25 } else { px * 0.45 };
                    for dy in -(px as i64)..=(px as i64) {
                        for dx in -(px as i64)..=(px as i64) {
                            let (fx, fy) = (dx as f32, dy as f32);
                            let hit = if disc {
                                fx * fx + fy * fy <= r * r
                            } else {
                                fx.abs() <= px * 0.5 && fy.abs() <= px * 0.12
                            };
                            if hit {
                                img.put(cx.round() as i64 + dx, cy.round() as i64 + dy, colour);
                            }
                        }
                    }
                    text::draw(
                        img,
                        x0 + px + pad * 0.6,
                        cy + ascent * 0.35,
                        words,
                        px,
                        text::INK,
                    );
                }
            }
            Key::Swatches {
                labels,
                columns,
                rows,
                column_width,
            } => {
                let row = px * 1.35;
                for (i, &l) in labels.iter().take(columns * rows).enumerate() {
                    let (c, r) = (i / rows, i % rows);
                    let x = x0 + c as f32 * column_width;
                    let y = top + r as f32 * row;
                    let colour = crate::skeleton::segment_boundaries::segment_colour(l);
                    let s = px.round() as i64;
                    for dy in 0..s {
                        for dx in 0..s {
                            img.put(x.round() as i64 + dx, y.round() as i64 + dy, colour);
                        }
                    }
                    text::draw(
                        img,
                        x + px + pad * 0.6,
                        y + px * 0.5 + ascent * 0.35,
                        &l.to_string(),
                        px,
                        text::INK,
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_and_numbers_read_as_people_write_them() {
        assert_eq!(format_t(2.0), "2");
        assert_eq!(format_t(0.5), "1/2");
        assert_eq!(format_t(1.0 / 32.0), "1/32");
        assert_eq!(format_t(0.75), "3/4");
        assert_eq!(format_t(0.3), "3/10");
        assert_eq!(format_t(std::f64::consts::PI), "3.14");
        assert_eq!(adf_label(0.5), "ADF, t = 1/2");
        assert_eq!(eigenvector_label(12), "φ₁₂");
        assert_eq!(plain_number(0.0), "0");
        assert_eq!(plain_number(0.00123456), "0.00123");
        assert_eq!(plain_number(1.5), "1.5");
        assert_eq!(plain_number(-2.0), "−2");
        assert_eq!(plain_number(12345.0), "12345");
        assert_eq!(plain_number(1.234e-5), "1.23×10⁻⁵");
        assert_eq!(plain_number(9.999e7), "1×10⁸");
        assert_eq!(plain_number(2.5e12), "2.5×10¹²");
    }
}
