//! Reading and writing point clouds: PLY (ASCII, binary little and big endian) and XYZ
//! text (feature `io`, on by default).
//!
//! PLY: the `vertex` element's `x`, `y`, `z` properties (any numeric type) are read; other
//! vertex properties are skipped; faces (`vertex_indices`/`vertex_index` lists) are read
//! when present; other elements are skipped; a file with no `vertex` element has no
//! points. XYZ: one point per line (`\n`, `\r\n` or `\r`), the first three numbers
//! separated by whitespace or commas (further columns are ignored); blank lines and lines
//! starting with `#` are ignored.
//! Malformed input gives [`Error::Malformed`] naming the line (text) or
//! [`Error::MalformedBinary`] naming the byte offset (binary PLY).

use crate::error::{Error, Result};
use nalgebra::Point3;
use std::path::Path;

/// Points (and triangles, when the file has faces) read from a file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CloudFile {
    /// Vertex positions.
    pub points: Vec<Point3<f64>>,
    /// Triangles (faces with more corners are fanned into triangles).
    pub triangles: Vec<[usize; 3]>,
}

/// Reads `.ply` or `.xyz` (also `.txt`), chosen by the extension.
///
/// # Errors
/// [`Error::Io`] if the file cannot be read; [`Error::InvalidParameter`] for another
/// extension; the format readers' errors.
pub fn read(path: impl AsRef<Path>) -> Result<CloudFile> {
    let path = path.as_ref();
    let format = extension(path)?;
    let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
    match format {
        Format::Ply => parse_ply(&bytes),
        Format::Xyz => parse_xyz(&bytes).map(|points| CloudFile { points, triangles: Vec::new() }),
    }
    .map_err(|e| e.in_file(path))
}

/// Writes `.ply` (binary little endian, `double` coordinates) or `.xyz`, chosen by the
/// extension.
///
/// # Errors
/// [`Error::Io`] if the file cannot be written; [`Error::InvalidParameter`] for another
/// extension; [`Error::NonFinite`] for non-finite points.
pub fn write(path: impl AsRef<Path>, points: &[Point3<f64>]) -> Result<()> {
    let path = path.as_ref();
    crate::error::check_finite("points", points.iter().flat_map(|p| p.coords.iter()))?;
    let bytes = match extension(path)? {
        Format::Ply => ply_bytes(points, PlyFormat::BinaryLittleEndian),
        Format::Xyz => xyz_bytes(points),
    };
    super::write_atomically(path, &bytes)
}

/// The file formats, by extension.
enum Format {
    Ply,
    Xyz,
}

fn extension(path: &Path) -> Result<Format> {
    match path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).as_deref() {
        Some("ply") => Ok(Format::Ply),
        Some("xyz") | Some("txt") => Ok(Format::Xyz),
        _ => Err(Error::invalid("path", path.display(), "extension must be .ply, .xyz or .txt")),
    }
}

/// XYZ text: `x y z` per line, full `f64` precision.
pub fn xyz_bytes(points: &[Point3<f64>]) -> Vec<u8> {
    let mut out = String::with_capacity(points.len() * 60);
    for p in points {
        out.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    out.into_bytes()
}

/// Parses XYZ text.
///
/// # Errors
/// [`Error::Malformed`] for a line with fewer than three numbers or a non-finite value.
pub fn parse_xyz(bytes: &[u8]) -> Result<Vec<Point3<f64>>> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::malformed(0, 0, "not UTF-8 text"))?;
    // Lines end in `\n`, `\r\n` or a lone `\r` (old Mac files); no copy of the text.
    let lines = text.split('\n').flat_map(|l| l.strip_suffix('\r').unwrap_or(l).split('\r'));
    let mut points = Vec::new();
    for (k, line) in lines.enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |reason| Error::malformed(k + 1, 0, reason);
        let mut fields = line.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty());
        let mut xyz = [0.0; 3];
        for v in &mut xyz {
            *v = fields
                .next()
                .ok_or(bad("fewer than three numbers"))?
                .parse()
                .map_err(|_| bad("not a number"))?;
        }
        if xyz.iter().any(|v: &f64| !v.is_finite()) {
            return Err(bad("non-finite coordinate"));
        }
        points.push(Point3::new(xyz[0], xyz[1], xyz[2]));
    }
    Ok(points)
}

