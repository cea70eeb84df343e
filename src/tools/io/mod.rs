//! Reading and writing point clouds: PLY (ASCII, binary little and big endian) and XYZ
//! text (feature `io`, on by default), keeping everything else the file holds.
//!
//! [`read`] gives a [`CloudFile`]: the positions, and what else the file holds, so that
//! [`write_file`] writes it back with only the positions (and optionally the normals)
//! changed:
//! - **PLY**: every element (faces too), every property in its declared type (colours,
//!   intensities, normals, …) and the header's comments ([`PlyDocument`]). The positions
//!   are written in the type the file gave them (`float` or `double`; integer coordinates
//!   become `double`). Faces (`vertex_indices`/`vertex_index` lists) are also offered as
//!   triangles ([`CloudFile::triangles`]).
//! - **XYZ**: one point per line (`\n`, `\r\n` or `\r`), the first three numbers separated
//!   by white space or commas; the rest of each line is kept and written back after the
//!   new position ([`XyzExtras`]), with the comment lines before the first point. Blank
//!   lines and later `#` lines are skipped.
//!
//! Writing to the other format carries what it can hold: PLY vertex properties become XYZ
//! columns (named in a `#` header line), numeric XYZ columns become `double` PLY
//! properties, LAS record fields become properties and properties named like them fill
//! them (`intensity`, `classification`, `gps_time`, `red`, …); what it cannot hold (faces in XYZ, text columns in PLY) is an error that
//! says so, never a silent loss ([`CloudFile::points_only`] drops it on purpose).
//!
//! Malformed input gives [`Error::Malformed`] naming the line (text) or
//! [`Error::MalformedBinary`] naming the byte offset (binary PLY).
//!
//! # Example
//! ```
//! use cloud_dictionary::io;
//! let ply = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
//!             property float z\nproperty uchar red\nend_header\n0 0 0 255\n1 0 0 7\n";
//! let mut file = io::parse_ply(ply)?;
//! file.points[1].y = 0.5; // a denoised position
//! let back = io::parse_ply(&file.to_bytes(io::FileFormat::Ply)?)?;
//! assert_eq!(back.points[1].y, 0.5);
//! let red = back.ply().and_then(|d| d.element("vertex")).and_then(|v| v.property("red"));
//! assert_eq!(red.and_then(|p| p.scalars()), Some(&io::Values::U8(vec![255, 7])));
//! # Ok::<(), cloud_dictionary::Error>(())
//! ```

mod ply;
mod xyz;
mod stream;
mod tile_files;
mod out_of_core;
#[cfg(feature = "las")]
mod las;

pub use out_of_core::{
    denoise_out_of_core, OutOfCore, OutOfCoreReport, TileJob, AUTO_OVERHEAD, AUTO_TILE_POINTS,
};
pub use ply::{parse_document, Element, PlyDocument, PlyFormat, Property, PropertyData, ScalarType, Values};
pub use tile_files::local_origin;
pub use xyz::XyzExtras;

use crate::error::{check_finite, Error, Result};
use nalgebra::{Point3, Vector3};
use std::borrow::Cow;
use std::path::Path;

/// The file formats, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FileFormat {
    /// `.ply`.
    Ply,
    /// `.xyz` or `.txt`.
    Xyz,
    /// `.las` (feature `las`).
    Las,
    /// `.laz`, compressed LAS (feature `las`).
    Laz,
}

impl FileFormat {
    /// The format of `path`, by its extension (any case).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for another extension.
    pub fn of(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        match path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).as_deref() {
            Some("ply") => Ok(FileFormat::Ply),
            Some("xyz") | Some("txt") => Ok(FileFormat::Xyz),
            Some("las") => Ok(FileFormat::Las),
            Some("laz") => Ok(FileFormat::Laz),
            _ => Err(Error::invalid(
                "path",
                path.display(),
                "extension must be .ply, .xyz, .txt, .las or .laz",
            )),
        }
    }
}

/// Points read from a file, with everything else the file holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CloudFile {
    /// Vertex positions; [`write_file`] writes these (one per input point).
    pub points: Vec<Point3<f64>>,
    normals: Option<Vec<Vector3<f64>>>,
    source: Source,
}

/// Where a [`CloudFile`]'s other contents come from.
#[derive(Debug, Clone, PartialEq, Default)]
enum Source {
    #[default]
    Points,
    Ply(PlyDocument),
    Xyz(XyzExtras),
    #[cfg(feature = "las")]
    Las(Box<las::LasData>),
}

/// The error for LAS and LAZ without the `las` feature.
#[cfg(not(feature = "las"))]
fn no_las() -> Error {
    Error::invalid("format", "las", "LAS and LAZ files need the crate's `las` feature")
}

impl CloudFile {
    /// Points and nothing else.
    pub fn from_points(points: Vec<Point3<f64>>) -> Self {
        Self { points, normals: None, source: Source::Points }
    }

    /// The same points without anything else (attributes, faces, comments).
    pub fn points_only(self) -> Self {
        Self::from_points(self.points)
    }

    /// The whole PLY file, if the points came from one.
    pub fn ply(&self) -> Option<&PlyDocument> {
        match &self.source {
            Source::Ply(document) => Some(document),
            _ => None,
        }
    }

    /// The PLY file, to change its format or comments.
    pub fn ply_mut(&mut self) -> Option<&mut PlyDocument> {
        match &mut self.source {
            Source::Ply(document) => Some(document),
            _ => None,
        }
    }

    /// The rest of each line, if the points came from an XYZ file.
    pub fn xyz(&self) -> Option<&XyzExtras> {
        match &self.source {
            Source::Xyz(extras) => Some(extras),
            _ => None,
        }
    }

