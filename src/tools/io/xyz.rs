//! XYZ text: one point per line, its first three numbers the position; the rest of each
//! line and the comment lines before the first point are kept to be written back.

use crate::error::{Error, Result};
use nalgebra::Point3;

/// What an XYZ file holds besides the positions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct XyzExtras {
    /// The `#` comment lines before the first point, whole.
    pub header: Vec<String>,
    /// Whether the coordinates are separated by commas (else by a space).
    pub commas: bool,
    /// Every line's text after its third number (without the separator before it), one
    /// after the other; line `i`'s is `rest[ends[i - 1]..ends[i]]`.
    rest: String,
    ends: Vec<usize>,
}

impl XyzExtras {
    /// Keeps line `i` where `keep[i]` (lines past `keep`'s end are kept).
    pub(super) fn retain_lines(&mut self, keep: &[bool]) {
        let mut rest = String::with_capacity(self.rest.len());
        let mut ends = Vec::with_capacity(self.ends.len());
        for i in 0..self.ends.len() {
            if keep.get(i).copied().unwrap_or(true) {
                rest.push_str(self.rest(i).unwrap_or_default());
                ends.push(rest.len());
            }
        }
        (self.rest, self.ends) = (rest, ends);
    }

    /// The text after point `i`'s coordinates (`None` past the end).
    pub fn rest(&self, i: usize) -> Option<&str> {
        let end = *self.ends.get(i)?;
        let start = if i == 0 { 0 } else { self.ends[i - 1] };
        Some(&self.rest[start..end])
    }

    /// The number of points (lines with coordinates).
    pub fn lines(&self) -> usize {
        self.ends.len()
    }

    /// The number of columns after the coordinates on the first line.
    pub(super) fn further_columns(&self) -> usize {
        self.rest(0).map_or(0, |r| fields(r).count())
    }

    /// Whether any line has more than three columns.
    pub fn has_columns(&self) -> bool {
        !self.rest.is_empty()
    }

    /// The further columns as numbers, one row per point, when every line has the same
    /// number of numeric columns (`None` otherwise).
    pub(super) fn numeric_columns(&self) -> Option<Vec<Vec<f64>>> {
        let mut columns: Option<Vec<Vec<f64>>> = None;
        for i in 0..self.ends.len() {
            let row: Vec<f64> = fields(self.rest(i)?).map(|(_, s)| s.parse().ok()).collect::<Option<_>>()?;
            let columns = columns.get_or_insert_with(|| vec![Vec::with_capacity(self.ends.len()); row.len()]);
            if row.len() != columns.len() {
                return None;
            }
            for (column, v) in columns.iter_mut().zip(row) {
                column.push(v);
            }
        }
        columns
    }

    /// The further columns' names, when the last header line names every column, each
    /// once (`# x y z name…`).
    pub(super) fn column_names(&self, further: usize) -> Option<Vec<String>> {
        let line = self.header.last()?.trim_start_matches('#');
        let names: Vec<&str> = fields(line).map(|(_, s)| s).collect();
        let plain = |s: &&str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        let mut sorted = names.clone();
        sorted.sort_unstable();
        let distinct = sorted.windows(2).all(|w| w[0] != w[1]);
        let positions = names.len() >= 3 && names[..3] == ["x", "y", "z"];
        (names.len() == 3 + further && positions && distinct && names.iter().all(plain))
            .then(|| names[3..].iter().map(|s| s.to_string()).collect())
    }
}

/// The fields of a line (split at white space and commas) with their end offsets.
pub(super) fn fields(line: &str) -> impl Iterator<Item = (usize, &str)> {
    let separator = |c: char| c.is_whitespace() || c == ',';
    let mut pos = 0;
    std::iter::from_fn(move || {
        let start = pos + line[pos..].find(|c| !separator(c))?;
        let end = line[start..].find(separator).map_or(line.len(), |e| start + e);
        pos = end;
        Some((end, &line[start..end]))
    })
}

/// Parses XYZ text into positions and the rest of each line.
///
/// # Errors
/// [`Error::Malformed`] for a line with fewer than three numbers or a non-finite value.
pub(super) fn parse(bytes: &[u8], keep: bool) -> Result<(Vec<Point3<f64>>, XyzExtras)> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::malformed(0, 0, "not UTF-8 text"))?;
    // Lines end in `\n`, `\r\n` or a lone `\r` (old Mac files); no copy of the text.
    let lines = text.split('\n').flat_map(|l| l.strip_suffix('\r').unwrap_or(l).split('\r'));
    let mut points = Vec::new();
    let mut extras = XyzExtras::default();
    for (k, line) in lines.enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            if keep && points.is_empty() && !line.is_empty() {
                extras.header.push(line.to_string());
            }
            continue;
        }
        let bad = |reason| Error::malformed(k + 1, 0, reason);
        let mut fields = fields(line);
        let mut xyz = [0.0; 3];
        let mut end = 0;
        for v in &mut xyz {
            let (field_end, field) = fields.next().ok_or(bad("fewer than three numbers"))?;
            *v = field.parse().map_err(|_| bad("not a number"))?;
            end = field_end;
        }
        if xyz.iter().any(|v: &f64| !v.is_finite()) {
            return Err(bad("non-finite coordinate"));
        }
        if keep {
            if points.is_empty() {
                extras.commas = line.contains(',');
            }
            let rest = line[end..].trim_start_matches(|c: char| c.is_whitespace() || c == ',');
            extras.rest.push_str(rest);
            extras.ends.push(extras.rest.len());
        }
        points.push(Point3::new(xyz[0], xyz[1], xyz[2]));
    }
    Ok((points, extras))
}

/// XYZ text of `points`, each line followed by `columns(i)` when it is not empty, and
/// preceded by `header` lines.
pub(super) fn bytes(
    points: &[Point3<f64>],
    header: &[String],
    commas: bool,
    mut columns: impl FnMut(usize, &mut String),
) -> Vec<u8> {
    use std::fmt::Write as _;
    let separator = if commas { "," } else { " " };
    let mut out = String::with_capacity(points.len() * 60);
    for line in header {
        out.push_str(line);
        out.push('\n');
    }
    let mut rest = String::new();
    for (i, p) in points.iter().enumerate() {
        // Writing into a `String` cannot fail.
        let _ = write!(out, "{:?}{separator}{:?}{separator}{:?}", p.x, p.y, p.z);
        rest.clear();
        columns(i, &mut rest);
        if !rest.is_empty() {
            out.push_str(separator);
            out.push_str(&rest);
        }
        out.push('\n');
    }
    out.into_bytes()
}