/// PLY storage formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

/// A PLY file of `points` (`double` x, y, z) in `format`.
pub fn ply_bytes(points: &[Point3<f64>], format: PlyFormat) -> Vec<u8> {
    let name = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
        PlyFormat::BinaryBigEndian => "binary_big_endian",
    };
    let mut out = format!(
        "ply\nformat {name} 1.0\ncomment cloud-dictionary\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for v in [p.x, p.y, p.z] {
            match format {
                PlyFormat::Ascii => out.extend_from_slice(format!("{v:?} ").as_bytes()),
                PlyFormat::BinaryLittleEndian => out.extend_from_slice(&v.to_le_bytes()),
                PlyFormat::BinaryBigEndian => out.extend_from_slice(&v.to_be_bytes()),
            }
        }
        if format == PlyFormat::Ascii {
            out.pop();
            out.push(b'\n');
        }
    }
    out
}

/// Scalar types of PLY properties.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    /// Whether an ASCII value is representable in this type (integers: whole and in range).
    fn holds(self, v: f64) -> bool {
        let (lo, hi) = match self {
            Scalar::I8 => (i8::MIN as f64, i8::MAX as f64),
            Scalar::U8 => (0.0, u8::MAX as f64),
            Scalar::I16 => (i16::MIN as f64, i16::MAX as f64),
            Scalar::U16 => (0.0, u16::MAX as f64),
            Scalar::I32 => (i32::MIN as f64, i32::MAX as f64),
            Scalar::U32 => (0.0, u32::MAX as f64),
            Scalar::F32 | Scalar::F64 => return true,
        };
        v.fract() == 0.0 && (lo..=hi).contains(&v)
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if little { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar { name: String, kind: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Parses a PLY file (see the [module docs](self)).
///
/// # Errors
/// [`Error::Malformed`] for a bad header or ASCII body (with the line);
/// [`Error::MalformedBinary`] for a truncated binary body (with the byte offset);
/// [`Error::Malformed`] for a missing `x`/`y`/`z`, an unsupported property type, a
/// non-finite coordinate or a face index outside the vertices.
pub fn parse_ply(bytes: &[u8]) -> Result<CloudFile> {
    let header = parse_ply_header(bytes)?;
    let mut out = CloudFile::default();
    let mut body = Body { bytes, pos: header.body_start, line: header.lines + 1, format: header.format };
    for element in &header.elements {
        read_element(&mut body, element, header.lines, &mut out)?;
    }
    body.finish()?;
    if out.triangles.iter().flatten().any(|&i| i >= out.points.len()) {
        return Err(Error::malformed(0, 0, "face index outside the vertices"));
    }
    Ok(out)
}

/// A PLY header: the body's format, its elements, where the body starts and how many
/// lines the header has.
struct PlyHeader {
    format: PlyFormat,
    elements: Vec<Element>,
    body_start: usize,
    lines: usize,
}

/// Reads the header lines up to `end_header`.
fn parse_ply_header(bytes: &[u8]) -> Result<PlyHeader> {
    let bad = |line: usize, reason| Error::malformed(line, 0, reason);
    let mut pos = 0;
    let mut line_no = 0;
    let mut next_line = |pos: &mut usize| -> Option<(usize, String)> {
        if *pos >= bytes.len() {
            return None;
        }
        let end = bytes[*pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| *pos + e);
        let line = String::from_utf8_lossy(&bytes[*pos..end]).trim_end_matches('\r').to_string();
        *pos = (end + 1).min(bytes.len());
        line_no += 1;
        Some((line_no, line))
    };
    match next_line(&mut pos) {
        Some((_, l)) if l.trim() == "ply" => {}
        _ => return Err(bad(1, "not a PLY file (first line must be `ply`)")),
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((n, line)) = next_line(&mut pos) else {
            return Err(bad(line_no, "header ends without `end_header`"));
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", _, version] if *version != "1.0" => {
                return Err(bad(n, "unknown PLY version (1.0 expected)"))
            }
            ["format", f, _] => {
                format = Some(match *f {
                    "ascii" => PlyFormat::Ascii,
                    "binary_little_endian" => PlyFormat::BinaryLittleEndian,
                    "binary_big_endian" => PlyFormat::BinaryBigEndian,
                    _ => return Err(bad(n, "unknown PLY format")),
                })
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| bad(n, "element count is not a number"))?,
                properties: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let element = elements.last_mut().ok_or(bad(n, "property before any element"))?;
                let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item)) else {
                    return Err(bad(n, "unsupported list property type"));
                };
                element.properties.push(Property::List { name: name.to_string(), count, item });
            }
            ["property", kind, name] => {
                let element = elements.last_mut().ok_or(bad(n, "property before any element"))?;
                let kind = Scalar::parse(kind).ok_or(bad(n, "unsupported property type"))?;
                element.properties.push(Property::Scalar { name: name.to_string(), kind });
            }
            ["end_header"] => break,
            _ => return Err(bad(n, "unrecognised header line")),
        }
    }
    let format = format.ok_or(bad(line_no, "missing `format` line"))?;
    // Every record takes at least one byte, so no element can hold more records than the
    // body has bytes; an element without properties would have records of no bytes at all.
    let body = bytes.len() - pos;
    for element in &elements {
        if element.count > 0 && element.properties.is_empty() {
            return Err(bad(line_no, "element with records but no properties"));
        }
        if element.count > body {
            return Err(bad(line_no, "element count exceeds the file size"));
        }
    }
    Ok(PlyHeader { format, elements, body_start: pos, lines: line_no })
}