    /// The faces as triangles (faces with more corners fanned), from a PLY `face`
    /// element's `vertex_indices` (or `vertex_index`) lists; empty without faces.
    pub fn triangles(&self) -> Vec<[usize; 3]> {
        let Some(list) = self.ply().and_then(face_lists) else { return Vec::new() };
        let PropertyData::List { starts, items, .. } = list else { return Vec::new() };
        let mut triangles = Vec::new();
        for face in starts.windows(2) {
            // Indices were checked to be vertex indices when the file was read.
            let corner = |k: usize| items.get(face[0] + k).unwrap_or(0.0) as usize;
            for t in 1..(face[1] - face[0]).saturating_sub(1) {
                triangles.push([corner(0), corner(t), corner(t + 1)]);
            }
        }
        triangles
    }

    /// The per-point attributes besides the position, by name: PLY vertex properties, or
    /// `column 4`, … for XYZ columns (as many as the first line has).
    pub fn attributes(&self) -> Vec<String> {
        match &self.source {
            Source::Points => Vec::new(),
            #[cfg(feature = "las")]
            Source::Las(data) => las::columns(data)
                .map(|c| c.into_iter().map(|(name, _)| name).collect())
                .unwrap_or_else(|| vec!["(LAS records with waveforms or extra bytes)".into()]),
            Source::Ply(document) => document
                .element("vertex")
                .map(|v| {
                    v.properties().iter().map(|p| p.name().to_string()).filter(|n| !is_axis(n)).collect()
                })
                .unwrap_or_default(),
            Source::Xyz(extras) => {
                let columns = extras.further_columns();
                extras
                    .column_names(columns)
                    .unwrap_or_else(|| (4..4 + columns).map(|c| format!("column {c}")).collect())
            }
        }
    }

    /// Writes `normals` (one per point) with the points: as the PLY properties `nx`, `ny`,
    /// `nz` (replacing the file's own, else added in the coordinates' float type), or as
    /// three XYZ columns after the coordinates.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless there is one normal per point;
    /// [`Error::NonFinite`] for a non-finite one.
    pub fn set_normals(&mut self, normals: Vec<Vector3<f64>>) -> Result<()> {
        if normals.len() != self.points.len() {
            return Err(Error::invalid("normals", normals.len(), "must be one per point"));
        }
        check_finite("normals", normals.iter().flat_map(|n| n.iter()))?;
        self.normals = Some(normals);
        Ok(())
    }

    /// Keeps the points where `keep` (one entry per point) with everything that belongs to
    /// them (their attributes, normals, XYZ columns, LAS records) and drops the others;
    /// faces that use a dropped vertex go too, the others are renumbered.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless `keep` has one entry per point, or when a point
    /// is dropped from a PLY file with elements besides `vertex` and `face` (which may
    /// refer to vertices); the file is unchanged then.
    pub fn retain(&mut self, keep: &[bool]) -> Result<()> {
        if keep.len() != self.points.len() {
            return Err(Error::invalid("keep", keep.len(), "must be one entry per point"));
        }
        match &mut self.source {
            Source::Points => {}
            Source::Ply(document) => document.retain_vertices(keep)?,
            Source::Xyz(extras) => extras.retain_lines(keep),
            #[cfg(feature = "las")]
            Source::Las(data) => ply::retain_where(&mut data.records, keep),
        }
        ply::retain_where(&mut self.points, keep);
        if let Some(normals) = &mut self.normals {
            ply::retain_where(normals, keep);
        }
        Ok(())
    }

    /// Checks that [`retain`](Self::retain) can drop points from this file, without
    /// changing it: to refuse before a long run.
    ///
    /// # Errors
    /// As [`retain`](Self::retain) for a PLY file with elements besides `vertex` and `face`.
    pub fn check_droppable(&self) -> Result<()> {
        match &self.source {
            Source::Ply(document) => document.check_droppable(),
            _ => Ok(()),
        }
    }

