//! Point files read and rewritten record by record, never whole: XYZ text, binary PLY
//! whose first element is `vertex` with fixed-size records and floating-point `x`, `y`,
//! `z`, and (feature `las`) LAS and LAZ. The rewrite changes the positions only and keeps
//! every other byte's meaning: the rest of each XYZ line and the XYZ header comments (as
//! [`write_file`](super::write_file) writes them), the PLY header and every other property
//! and element byte for byte, every field of a LAS record and the LAS header's VLRs (its
//! bounds follow the new positions).

use super::ply::{parse_header_of, PlyFormat, ScalarType};
use super::FileFormat;
use crate::error::{Error, Result};
use nalgebra::Point3;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Bytes read or written at a time.
const BUFFER: usize = 1 << 20;

/// The longest XYZ line a streamed file may have.
const MAX_LINE: usize = 1 << 20;

/// The most header bytes a streamed PLY file may have.
const MAX_HEADER: usize = 1 << 20;

/// A point file opened for streaming.
pub(crate) struct PointFile {
    path: PathBuf,
    format: FileFormat,
    layout: Layout,
}

enum Layout {
    Xyz,
    Ply(PlyVertices),
    /// LAS or LAZ, through the `las` crate (feature `las`); its header is large.
    #[cfg(feature = "las")]
    Las(Box<super::las::LasStream>),
}

/// Where a binary PLY file's vertex records are and how its positions are coded.
struct PlyVertices {
    /// The header's bytes (the records start after them).
    header: usize,
    count: usize,
    record: usize,
    /// Byte offset and type of `x`, `y`, `z` in a record.
    axes: [(usize, ScalarType); 3],
    little: bool,
}

impl PointFile {
    /// Opens `path` (its format from the extension) for streaming.
    ///
    /// # Errors
    /// [`Error::Io`] if it cannot be read; [`Error::InvalidParameter`] for a format that
    /// cannot be streamed (ASCII PLY, a PLY whose first element is not `vertex`, has
    /// lists or has non-float positions; LAS and LAZ without the `las` feature); a PLY or
    /// LAS header's errors.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let format = FileFormat::of(path)?;
        let layout = match format {
            FileFormat::Xyz => Layout::Xyz,
            FileFormat::Ply => Layout::Ply(PlyVertices::read(path).map_err(|e| e.in_file(path))?),
            #[cfg(feature = "las")]
            FileFormat::Las | FileFormat::Laz => Layout::Las(Box::new(super::las::LasStream::open(path)?)),
            #[cfg(not(feature = "las"))]
            FileFormat::Las | FileFormat::Laz => return Err(super::no_las()),
        };
        Ok(Self { path: path.to_path_buf(), format, layout })
    }

    /// The file's format.
    pub(crate) fn format(&self) -> FileFormat {
        self.format
    }

    fn reader(&self) -> Result<BufReader<File>> {
        let file = File::open(&self.path).map_err(|e| Error::io("read", &self.path, e))?;
        Ok(BufReader::with_capacity(BUFFER, file))
    }

    /// Visits every point in the file's order; the number of points.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::Malformed`] or [`Error::MalformedBinary`] (naming the file)
    /// as [`read`](super::read) gives them; `visit`'s errors.
    pub(crate) fn for_each(&self, visit: &mut dyn FnMut(Point3<f64>) -> Result<()>) -> Result<u64> {
        let mut reader = self.reader()?;
        let io = |e| Error::io("read", &self.path, e);
        let mut count = 0u64;
        match &self.layout {
            #[cfg(feature = "las")]
            Layout::Las(las) => count = las.for_each(&self.path, visit)?,
            Layout::Xyz => {
                let mut lines = XyzLines::default();
                let mut line = Vec::new();
                loop {
                    line.clear();
                    if read_line(&mut reader, &mut line, lines.number, &self.path)? == 0 {
                        break;
                    }
                    lines
                        .read(&line, &mut |line, _| match line {
                            XyzLine::Point(p, _) => {
                                count += 1;
                                visit(p)
                            }
                            _ => Ok(()),
                        })
                        .map_err(|e| e.in_file(&self.path))?;
                }
            }
            Layout::Ply(ply) => {
                reader.seek_relative(ply.header as i64).map_err(io)?;
                let mut record = vec![0u8; ply.record];
                for r in 0..ply.count {
                    reader.read_exact(&mut record).map_err(|e| match e.kind() {
                        std::io::ErrorKind::UnexpectedEof => Error::malformed_binary(
                            ply.header + r * ply.record,
                            "file ends inside a record (truncated)",
                        )
                        .in_file(&self.path),
                        _ => io(e),
                    })?;
                    let p = ply.position(&record);
                    if !p.iter().all(|x| x.is_finite()) {
                        let error = Error::malformed_binary(
                            ply.header + r * ply.record,
                            "non-finite vertex coordinate",
                        );
                        return Err(error.in_file(&self.path));
                    }
                    count += 1;
                    visit(p)?;
                }
            }
        }
        Ok(count)
    }

    /// Writes `output` (in this file's format): this file with the positions `next` gives
    /// for each input position, in the file's order.
    ///
    /// # Errors
    /// [`Error::Io`]; `next`'s errors.
    pub(crate) fn rewrite(
        &self,
        output: &Path,
        next: &mut dyn FnMut(Point3<f64>) -> Result<Point3<f64>>,
    ) -> Result<()> {
        let read_error = |e| Error::io("read", &self.path, e);
        let write_error = |e| Error::io("write", output, e);
        let open = || -> Result<(BufReader<File>, BufWriter<File>)> {
            let file = File::create(output).map_err(|e| Error::io("create", output, e))?;
            Ok((self.reader()?, BufWriter::with_capacity(BUFFER, file)))
        };
        match &self.layout {
            #[cfg(feature = "las")]
            Layout::Las(las) => las.rewrite(&self.path, output, self.format == FileFormat::Laz, next),
            Layout::Xyz => {
                let (mut reader, mut out) = open()?;
                let mut lines = XyzLines::default();
                let mut line = Vec::new();
                let mut text = String::new();
                loop {
                    line.clear();
                    if read_line(&mut reader, &mut line, lines.number, &self.path)? == 0 {
                        break;
                    }
                    text.clear();
                    lines.rewrite(&line, &mut text, &mut *next)?;
                    out.write_all(text.as_bytes()).map_err(write_error)?;
                }
                out.flush().map_err(write_error)
            }
            Layout::Ply(ply) => {
                let (mut reader, mut out) = open()?;
                let mut header = vec![0u8; ply.header];
                reader.read_exact(&mut header).map_err(read_error)?;
                out.write_all(&header).map_err(write_error)?;
                let mut record = vec![0u8; ply.record];
                for _ in 0..ply.count {
                    reader.read_exact(&mut record).map_err(read_error)?;
                    let p = next(ply.position(&record))?;
                    ply.set_position(&mut record, &p);
                    out.write_all(&record).map_err(write_error)?;
                }
                // The other elements, byte for byte.
                std::io::copy(&mut reader, &mut out).map_err(read_error)?;
                out.flush().map_err(write_error)
            }
        }
    }
}