/// Reads every record of `element`: vertices become points, `vertex_indices` lists of
/// faces become triangles (fanned), everything else is skipped.
fn read_element(
    body: &mut Body<'_>,
    element: &Element,
    header_lines: usize,
    out: &mut CloudFile,
) -> Result<()> {
    let is_vertex = element.name == "vertex";
    let is_face = element.name == "face";
    let axis = |a: &str| {
        element.properties.iter().position(|p| matches!(p, Property::Scalar { name, .. } if name == a))
    };
    let (ix, iy, iz) = match (is_vertex, axis("x"), axis("y"), axis("z")) {
        (false, ..) => (0, 0, 0),
        (true, Some(x), Some(y), Some(z)) => (x, y, z),
        (true, ..) => return Err(Error::malformed(header_lines, 0, "vertex element lacks x, y or z")),
    };
    // Which coordinate each property holds (none outside the vertex element).
    let coordinate: Vec<Option<usize>> = (0..element.properties.len())
        .map(|k| [ix, iy, iz].iter().position(|&i| i == k).filter(|_| is_vertex))
        .collect();
    let mut values = Vec::new();
    for _ in 0..element.count {
        body.start_record()?;
        let mut xyz = [0.0; 3];
        for (property, axis) in element.properties.iter().zip(&coordinate) {
            match property {
                Property::Scalar { kind, .. } => {
                    let v = body.scalar(*kind)?;
                    if let Some(axis) = *axis {
                        xyz[axis] = v;
                    }
                }
                Property::List { name, count, item } => {
                    let len = body.scalar(*count)?;
                    if !(0.0..=1e9).contains(&len) {
                        return Err(body.error("invalid list length"));
                    }
                    values.clear();
                    for _ in 0..len as usize {
                        values.push(body.scalar(*item)?);
                    }
                    let is_indices = is_face && (name == "vertex_indices" || name == "vertex_index");
                    if is_indices && values.iter().any(|&v| v < 0.0 || v.fract() != 0.0) {
                        return Err(body.error("face index is not a vertex index"));
                    }
                    if is_indices && values.len() >= 3 {
                        for t in 1..values.len() - 1 {
                            out.triangles.push([
                                values[0] as usize,
                                values[t] as usize,
                                values[t + 1] as usize,
                            ]);
                        }
                    }
                }
            }
        }
        body.end_record()?;
        if is_vertex {
            if xyz.iter().any(|v| !v.is_finite()) {
                return Err(body.error("non-finite vertex coordinate"));
            }
            out.points.push(Point3::new(xyz[0], xyz[1], xyz[2]));
        }
    }
    Ok(())
}

/// The body of a PLY file, read record by record.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
    format: PlyFormat,
}