    /// Checks that `format` can hold everything the file holds (not faces or list
    /// properties in XYZ, nor text columns in PLY), as [`to_bytes`](Self::to_bytes)
    /// will, without writing anything: to refuse an output before a long run.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming what `format` cannot hold.
    pub fn check_format(&self, format: FileFormat) -> Result<()> {
        match (format, &self.source) {
            (FileFormat::Ply, Source::Xyz(extras))
                if extras.has_columns() && extras.numeric_columns().is_none() =>
            {
                Err(Error::invalid("format", "ply", TEXT_COLUMNS))
            }
            (FileFormat::Xyz, Source::Ply(document)) => {
                if document.elements().iter().any(|e| e.name() != "vertex" && !e.is_empty()) {
                    return Err(Error::invalid("format", "xyz", OTHER_ELEMENTS));
                }
                let lists = document
                    .element("vertex")
                    .is_some_and(|v| v.properties().iter().any(|p| p.scalars().is_none()));
                if lists {
                    return Err(Error::invalid("format", "xyz", VERTEX_LISTS));
                }
                Ok(())
            }
            #[cfg(feature = "las")]
            (FileFormat::Ply | FileFormat::Xyz, Source::Las(data)) if las::columns(data).is_none() => {
                Err(Error::invalid("format", "ply or xyz", LAS_RECORDS))
            }
            (FileFormat::Las | FileFormat::Laz, source) => {
                #[cfg(not(feature = "las"))]
                {
                    let _ = source;
                    Err(no_las())
                }
                #[cfg(feature = "las")]
                {
                    if self.normals.is_some() {
                        return Err(Error::invalid(
                            "format",
                            "las",
                            "a LAS file has no field for normals: write .ply or .xyz",
                        ));
                    }
                    if matches!(source, Source::Las(_)) {
                        return Ok(());
                    }
                    let document = self.document()?;
                    if document.elements().iter().any(|e| e.name() != "vertex" && !e.is_empty()) {
                        return Err(Error::invalid("format", "las", LAS_OTHER));
                    }
                    let vertex = document.element("vertex");
                    let held = |p: &Property| {
                        is_axis(p.name()) || (las::FIELDS.contains(&p.name()) && p.scalars().is_some())
                    };
                    let other = vertex.is_some_and(|v| !v.properties().iter().all(held));
                    let colours = ["red", "green", "blue"]
                        .iter()
                        .filter(|c| vertex.and_then(|v| v.property(c)).is_some())
                        .count();
                    if other || colours % 3 != 0 {
                        return Err(Error::invalid("format", "las", LAS_OTHER));
                    }
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    /// The file's bytes in `format`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite point; [`Error::InvalidParameter`] if the
    /// points are not one per vertex (or line) of the file read, or if `format` cannot hold
    /// what the file holds ([`check_format`](Self::check_format)).
    pub fn to_bytes(&self, format: FileFormat) -> Result<Vec<u8>> {
        self.check_format(format)?;
        check_finite("points", self.points.iter().flat_map(|p| p.coords.iter()))?;
        let expected = match &self.source {
            Source::Points => self.points.len(),
            Source::Ply(document) => document.element("vertex").map_or(0, Element::len),
            Source::Xyz(extras) => extras.lines(),
            #[cfg(feature = "las")]
            Source::Las(data) => data.records.len(),
        };
        if expected != self.points.len() {
            return Err(Error::invalid(
                "points",
                self.points.len(),
                "must be one per point of the file read",
            ));
        }
        match format {
            FileFormat::Ply => self.ply_bytes(),
            FileFormat::Xyz => self.xyz_bytes(),
            FileFormat::Las | FileFormat::Laz => self.las_bytes(format == FileFormat::Laz),
        }
    }

    #[cfg(not(feature = "las"))]
    fn las_bytes(&self, _compressed: bool) -> Result<Vec<u8>> {
        Err(no_las())
    }

    /// LAS or LAZ: the file's own records with new positions, or new records with the
    /// points' colours and intensities ([`check_format`](Self::check_format) allows no
    /// other attribute).
    #[cfg(feature = "las")]
    fn las_bytes(&self, compressed: bool) -> Result<Vec<u8>> {
        if let Source::Las(data) = &self.source {
            return las::bytes(data, &self.points, compressed);
        }
        let document = self.document()?;
        let vertex = document.element("vertex");
        let scalars = |name: &str| vertex.and_then(|v| v.property(name)).and_then(Property::scalars);
        las::new_file(&self.points, scalars, compressed)
    }

    /// The file as a PLY document: its own, or one made of its points and columns.
    fn document(&self) -> Result<Cow<'_, PlyDocument>> {
        Ok(match &self.source {
            Source::Ply(document) => Cow::Borrowed(document),
            Source::Points => Cow::Owned(ply::points_document(&self.points, PlyFormat::BinaryLittleEndian)),
            Source::Xyz(extras) => Cow::Owned(xyz_as_ply(extras, &self.points)?),
            #[cfg(feature = "las")]
            Source::Las(data) => {
                let mut document = ply::points_document(&self.points, PlyFormat::BinaryLittleEndian);
                let columns =
                    las::columns(data).ok_or_else(|| Error::invalid("format", "ply", LAS_RECORDS))?;
                document.add_vertex_columns(columns.into_iter());
                Cow::Owned(document)
            }
        })
    }

    fn ply_bytes(&self) -> Result<Vec<u8>> {
        let document = self.document()?;
        let document = document.as_ref();
        let float = |name: &str| {
            let declared =
                document.element("vertex").and_then(|v| v.property(name)).and_then(Property::scalars);
            declared.map(Values::kind).filter(|k| k.is_float())
        };
        let coordinates = float("x").unwrap_or(ScalarType::F64);
        let mut vertex: Vec<(&str, PropertyData)> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(a, &name)| {
                let kind = float(name).unwrap_or(coordinates);
                (name, PropertyData::Scalar(Values::from_f64(kind, self.points.iter().map(|p| p[a]))))
            })
            .collect();
        if let Some(normals) = &self.normals {
            for (a, name) in ["nx", "ny", "nz"].into_iter().enumerate() {
                let kind = float(name).unwrap_or(coordinates);
                vertex
                    .push((name, PropertyData::Scalar(Values::from_f64(kind, normals.iter().map(|n| n[a])))));
            }
        }
        // Without a vertex element there are no points (checked above) to write.
        Ok(document.bytes_with(&vertex))
    }

    fn xyz_bytes(&self) -> Result<Vec<u8>> {
        let normal = |i: usize, out: &mut String, separator: &str| {
            if let Some(n) = &self.normals {
                out.push_str(&format!("{:?}{separator}{:?}{separator}{:?}", n[i].x, n[i].y, n[i].z));
            }
        };
        match &self.source {
            Source::Points => Ok(xyz::bytes(&self.points, &[], false, |i, out| normal(i, out, " "))),
            Source::Xyz(extras) => {
                // Normals go first among the columns: a header line naming them says so.
                let mut header = extras.header.clone();
                if let (Some(_), Some(names)) = (&self.normals, extras.column_names(self.attributes().len()))
                {
                    if let Some(line) = header.last_mut() {
                        *line = format!("# x y z nx ny nz {}", names.join(" ")).trim_end().to_string();
                    }
                }
                let separator = if extras.commas { "," } else { " " };
                Ok(xyz::bytes(&self.points, &header, extras.commas, |i, out| {
                    normal(i, out, separator);
                    let rest = extras.rest(i).unwrap_or("");
                    if !out.is_empty() && !rest.is_empty() {
                        out.push(if extras.commas { ',' } else { ' ' });
                    }
                    out.push_str(rest);
                }))
            }
            _ => {
                let document = self.document()?;
                let document = document.as_ref();
                let no_normals = Vec::new();
                let overrides: Vec<(&str, PropertyData)> = match &self.normals {
                    Some(normals) => ["nx", "ny", "nz"]
                        .into_iter()
                        .enumerate()
                        .map(|(a, name)| {
                            (name, PropertyData::Scalar(Values::F64(normals.iter().map(|n| n[a]).collect())))
                        })
                        .collect(),
                    None => no_normals,
                };
                let columns: Vec<(&str, &Values)> = match document.element("vertex") {
                    Some(vertex) => {
                        let mut columns = Vec::new();
                        for (name, data) in vertex.columns_with(&overrides) {
                            match data {
                                _ if is_axis(name) => {}
                                PropertyData::Scalar(values) => columns.push((name, values)),
                                PropertyData::List { .. } => {
                                    return Err(Error::invalid("format", "xyz", VERTEX_LISTS))
                                }
                            }
                        }
                        columns
                    }
                    None => Vec::new(),
                };
                let mut header: Vec<String> = document
                    .comments
                    .iter()
                    .map(|c| format!("# {}", c.strip_prefix("comment ").unwrap_or(c)))
                    .collect();
                if !columns.is_empty() {
                    let names: Vec<&str> = columns.iter().map(|(n, _)| *n).collect();
                    header.push(format!("# x y z {}", names.join(" ")));
                }
                let mut text = Vec::new();
                Ok(xyz::bytes(&self.points, &header, false, |i, out| {
                    for (k, (_, values)) in columns.iter().enumerate() {
                        if k > 0 {
                            out.push(' ');
                        }
                        text.clear();
                        values.write(i, PlyFormat::Ascii, &mut text);
                        out.push_str(&String::from_utf8_lossy(&text));
                    }
                }))
            }
        }
    }
}

/// What one format cannot hold of another.
#[cfg(feature = "las")]
const LAS_RECORDS: &str =
    "the LAS records hold waveforms or extra bytes, which have no columns: write .las or .laz, or drop them (points only)";
#[cfg(feature = "las")]
const LAS_OTHER: &str = "a LAS file holds the attributes named like its record fields (intensity, return_number, classification, gps_time, red, green and blue, ...), not other attributes or faces: write .ply, or drop them (points only)";
const TEXT_COLUMNS: &str =
    "the XYZ file's further columns are not numbers on every line: write .xyz, or drop them (points only)";
const OTHER_ELEMENTS: &str =
    "an XYZ file cannot hold the PLY file's other elements (faces): write .ply, or drop them (points only)";
const VERTEX_LISTS: &str =
    "an XYZ file cannot hold list properties of vertices: write .ply, or drop them (points only)";

/// Whether a vertex property is a coordinate.
fn is_axis(name: &str) -> bool {
    matches!(name, "x" | "y" | "z")
}

/// The face element's vertex lists.
fn face_lists(document: &PlyDocument) -> Option<&PropertyData> {
    let face = document.element("face")?;
    face.corner_lists().map(|at| face.properties()[at].data())
}

/// A PLY document of an XYZ file's further columns (`double` properties named by the
/// header line, else `column4`, …), its header lines as comments.
fn xyz_as_ply(extras: &XyzExtras, points: &[Point3<f64>]) -> Result<PlyDocument> {
    let mut document = ply::points_document(points, PlyFormat::BinaryLittleEndian);
    document
        .comments
        .extend(extras.header.iter().map(|h| format!("comment {}", h.trim_start_matches('#').trim())));
    if extras.has_columns() {
        let Some(columns) = extras.numeric_columns() else {
            return Err(Error::invalid("format", "ply", TEXT_COLUMNS));
        };
        let names = extras
            .column_names(columns.len())
            .unwrap_or_else(|| (4..4 + columns.len()).map(|c| format!("column{c}")).collect());
        document.add_vertex_columns(names.into_iter().zip(columns.into_iter().map(Values::F64)));
    }
    Ok(document)
}

/// Reads `.ply` or `.xyz` (also `.txt`), chosen by the extension.
///
/// # Errors
/// [`Error::Io`] if the file cannot be read; [`Error::InvalidParameter`] for another
/// extension; the format readers' errors.
pub fn read(path: impl AsRef<Path>) -> Result<CloudFile> {
    let path = path.as_ref();
    let format = FileFormat::of(path)?;
    let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
    match format {
        FileFormat::Ply => parse_ply(&bytes),
        FileFormat::Xyz => parse_xyz_file(&bytes),
        FileFormat::Las | FileFormat::Laz => parse_las(bytes),
    }
    .map_err(|e| e.in_file(path))
}

/// Parses a LAS or LAZ file (feature `las`) into its points, keeping every record (all
/// its fields) and the header (scale, offset, VLRs) to write it back.
///
/// # Errors
/// [`Error::MalformedBinary`] for a file the `las` crate cannot read, or one with fewer
/// records than its header declares; without the feature, [`Error::InvalidParameter`].
pub fn parse_las(bytes: Vec<u8>) -> Result<CloudFile> {
    #[cfg(feature = "las")]
    {
        let (points, data) = las::parse(bytes)?;
        Ok(CloudFile { points, normals: None, source: Source::Las(Box::new(data)) })
    }
    #[cfg(not(feature = "las"))]
    {
        let _ = bytes;
        Err(no_las())
    }
}

/// Writes `points` alone as `.ply` (binary little endian, `double` coordinates), `.xyz`,
/// or `.las`/`.laz` (feature `las`: offset at the low corner, scale a ten-millionth of the
/// extent), chosen by the extension; the file is replaced in one step.
///
/// # Errors
/// [`Error::Io`] if the file cannot be written; [`Error::InvalidParameter`] for another
/// extension; [`Error::NonFinite`] for non-finite points.
pub fn write(path: impl AsRef<Path>, points: &[Point3<f64>]) -> Result<()> {
    let path = path.as_ref();
    check_finite("points", points.iter().flat_map(|p| p.coords.iter()))?;
    let bytes = match FileFormat::of(path)? {
        FileFormat::Ply => ply_bytes(points, PlyFormat::BinaryLittleEndian),
        FileFormat::Xyz => xyz_bytes(points),
        format @ (FileFormat::Las | FileFormat::Laz) => {
            CloudFile::from_points(points.to_vec()).to_bytes(format)?
        }
    };
    super::write_atomically(path, &bytes)
}

/// Writes `file` (its points and everything else it holds, [`CloudFile::to_bytes`]) in
/// the format of `path`'s extension; the file is replaced in one step.
///
/// # Errors
/// [`Error::Io`] if the file cannot be written; [`Error::InvalidParameter`] for another
/// extension; [`CloudFile::to_bytes`]'s errors.
pub fn write_file(path: impl AsRef<Path>, file: &CloudFile) -> Result<()> {
    let path = path.as_ref();
    let bytes = file.to_bytes(FileFormat::of(path)?)?;
    super::write_atomically(path, &bytes)
}

/// XYZ text: `x y z` per line, full `f64` precision.
pub fn xyz_bytes(points: &[Point3<f64>]) -> Vec<u8> {
    xyz::bytes(points, &[], false, |_, _| {})
}

/// Parses XYZ text into its points.
///
/// # Errors
/// [`Error::Malformed`] for a line with fewer than three numbers or a non-finite value.
pub fn parse_xyz(bytes: &[u8]) -> Result<Vec<Point3<f64>>> {
    xyz::parse(bytes, false).map(|(points, _)| points)
}

/// Parses XYZ text into its points and the rest of its lines.
///
/// # Errors
/// As [`parse_xyz`].
pub fn parse_xyz_file(bytes: &[u8]) -> Result<CloudFile> {
    let (points, extras) = xyz::parse(bytes, true)?;
    Ok(CloudFile { points, normals: None, source: Source::Xyz(extras) })
}

/// A PLY file of `points` (`double` x, y, z) in `format`.
pub fn ply_bytes(points: &[Point3<f64>], format: PlyFormat) -> Vec<u8> {
    ply::points_document(points, format).to_bytes()
}

/// Parses a PLY file (see the [module docs](self)) into its points, keeping the rest.
///
/// # Errors
/// [`Error::Malformed`] for a bad header or ASCII body (with the line);
/// [`Error::MalformedBinary`] for a truncated binary body (with the byte offset);
/// [`Error::Malformed`] for a missing `x`/`y`/`z`, an unsupported property type, a
/// non-finite coordinate or a face index that is not a vertex index.
pub fn parse_ply(bytes: &[u8]) -> Result<CloudFile> {
    let document = parse_document(bytes)?;
    let points = match document.element("vertex") {
        None => Vec::new(),
        Some(vertex) => {
            let axis = |a| vertex.property(a).and_then(Property::scalars);
            let (Some(x), Some(y), Some(z)) = (axis("x"), axis("y"), axis("z")) else {
                return Err(Error::malformed(0, 0, "vertex element lacks x, y or z"));
            };
            // One value per vertex, finite: `parse_document` checked both.
            let (x, y, z) = (x.to_f64(), y.to_f64(), z.to_f64());
            x.iter().zip(y.iter()).zip(z.iter()).map(|((&x, &y), &z)| Point3::new(x, y, z)).collect()
        }
    };
    if let Some(PropertyData::List { items, .. }) = face_lists(&document) {
        let n = points.len() as f64;
        if (0..items.len()).any(|i| items.get(i).is_none_or(|v| !(0.0..n).contains(&v) || v.fract() != 0.0)) {
            return Err(Error::malformed(0, 0, "face index is not a vertex index"));
        }
    }
    Ok(CloudFile { points, normals: None, source: Source::Ply(document) })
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
        assert_eq!(read.triangles(), vec![[0, 1, 2]]);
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
        assert_eq!(parse_ply(good.as_bytes()).unwrap().triangles(), vec![[0, 1, 2]]);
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

    /// A PLY file with colours, normals, an intensity of every integer type, faces and
    /// comments, in all three formats.
    fn rich_ply(format: &str) -> Vec<u8> {
        let header = format!(
            "ply\nformat {format} 1.0\ncomment scanned by a test\nobj_info rig 7\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty char c\nproperty short s\nproperty ushort us\nproperty int i\nproperty uint ui\nproperty double confidence\nelement face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\nend_header\n"
        );
        let document = parse_document(
            format!("{}0 0 0 0 0 1 255 -128 -32768 65535 -2147483648 4294967295 0.1\n1 0 0 0 0 1 7 127 32767 0 2147483647 0 1e-300\n0 1 0 0 0 1 0 0 0 1 0 1 -0\n1 1 0.5 0 0 1 9 -1 -1 9 -1 9 123456789.125\n3 0 1 2 1\n4 0 1 3 2 250\n", header.replace(format, "ascii")).as_bytes(),
        )
        .unwrap();
        let mut document = document;
        document.format = match format {
            "ascii" => PlyFormat::Ascii,
            "binary_little_endian" => PlyFormat::BinaryLittleEndian,
            _ => PlyFormat::BinaryBigEndian,
        };
        document.to_bytes()
    }

    #[test]
    fn every_ply_attribute_face_and_comment_round_trips_with_new_positions() {
        for format in ["ascii", "binary_little_endian", "binary_big_endian"] {
            let bytes = rich_ply(format);
            let mut file = parse_ply(&bytes).unwrap();
            assert_eq!(file.triangles(), vec![[0, 1, 2], [0, 1, 3], [0, 3, 2]], "{format}");
            assert_eq!(file.attributes(), ["nx", "ny", "nz", "red", "c", "s", "us", "i", "ui", "confidence"]);
            let moved: Vec<_> = file.points.iter().map(|p| p + Vector3::new(0.1, 0.2, 1.0 / 3.0)).collect();
            file.points = moved.clone();
            let back = parse_ply(&file.to_bytes(FileFormat::Ply).unwrap()).unwrap();
            let (a, b) = (file.ply().unwrap(), back.ply().unwrap());
            assert_eq!(a.format, b.format);
            assert_eq!(b.comments, ["comment scanned by a test", "obj_info rig 7"], "{format}");
            assert_eq!(a.element("face"), b.element("face"), "{format}: faces and their flags");
            for property in a.element("vertex").unwrap().properties() {
                let name = property.name();
                let read = b.element("vertex").unwrap().property(name).unwrap();
                if is_axis(name) {
                    assert_eq!(read.scalars().unwrap().kind(), ScalarType::F32, "positions keep their type");
                } else {
                    assert_eq!(read, property, "{format}: {name}");
                }
            }
            // The new positions, rounded to the file's `float`.
            let rounded: Vec<_> = moved.iter().map(|p| p.map(|v| v as f32 as f64)).collect();
            assert_eq!(back.points, rounded, "{format}");
            // A second write is the same file, byte for byte.
            assert_eq!(
                back.to_bytes(FileFormat::Ply).unwrap(),
                parse_ply(&back.to_bytes(FileFormat::Ply).unwrap())
                    .unwrap()
                    .to_bytes(FileFormat::Ply)
                    .unwrap()
            );
        }
    }

    #[test]
    fn normals_replace_the_files_own_or_are_added() {
        let mut file = parse_ply(&rich_ply("binary_little_endian")).unwrap();
        let normals = vec![Vector3::new(0.6, 0.0, 0.8); 4];
        file.set_normals(normals.clone()).unwrap();
        let back = parse_ply(&file.to_bytes(FileFormat::Ply).unwrap()).unwrap();
        let vertex = back.ply().unwrap().element("vertex").unwrap();
        assert_eq!(vertex.properties().len(), 13, "replaced in place, none added");
        assert_eq!(vertex.property("nx").unwrap().scalars(), Some(&Values::F32(vec![0.6; 4])));
        let mut plain = CloudFile::from_points(points());
        plain.set_normals(vec![Vector3::z(); 20]).unwrap();
        let back = parse_ply(&plain.to_bytes(FileFormat::Ply).unwrap()).unwrap();
        assert_eq!(back.attributes(), ["nx", "ny", "nz"]);
        assert_eq!(back.points, points());
        let text = String::from_utf8(plain.to_bytes(FileFormat::Xyz).unwrap()).unwrap();
        assert!(text.lines().all(|l| l.ends_with(" 0.0 0.0 1.0")), "{text}");
        assert!(matches!(plain.set_normals(normals), Err(Error::InvalidParameter { .. })));
        assert!(matches!(
            plain.set_normals(vec![Vector3::new(f64::NAN, 0.0, 1.0); 20]),
            Err(Error::NonFinite { .. })
        ));
    }

    #[test]
    fn xyz_columns_and_header_are_kept_and_convert_to_ply() {
        let text =
            b"# scanner 3\n# x y z intensity label\n1,2,3,0.5,7\n\n4,5,6,0.25,8\r\n# later\n7,8,9,1,9\n";
        let mut file = parse_xyz_file(text).unwrap();
        assert_eq!(file.attributes(), ["intensity", "label"]);
        file.points[0].x = 1.5;
        let back = String::from_utf8(file.to_bytes(FileFormat::Xyz).unwrap()).unwrap();
        assert_eq!(
            back,
            "# scanner 3\n# x y z intensity label\n1.5,2.0,3.0,0.5,7\n4.0,5.0,6.0,0.25,8\n7.0,8.0,9.0,1,9\n"
        );
        let ply = parse_ply(&file.to_bytes(FileFormat::Ply).unwrap()).unwrap();
        let vertex = ply.ply().unwrap().element("vertex").unwrap();
        assert_eq!(vertex.property("label").unwrap().scalars(), Some(&Values::F64(vec![7.0, 8.0, 9.0])));
        assert_eq!(ply.points[0].x.to_bits(), 1.5f64.to_bits());
        assert!(ply.ply().unwrap().comments.contains(&"comment scanner 3".to_string()));
        // Text columns have no PLY type: an error, unless dropped on purpose.
        let words = parse_xyz_file(b"1 2 3 red\n4 5 6 blue\n").unwrap();
        assert!(matches!(words.to_bytes(FileFormat::Ply), Err(Error::InvalidParameter { .. })));
        assert_eq!(
            words.clone().points_only().to_bytes(FileFormat::Ply).unwrap(),
            ply_bytes(&words.points, PlyFormat::BinaryLittleEndian)
        );
        assert_eq!(words.attributes(), ["column 4"]);
    }

    #[test]
    fn ply_to_xyz_keeps_vertex_properties_and_refuses_faces() {
        let file = parse_ply(&rich_ply("ascii")).unwrap();
        assert!(matches!(file.to_bytes(FileFormat::Xyz), Err(Error::InvalidParameter { .. })));
        let header = "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty float q\nend_header\n0 0 0 1 0.1\n1 1 1 2 1e-30\n";
        let file = parse_ply(header.as_bytes()).unwrap();
        let text = String::from_utf8(file.to_bytes(FileFormat::Xyz).unwrap()).unwrap();
        assert_eq!(text, "# x y z red q\n0.0 0.0 0.0 1 0.1\n1.0 1.0 1.0 2 1e-30\n");
        let back = parse_xyz_file(text.as_bytes()).unwrap();
        assert_eq!(back.attributes(), ["red", "q"]);
        // Points must stay one per vertex.
        let mut fewer = file.clone();
        fewer.points.pop();
        assert!(matches!(fewer.to_bytes(FileFormat::Ply), Err(Error::InvalidParameter { .. })));
    }

    /// A LAS file with UTM-like offsets, a coordinate-system VLR and every field of point
    /// format 3 (GPS time and colour) varied over its records.
    #[cfg(feature = "las")]
    fn survey(compressed: bool) -> Vec<u8> {
        let mut builder = ::las::Builder::from((1, 2));
        builder.point_format = ::las::point::Format::new(3).unwrap();
        builder.point_format.is_compressed = compressed;
        builder.transforms.x = ::las::Transform { scale: 0.001, offset: 500_000.0 };
        builder.transforms.y = ::las::Transform { scale: 0.001, offset: 4_000_000.0 };
        builder.transforms.z = ::las::Transform { scale: 0.01, offset: 0.0 };
        builder.vlrs.push(::las::Vlr {
            user_id: "LASF_Projection".into(),
            record_id: 2112,
            description: "OGC WKT".into(),
            data: b"PROJCS[\"WGS 84 / UTM zone 32N\"]\0".to_vec(),
        });
        let mut writer =
            ::las::Writer::new(std::io::Cursor::new(Vec::new()), builder.into_header().unwrap()).unwrap();
        for i in 0..200u16 {
            let f = f64::from(i);
            writer
                .write_point(::las::Point {
                    x: 500_123.0 + 0.125 * f,
                    y: 4_000_456.5 + 0.25 * (f * 0.1).sin(),
                    z: 100.0 + 0.01 * f64::from(i % 37),
                    intensity: i * 300,
                    return_number: (i % 5 + 1) as u8,
                    number_of_returns: 5,
                    scan_direction: if i % 2 == 0 {
                        ::las::point::ScanDirection::LeftToRight
                    } else {
                        ::las::point::ScanDirection::RightToLeft
                    },
                    is_edge_of_flight_line: i % 7 == 0,
                    classification: ::las::point::Classification::new((i % 10) as u8).unwrap(),
                    is_synthetic: i % 3 == 0,
                    is_key_point: i % 4 == 0,
                    is_withheld: i % 5 == 0,
                    scan_angle: f32::from((i % 90) as u8) - 45.0,
                    user_data: (i % 256) as u8,
                    point_source_id: 7 + i,
                    gps_time: Some(1.5e8 + f * 1e-3),
                    color: Some(::las::Color::new(i, 65535 - i, i * 3)),
                    ..Default::default()
                })
                .unwrap();
        }
        writer.into_inner().unwrap().into_inner()
    }

    #[cfg(feature = "las")]
    #[test]
    fn las_and_laz_keep_every_field_and_the_header_with_new_positions() {
        for compressed in [false, true] {
            let mut file = parse_las(survey(compressed)).unwrap();
            assert_eq!(file.points.len(), 200);
            assert!(file.attributes().contains(&"gps_time".to_string()));
            for p in &mut file.points {
                p.z += 0.25; // a multiple of the file's z scale: exact
            }
            for (format, as_compressed) in [(FileFormat::Las, false), (FileFormat::Laz, true)] {
                let back = parse_las(file.to_bytes(format).unwrap()).unwrap();
                let (Source::Las(a), Source::Las(b)) = (&file.source, &back.source) else {
                    panic!("LAS sources")
                };
                let own = |h: &::las::Header| -> Vec<::las::Vlr> {
                    h.vlrs().iter().filter(|v| !las::is_laszip(v)).cloned().collect()
                };
                assert_eq!(own(&b.header), own(&a.header), "the coordinate system and other VLRs");
                assert_eq!(own(&a.header).len(), 1);
                assert_eq!(b.header.transforms(), a.header.transforms(), "scale and offset");
                assert_eq!(b.header.point_format().is_compressed, as_compressed);
                for ((old, new), p) in a.records.iter().zip(&b.records).zip(&file.points) {
                    assert_eq!(
                        &::las::Point { x: old.x, y: old.y, z: p.z, ..new.clone() },
                        &::las::Point { z: p.z, ..old.clone() }
                    );
                    assert_eq!((new.x.to_bits(), new.y.to_bits()), (old.x.to_bits(), old.y.to_bits()));
                    assert!((new.z - p.z).abs() < 1e-9);
                }
            }
            // To PLY: the fields as typed properties.
            let ply = parse_ply(&file.to_bytes(FileFormat::Ply).unwrap()).unwrap();
            let vertex = ply.ply().unwrap().element("vertex").unwrap();
            assert_eq!(vertex.property("intensity").unwrap().scalars().unwrap().get(3), Some(900.0));
            assert_eq!(vertex.property("classification").unwrap().scalars().unwrap().get(13), Some(3.0));
            assert_eq!(vertex.property("gps_time").unwrap().scalars().unwrap().get(2), Some(1.5e8 + 2e-3));
            // Back to LAS from PLY: every field, from the properties named like them.
            let again = parse_las(ply.to_bytes(FileFormat::Las).unwrap()).unwrap();
            let (Source::Las(a), Source::Las(b)) = (&file.source, &again.source) else {
                panic!("LAS sources")
            };
            for (old, new) in a.records.iter().zip(&b.records) {
                assert_eq!(
                    &::las::Point { x: 0.0, y: 0.0, z: 0.0, ..new.clone() },
                    &::las::Point { x: 0.0, y: 0.0, z: 0.0, ..old.clone() }
                );
            }
            // No normals in LAS.
            let mut with_normals = file.clone();
            with_normals.set_normals(vec![Vector3::z(); 200]).unwrap();
            assert!(matches!(with_normals.to_bytes(FileFormat::Las), Err(Error::InvalidParameter { .. })));
        }
    }

    #[cfg(feature = "las")]
    #[test]
    fn other_files_become_las_with_their_colours_or_are_refused() {
        let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n0 0 0 255 0 1\n1 2 3 0 128 2\n";
        let file = parse_ply(text.as_bytes()).unwrap();
        let las = parse_las(file.to_bytes(FileFormat::Laz).unwrap()).unwrap();
        let Source::Las(data) = &las.source else { panic!("a LAS source") };
        assert_eq!(data.records[0].color, Some(::las::Color::new(65535, 0, 257)));
        assert!((las.points[1] - Point3::new(1.0, 2.0, 3.0)).norm() < 1e-6);
        assert!(matches!(
            parse_ply(&rich_ply("ascii")).unwrap().to_bytes(FileFormat::Las),
            Err(Error::InvalidParameter { .. })
        ));
        let plain = CloudFile::from_points(points());
        let back = parse_las(plain.to_bytes(FileFormat::Las).unwrap()).unwrap();
        let error = back.points.iter().zip(points()).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
        assert!(error < 1e-7, "quantised to a ten-millionth of the extent: {error}");
        // Corrupt files are errors, not panics.
        let bytes = survey(true);
        for cut in [0, 10, 200, bytes.len() / 2, bytes.len() - 1] {
            assert!(parse_las(bytes[..cut].to_vec()).is_err(), "cut at {cut}");
        }
        let mut flipped = survey(false);
        flipped[110] ^= 0xff;
        let _ = parse_las(flipped); // read or refused, without a panic
    }

    /// Found in review: files the readers accepted but the writers broke or refused.
    #[test]
    fn review_cases_read_and_write_consistently() {
        // Two elements of one name: refused at read (writing one panicked).
        let twice = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 1\n";
        assert!(matches!(parse_ply(twice), Err(Error::Malformed { .. })));
        // XYZ header names that repeat or rename a coordinate are not used as PLY names.
        for text in [&b"# x y z x\n1 2 3 4\n"[..], b"# x y z a a\n1 2 3 4 5\n"] {
            let file = parse_xyz_file(text).unwrap();
            assert!(parse_ply(&file.to_bytes(FileFormat::Ply).unwrap()).is_ok());
        }
        // Normals into an XYZ file whose header names its columns: the names follow.
        let mut file = parse_xyz_file(b"# x y z intensity\n1,2,3,7\n").unwrap();
        file.set_normals(vec![Vector3::z()]).unwrap();
        let text = String::from_utf8(file.to_bytes(FileFormat::Xyz).unwrap()).unwrap();
        assert_eq!(text, "# x y z nx ny nz intensity\n1.0,2.0,3.0,0.0,0.0,1.0,7\n");
        assert_eq!(parse_xyz_file(text.as_bytes()).unwrap().attributes(), ["nx", "ny", "nz", "intensity"]);
        // PLY comments do not pile up through XYZ.
        let ply = parse_ply(b"ply\nformat ascii 1.0\ncomment scanner A\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").unwrap();
        let xyz = String::from_utf8(ply.to_bytes(FileFormat::Xyz).unwrap()).unwrap();
        assert!(xyz.starts_with("# scanner A\n"), "{xyz}");
    }

    /// Found in review: float colours are fractions of full scale, and a flat grid's LAZ
    /// file (about 70 points per byte) reads back.
    #[cfg(feature = "las")]
    #[test]
    fn float_colours_and_very_compressible_laz_files() {
        let text = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float red\nproperty float green\nproperty float blue\nend_header\n0 0 0 1.0 0.5 0.25\n";
        let las = parse_las(parse_ply(text).unwrap().to_bytes(FileFormat::Las).unwrap()).unwrap();
        let Source::Las(data) = &las.source else { panic!("a LAS source") };
        assert_eq!(data.records[0].color, Some(::las::Color::new(65535, 32768, 16384)));
        let grid: Vec<Point3<f64>> =
            (0..250_000).map(|i| Point3::new((i % 500) as f64, (i / 500) as f64, 0.0)).collect();
        let bytes = CloudFile::from_points(grid.clone()).to_bytes(FileFormat::Laz).unwrap();
        assert!(grid.len() > 20 * bytes.len(), "{} bytes", bytes.len());
        assert_eq!(parse_las(bytes).unwrap().points.len(), grid.len());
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
