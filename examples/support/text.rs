//! Captions and axis values on the pictures: a 5×7 bitmap font drawn for this project
//! (digits, letters, the signs numbers and captions need), no system fonts. Lower-case
//! letters are drawn as capitals.

use super::Image;

/// The glyphs, 7 rows of 5 pixels (`#` on), in the order of [`CHARACTERS`].
const GLYPHS: [[&str; 7]; 52] = [
    [".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."],
    ["..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."],
    [".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"],
    ["#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###."],
    ["...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."],
    ["#####", "#....", "####.", "....#", "....#", "#...#", ".###."],
    ["..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."],
    ["#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."],
    [".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."],
    [".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."],
    [".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"],
    ["####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."],
    [".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."],
    ["####.", "#...#", "#...#", "#...#", "#...#", "#...#", "####."],
    ["#####", "#....", "#....", "####.", "#....", "#....", "#####"],
    ["#####", "#....", "#....", "####.", "#....", "#....", "#...."],
    [".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####"],
    ["#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"],
    [".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."],
    ["..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."],
    ["#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"],
    ["#....", "#....", "#....", "#....", "#....", "#....", "#####"],
    ["#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"],
    ["#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#"],
    [".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."],
    ["####.", "#...#", "#...#", "####.", "#....", "#....", "#...."],
    [".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"],
    ["####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"],
    [".####", "#....", "#....", ".###.", "....#", "....#", "####."],
    ["#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."],
    ["#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."],
    ["#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."],
    ["#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."],
    ["#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"],
    ["#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."],
    ["#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"],
    [".....", ".....", ".....", ".....", ".....", ".....", "....."],
    [".....", ".....", ".....", ".....", ".....", ".##..", ".##.."],
    [".....", ".....", ".....", ".....", ".##..", "..#..", ".#..."],
    [".....", ".....", ".....", "#####", ".....", ".....", "....."],
    [".....", "..#..", "..#..", "#####", "..#..", "..#..", "....."],
    ["##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##"],
    ["...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#."],
    [".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#..."],
    [".....", "....#", "...#.", "..#..", ".#...", "#....", "....."],
    [".....", ".##..", ".##..", ".....", ".##..", ".##..", "....."],
    [".....", ".....", "#####", ".....", "#####", ".....", "....."],
    [".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "....."],
    ["..#..", ".#.#.", "#...#", ".....", ".....", ".....", "....."],
    ["...#.", "..#..", ".#...", "#....", ".#...", "..#..", "...#."],
    [".#...", "..#..", "...#.", "....#", "...#.", "..#..", ".#..."],
    [".....", ".....", ".....", ".....", ".....", ".....", "#####"],
];

/// The characters of [`GLYPHS`], in order.
const CHARACTERS: &str = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ .,-+%()/:=×^<>_";

/// Pixels per glyph column, with the gap after it.
const ADVANCE: usize = 6;

/// The width of `text` drawn at `scale`.
pub fn width(text: &str, scale: usize) -> usize {
    (text.chars().count() * ADVANCE).saturating_sub(1) * scale
}

/// The height of a line at `scale`.
pub fn height(scale: usize) -> usize {
    7 * scale
}

impl Image {
    /// Draws `text` with its top-left corner at `(x, y)`, each font pixel a `scale`-wide
    /// square; characters the font lacks are drawn as a box.
    pub fn text(&mut self, x: usize, y: usize, text: &str, scale: usize, colour: [u8; 3]) {
        for (k, c) in text.chars().enumerate() {
            let c = c.to_ascii_uppercase();
            let glyph = CHARACTERS.chars().position(|g| g == c).map(|i| GLYPHS[i]);
            for row in 0..7 {
                for column in 0..5 {
                    let on = match glyph {
                        Some(g) => g[row].as_bytes().get(column) == Some(&b'#'),
                        None => row == 0 || row == 6 || column == 0 || column == 4,
                    };
                    if on {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.set(
                                    x + (k * ADVANCE + column) * scale + dx,
                                    y + row * scale + dy,
                                    colour,
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// Draws `text` centred on `x`.
    pub fn text_centred(&mut self, x: usize, y: usize, text: &str, scale: usize, colour: [u8; 3]) {
        self.text(x.saturating_sub(width(text, scale) / 2), y, text, scale, colour);
    }
}

/// A number in at most `digits` significant digits, as a caption shows it (`0.012`,
/// `1.5e-4`).
pub fn number(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor() as i32;
    if (-3..4).contains(&magnitude) {
        let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.*e}", digits.saturating_sub(1))
    }
}

/// A horizontal colour bar of `map` over `[0, 1]` with its values at both ends and the
/// middle (`low`, `high`) and a caption above it, on a white background.
pub fn labelled_colour_bar(
    width_px: usize,
    caption: &str,
    (low, high): (f64, f64),
    map: impl Fn(f64) -> [u8; 3],
) -> Image {
    let scale = 2;
    let line = height(scale);
    let bar = 20;
    let mut image = Image::new(width_px, line + 6 + bar + 6 + line, [255, 255, 255]);
    image.text(0, 0, caption, scale, [30, 30, 30]);
    image.blit(&super::colour_bar(width_px, bar, map), 0, line + 6);
    let y = line + 6 + bar + 6;
    let ink = [30, 30, 30];
    let (a, m, b) = (number(low, 2), number(0.5 * (low + high), 2), number(high, 2));
    image.text(0, y, &a, scale, ink);
    image.text_centred(width_px / 2, y, &m, scale, ink);
    image.text(width_px.saturating_sub(width(&b, scale)), y, &b, scale, ink);
    image
}