impl Body<'_> {
    fn error(&self, reason: &'static str) -> Error {
        match self.format {
            PlyFormat::Ascii => Error::malformed(self.line, 0, reason),
            _ => Error::malformed_binary(self.pos, reason),
        }
    }

    /// ASCII: moves to the next non-empty line.
    fn start_record(&mut self) -> Result<()> {
        if self.format == PlyFormat::Ascii {
            while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
                if self.bytes[self.pos] == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            }
            if self.pos >= self.bytes.len() {
                return Err(self.error("file ends before the declared number of records"));
            }
        }
        Ok(())
    }

    /// After an ASCII record: nothing but spaces up to the end of its line.
    fn end_record(&mut self) -> Result<()> {
        if self.format == PlyFormat::Ascii {
            while self.pos < self.bytes.len() && matches!(self.bytes[self.pos], b' ' | b'\t' | b'\r') {
                self.pos += 1;
            }
            if self.pos < self.bytes.len() && self.bytes[self.pos] != b'\n' {
                return Err(self.error("record has more values than the header declares"));
            }
        }
        Ok(())
    }

    /// After the last record: nothing left but (in ASCII) white space.
    fn finish(&mut self) -> Result<()> {
        let rest = &self.bytes[self.pos.min(self.bytes.len())..];
        let trailing = match self.format {
            PlyFormat::Ascii => rest.iter().any(|b| !b.is_ascii_whitespace()),
            PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => !rest.is_empty(),
        };
        if trailing {
            return Err(self.error("data after the last declared record"));
        }
        Ok(())
    }

    fn scalar(&mut self, kind: Scalar) -> Result<f64> {
        match self.format {
            PlyFormat::Ascii => {
                while self.pos < self.bytes.len()
                    && (self.bytes[self.pos] == b' ' || self.bytes[self.pos] == b'\t')
                {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err(self.error("record has fewer values than the header declares"));
                }
                let value = std::str::from_utf8(&self.bytes[start..self.pos])
                    .ok()
                    .and_then(|s| s.parse::<f64>().ok())
                    .ok_or_else(|| self.error("value is not a number"))?;
                if !kind.holds(value) {
                    return Err(self.error("value out of range for its declared type"));
                }
                Ok(value)
            }
            PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
                let size = kind.size();
                if self.pos + size > self.bytes.len() {
                    return Err(self.error("file ends inside a record (truncated)"));
                }
                let v = kind.read(&self.bytes[self.pos..], self.format == PlyFormat::BinaryLittleEndian);
                self.pos += size;
                Ok(v)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points() -> Vec<Point3<f64>> {
        (0..20)
            .map(|i| Point3::new(i as f64 * 0.1 + 1e-17, -(i as f64).sqrt(), 1.0 / (i as f64 + 3.0)))
            .collect()
    }

    #[test]
    fn every_format_round_trips_exactly() {
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let back = parse_ply(&ply_bytes(&points(), format)).unwrap();
            assert_eq!(back.points, points(), "{format:?}");
        }
        assert_eq!(parse_xyz(&xyz_bytes(&points())).unwrap(), points());
    }

    #[test]
    fn float_vertices_other_properties_and_faces_are_read() {
        let mut file = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty uchar red\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        for (x, y, z) in [(1.0f32, 2.0f32, 3.0f32), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0)] {
            file.extend_from_slice(&x.to_be_bytes());
            file.push(200);
            file.extend_from_slice(&y.to_be_bytes());
            file.extend_from_slice(&z.to_be_bytes());
        }
        file.push(3);
        for i in [0i32, 1, 2] {
            file.extend_from_slice(&i.to_be_bytes());
        }
        let read = parse_ply(&file).unwrap();
        assert_eq!(read.points[1], Point3::new(4.0, 5.0, 6.0));
        assert_eq!(read.triangles, vec![[0, 1, 2]]);
        // Truncated: the error names the byte offset.
        let cut = &file[..file.len() - 3];
        assert!(matches!(parse_ply(cut), Err(Error::MalformedBinary { .. })));
    }

    #[test]
    fn malformed_files_name_the_line() {
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 five 6\n";
        assert!(matches!(parse_ply(ascii), Err(Error::Malformed { line: 9, .. })));
        let short = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
        assert!(matches!(parse_ply(short), Err(Error::Malformed { .. })));
        assert!(matches!(parse_ply(b"hello"), Err(Error::Malformed { line: 1, .. })));
        assert!(matches!(
            parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n"),
            Err(Error::Malformed { line: 4, .. })
        ));
        assert!(matches!(parse_xyz(b"1 2 3\n4 5\n"), Err(Error::Malformed { line: 2, .. })));
        assert!(matches!(parse_xyz(b"1 2 nan\n"), Err(Error::Malformed { line: 1, .. })));
        assert!(parse_xyz(b"").unwrap().is_empty());
    }

    /// Issue 12, item 2: an element without properties and a huge count made the reader
    /// loop `count` times reading nothing.
    #[test]
    fn element_counts_the_body_cannot_hold_are_rejected_at_once() {
        for format in ["ascii", "binary_little_endian"] {
            let header = format!(
                "ply\nformat {format} 1.0\nelement junk 1000000000000\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
            );
            let start = std::time::Instant::now();
            let result = parse_ply(header.as_bytes());
            assert!(matches!(result, Err(Error::Malformed { .. })), "{format}: {result:?}");
            assert!(start.elapsed().as_secs() < 5, "{format}: took {:?}", start.elapsed());
            let huge = format!(
                "ply\nformat {format} 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n"
            );
            assert!(matches!(parse_ply(huge.as_bytes()), Err(Error::Malformed { .. })), "{format}");
        }
        // A property-less element with no records is harmless.
        let empty = b"ply\nformat ascii 1.0\nelement junk 0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
        assert_eq!(parse_ply(empty).unwrap().points.len(), 1);
    }

    /// Issue 12, item 6: silent misreads, each now an error or a correct read.
    #[test]
    fn strict_reads_reject_what_they_cannot_represent() {
        // CR-only line endings: every point, not one in ten.
        let cr = b"0 0 0\r1 0 0\r2 0 0\r3 0 0\r";
        assert_eq!(parse_xyz(cr).unwrap().len(), 4);
        assert_eq!(parse_xyz(b"0 0 0\r\n1 0 0\r\n").unwrap().len(), 2);
        assert!(matches!(parse_xyz(b"0 0 0\r\n1 0\r\n"), Err(Error::Malformed { line: 2, .. })));
        let header = |body: &str| {
            format!("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n{body}")
        };
        let good = header("0 0 0 1\n1 0 0 2\n0 1 0 3\n3 0 1 2\n");
        assert_eq!(parse_ply(good.as_bytes()).unwrap().triangles, vec![[0, 1, 2]]);
        for (what, body) in [
            ("extra value", "0 0 0 1 9\n1 0 0 2\n0 1 0 3\n3 0 1 2\n"),
            ("negative face index", "0 0 0 1\n1 0 0 2\n0 1 0 3\n3 -1 1 2\n"),
            ("fractional face index", "0 0 0 1\n1 0 0 2\n0 1 0 3\n3 0 1.9 2\n"),
            ("fractional list count", "0 0 0 1\n1 0 0 2\n0 1 0 3\n2.5 0 1 2\n"),
            ("uchar out of range", "0 0 0 300\n1 0 0 2\n0 1 0 3\n3 0 1 2\n"),
            ("records beyond the count", "0 0 0 1\n1 0 0 2\n0 1 0 3\n3 0 1 2\n3 0 1 2\n"),
        ] {
            let read = parse_ply(header(body).as_bytes());
            assert!(matches!(read, Err(Error::Malformed { .. })), "{what}: {read:?}");
        }
        // Binary: bytes after the last record.
        let mut binary = ply_bytes(&points(), PlyFormat::BinaryLittleEndian);
        assert!(parse_ply(&binary).is_ok());
        binary.push(0);
        assert!(matches!(parse_ply(&binary), Err(Error::MalformedBinary { .. })));
    }

    /// Issue 12, item 7: a file is replaced in one step, through a temporary file beside it.
    #[test]
    fn writes_replace_the_file_in_one_step() {
        let dir = std::env::temp_dir().join(format!("cloud-dictionary-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cloud.ply");
        write(&path, &points()).unwrap();
        write(&path, &points()[..3]).unwrap();
        assert_eq!(read(&path).unwrap().points.len(), 3);
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("cloud.ply")], "no temporary file is left");
        assert!(matches!(write(dir.join("missing/cloud.ply"), &points()), Err(Error::Io { .. })));
        std::fs::remove_dir_all(&dir).ok();
    }
}