/// Reads one line (up to its `\n`) into `line`, at most [`MAX_LINE`] bytes; the bytes
/// read. `before` is the number of lines before it in `path`.
fn read_line(reader: &mut BufReader<File>, line: &mut Vec<u8>, before: usize, path: &Path) -> Result<usize> {
    let read = reader.by_ref().take(MAX_LINE as u64 + 1).read_until(b'\n', line);
    let read = read.map_err(|e| Error::io("read", path, e))?;
    if line.len() > MAX_LINE {
        return Err(Error::malformed(before + 1, 0, "line longer than 1 MiB").in_file(path));
    }
    Ok(read)
}

/// XYZ lines one at a time, as [`read`](super::read) reads them and
/// [`write_file`](super::write_file) writes them back.
#[derive(Default)]
struct XyzLines {
    /// Lines seen (a lone `\r` ends one too).
    number: usize,
    /// Points seen.
    points: usize,
    /// Whether the coordinates are separated by commas (from the first point's line).
    commas: bool,
}

/// One XYZ line: a comment kept in the header (before the first point, not empty), a
/// point with the rest of its line, or nothing to keep.
enum XyzLine<'a> {
    Header(&'a str),
    Point(Point3<f64>, &'a str),
    Dropped,
}

impl XyzLines {
    /// The lines of the bytes read up to a `\n` (one line, or several split at lone `\r`).
    fn read(&mut self, bytes: &[u8], each: &mut dyn FnMut(XyzLine<'_>, bool) -> Result<()>) -> Result<()> {
        let bytes = bytes.strip_suffix(b"\n").unwrap_or(bytes);
        let bytes = bytes.strip_suffix(b"\r").unwrap_or(bytes);
        for piece in bytes.split(|&b| b == b'\r') {
            self.number += 1;
            let bad = |reason| Error::malformed(self.number, 0, reason);
            let line = std::str::from_utf8(piece).map_err(|_| bad("not UTF-8 text"))?.trim();
            if line.is_empty() || line.starts_with('#') {
                let kept = self.points == 0 && !line.is_empty();
                each(if kept { XyzLine::Header(line) } else { XyzLine::Dropped }, self.commas)?;
                continue;
            }
            let mut fields = super::xyz::fields(line);
            let mut xyz = [0.0f64; 3];
            let mut end = 0;
            for v in &mut xyz {
                let (field_end, field) = fields.next().ok_or(bad("fewer than three numbers"))?;
                *v = field.parse().map_err(|_| bad("not a number"))?;
                end = field_end;
            }
            if xyz.iter().any(|v| !v.is_finite()) {
                return Err(bad("non-finite coordinate"));
            }
            if self.points == 0 {
                self.commas = line.contains(',');
            }
            self.points += 1;
            let rest = line[end..].trim_start_matches(|c: char| c.is_whitespace() || c == ',');
            each(XyzLine::Point(Point3::new(xyz[0], xyz[1], xyz[2]), rest), self.commas)?;
        }
        Ok(())
    }

    /// Appends to `out` the text [`write_file`](super::write_file) writes for the bytes
    /// read up to a `\n`, the points' positions from `next`.
    fn rewrite(
        &mut self,
        bytes: &[u8],
        out: &mut String,
        next: &mut dyn FnMut(Point3<f64>) -> Result<Point3<f64>>,
    ) -> Result<()> {
        use std::fmt::Write as _;
        self.read(bytes, &mut |line, commas| {
            match line {
                XyzLine::Header(text) => {
                    out.push_str(text);
                    out.push('\n');
                }
                XyzLine::Point(input, rest) => {
                    let separator = if commas { "," } else { " " };
                    let p = next(input)?;
                    // Writing into a `String` cannot fail.
                    let _ = write!(out, "{:?}{separator}{:?}{separator}{:?}", p.x, p.y, p.z);
                    if !rest.is_empty() {
                        out.push_str(separator);
                        out.push_str(rest);
                    }
                    out.push('\n');
                }
                XyzLine::Dropped => {}
            }
            Ok(())
        })
    }
}

impl PlyVertices {
    fn read(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io("read", path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io("read", path, e))?.len();
        let mut head = Vec::new();
        file.take(MAX_HEADER as u64).read_to_end(&mut head).map_err(|e| Error::io("read", path, e))?;
        let unsupported = |reason| Err(Error::invalid("PLY file", path.display(), reason));
        let (document, header, _) = parse_header_of(&head, usize::try_from(file_len).unwrap_or(usize::MAX))?;
        let little = match document.format {
            PlyFormat::Ascii => {
                return unsupported("out-of-core runs read binary PLY; convert ASCII PLY or run it in memory")
            }
            f => f == PlyFormat::BinaryLittleEndian,
        };
        let Some(vertex) = document.elements().first().filter(|e| e.name() == "vertex") else {
            return unsupported("out-of-core runs need `vertex` as the first element");
        };
        let mut axes = [None; 3];
        let mut offset = 0;
        for property in vertex.properties() {
            let Some(values) = property.scalars() else {
                return unsupported("out-of-core runs need vertex records without lists");
            };
            if let Some(a) = ["x", "y", "z"].iter().position(|&n| n == property.name()) {
                axes[a] = Some((offset, values.kind()));
            }
            offset += values.kind().size();
        }
        let Some(axes) = axes.into_iter().collect::<Option<Vec<_>>>() else {
            return unsupported("vertices need x, y and z");
        };
        if axes.iter().any(|(_, kind)| !kind.is_float()) {
            return unsupported("out-of-core runs need float or double x, y, z");
        }
        let count = vertex.len();
        // The header's count check allowed a byte per record; here records are whole.
        let body = usize::try_from(file_len).unwrap_or(usize::MAX).saturating_sub(header);
        if count.checked_mul(offset).is_none_or(|bytes| bytes > body) {
            return Err(Error::malformed_binary(header, "vertex records exceed the file size (truncated)"));
        }
        Ok(Self { header, count, record: offset, axes: [axes[0], axes[1], axes[2]], little })
    }

    fn position(&self, record: &[u8]) -> Point3<f64> {
        let value = |(offset, kind): (usize, ScalarType)| -> f64 {
            let b = &record[offset..];
            match (kind, self.little) {
                (ScalarType::F32, true) => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                (ScalarType::F32, false) => f64::from(f32::from_be_bytes([b[0], b[1], b[2], b[3]])),
                (_, little) => {
                    let bytes = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
                    if little {
                        f64::from_le_bytes(bytes)
                    } else {
                        f64::from_be_bytes(bytes)
                    }
                }
            }
        };
        Point3::new(value(self.axes[0]), value(self.axes[1]), value(self.axes[2]))
    }

    fn set_position(&self, record: &mut [u8], p: &Point3<f64>) {
        for (a, &(offset, kind)) in self.axes.iter().enumerate() {
            let target = &mut record[offset..];
            match kind {
                ScalarType::F32 => {
                    let v = p[a] as f32;
                    target[..4].copy_from_slice(&if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
                }
                _ => target[..8].copy_from_slice(&if self.little {
                    p[a].to_le_bytes()
                } else {
                    p[a].to_be_bytes()
                }),
            }
        }
    }
}
