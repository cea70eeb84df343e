//! PLY files held whole: every element, property and header comment, column by column in
//! the types the file declares, so that a file can be written back with only its
//! positions (and optionally its normals) changed.

use crate::error::{Error, Result};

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

impl PlyFormat {
    fn name(self) -> &'static str {
        match self {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
            PlyFormat::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// The scalar types of PLY properties.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    /// `char` / `int8`.
    I8,
    /// `uchar` / `uint8`.
    U8,
    /// `short` / `int16`.
    I16,
    /// `ushort` / `uint16`.
    U16,
    /// `int` / `int32`.
    I32,
    /// `uint` / `uint32`.
    U32,
    /// `float` / `float32`.
    F32,
    /// `double` / `float64`.
    F64,
}

impl ScalarType {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => ScalarType::I8,
            "uchar" | "uint8" => ScalarType::U8,
            "short" | "int16" => ScalarType::I16,
            "ushort" | "uint16" => ScalarType::U16,
            "int" | "int32" => ScalarType::I32,
            "uint" | "uint32" => ScalarType::U32,
            "float" | "float32" => ScalarType::F32,
            "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }

    /// The name the header writes.
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::I8 => "char",
            ScalarType::U8 => "uchar",
            ScalarType::I16 => "short",
            ScalarType::U16 => "ushort",
            ScalarType::I32 => "int",
            ScalarType::U32 => "uint",
            ScalarType::F32 => "float",
            ScalarType::F64 => "double",
        }
    }

    /// Bytes per value in a binary body.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }

    /// Writes the list length `n` in this type (lists' lengths are integers that fit it:
    /// they were read in it).
    fn write(self, n: usize, format: PlyFormat, out: &mut Vec<u8>) {
        use std::io::Write as _;
        let little = format == PlyFormat::BinaryLittleEndian;
        macro_rules! bytes {
            ($t:ty) => {{
                let v = n as $t;
                out.extend_from_slice(&if little { v.to_le_bytes() } else { v.to_be_bytes() })
            }};
        }
        match (format, self) {
            // Writing into a `Vec` cannot fail.
            (PlyFormat::Ascii, ScalarType::F32) => {
                let _ = write!(out, "{:?}", n as f32);
            }
            (PlyFormat::Ascii, ScalarType::F64) => {
                let _ = write!(out, "{:?}", n as f64);
            }
            (PlyFormat::Ascii, _) => {
                let _ = write!(out, "{n}");
            }
            (_, ScalarType::I8) => bytes!(i8),
            (_, ScalarType::U8) => bytes!(u8),
            (_, ScalarType::I16) => bytes!(i16),
            (_, ScalarType::U16) => bytes!(u16),
            (_, ScalarType::I32) => bytes!(i32),
            (_, ScalarType::U32) => bytes!(u32),
            (_, ScalarType::F32) => bytes!(f32),
            (_, ScalarType::F64) => bytes!(f64),
        }
    }

    /// Whether the type is `float` or `double`.
    pub fn is_float(self) -> bool {
        matches!(self, ScalarType::F32 | ScalarType::F64)
    }
}

/// One property's values over an element's records, in the declared type.
#[derive(Debug, Clone, PartialEq)]
#[allow(missing_docs)] // the variants are the scalar types
pub enum Values {
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Runs `$body` with `$v` bound to the vector inside any [`Values`].
macro_rules! each {
    ($values:expr, $v:ident => $body:expr) => {
        match $values {
            Values::I8($v) => $body,
            Values::U8($v) => $body,
            Values::I16($v) => $body,
            Values::U16($v) => $body,
            Values::I32($v) => $body,
            Values::U32($v) => $body,
            Values::F32($v) => $body,
            Values::F64($v) => $body,
        }
    };
}

impl Values {
    /// Keeps value `i` where `keep[i]` (values past `keep`'s end are kept).
    fn retain_where(&mut self, keep: &[bool]) {
        each!(self, v => retain_where(v, keep))
    }

    /// No values of type `kind`.
    pub fn new(kind: ScalarType) -> Self {
        match kind {
            ScalarType::I8 => Values::I8(Vec::new()),
            ScalarType::U8 => Values::U8(Vec::new()),
            ScalarType::I16 => Values::I16(Vec::new()),
            ScalarType::U16 => Values::U16(Vec::new()),
            ScalarType::I32 => Values::I32(Vec::new()),
            ScalarType::U32 => Values::U32(Vec::new()),
            ScalarType::F32 => Values::F32(Vec::new()),
            ScalarType::F64 => Values::F64(Vec::new()),
        }
    }

    /// `values` converted to `kind` (rounded to `float`, or to the nearest integer in range).
    pub fn from_f64(kind: ScalarType, values: impl IntoIterator<Item = f64>) -> Self {
        let mut out = Values::new(kind);
        for v in values {
            out.push_f64(v);
        }
        out
    }

    /// The type of the values.
    pub fn kind(&self) -> ScalarType {
        match self {
            Values::I8(_) => ScalarType::I8,
            Values::U8(_) => ScalarType::U8,
            Values::I16(_) => ScalarType::I16,
            Values::U16(_) => ScalarType::U16,
            Values::I32(_) => ScalarType::I32,
            Values::U32(_) => ScalarType::U32,
            Values::F32(_) => ScalarType::F32,
            Values::F64(_) => ScalarType::F64,
        }
    }

    /// The number of values.
    pub fn len(&self) -> usize {
        each!(self, v => v.len())
    }

    /// Whether there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as `f64` (exact for every type), `None` past the end.
    pub fn get(&self, i: usize) -> Option<f64> {
        match self {
            Values::F64(v) => v.get(i).copied(),
            Values::I8(v) => v.get(i).map(|&x| f64::from(x)),
            Values::U8(v) => v.get(i).map(|&x| f64::from(x)),
            Values::I16(v) => v.get(i).map(|&x| f64::from(x)),
            Values::U16(v) => v.get(i).map(|&x| f64::from(x)),
            Values::I32(v) => v.get(i).map(|&x| f64::from(x)),
            Values::U32(v) => v.get(i).map(|&x| f64::from(x)),
            Values::F32(v) => v.get(i).map(|&x| f64::from(x)),
        }
    }

    /// Every value as `f64` (exact for every type; borrowed for `double`).
    pub fn to_f64(&self) -> std::borrow::Cow<'_, [f64]> {
        use std::borrow::Cow;
        match self {
            Values::F64(v) => Cow::Borrowed(v),
            Values::I8(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::U8(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::I16(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::U16(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::I32(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::U32(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
            Values::F32(v) => Cow::Owned(v.iter().map(|&x| f64::from(x)).collect()),
        }
    }

    /// Appends `x`, converted as [`from_f64`](Self::from_f64) does.
    fn push_f64(&mut self, x: f64) {
        // `as` saturates float-to-integer conversions; `round` picks the nearest integer.
        match self {
            Values::F32(v) => v.push(x as f32),
            Values::F64(v) => v.push(x),
            Values::I8(v) => v.push(x.round() as i8),
            Values::U8(v) => v.push(x.round() as u8),
            Values::I16(v) => v.push(x.round() as i16),
            Values::U16(v) => v.push(x.round() as u16),
            Values::I32(v) => v.push(x.round() as i32),
            Values::U32(v) => v.push(x.round() as u32),
        }
    }

    /// Appends one value read as text: floats parsed in their own type (no double
    /// rounding), integers only when whole and in range.
    fn push_text(&mut self, text: &str) -> std::result::Result<(), &'static str> {
        fn integer<I: TryFrom<i64>>(text: &str) -> std::result::Result<I, &'static str> {
            let whole = match text.parse::<i64>() {
                Ok(v) => v,
                Err(_) => {
                    let x: f64 = text.parse().map_err(|_| "value is not a number")?;
                    if x.fract() != 0.0 || x.abs() > 1e18 {
                        return Err("value out of range for its declared type");
                    }
                    x as i64
                }
            };
            I::try_from(whole).map_err(|_| "value out of range for its declared type")
        }
        match self {
            Values::F32(v) => v.push(text.parse().map_err(|_| "value is not a number")?),
            Values::F64(v) => v.push(text.parse().map_err(|_| "value is not a number")?),
            Values::I8(v) => v.push(integer(text)?),
            Values::U8(v) => v.push(integer(text)?),
            Values::I16(v) => v.push(integer(text)?),
            Values::U16(v) => v.push(integer(text)?),
            Values::I32(v) => v.push(integer(text)?),
            Values::U32(v) => v.push(integer(text)?),
        }
        Ok(())
    }

    /// Appends one value from the first bytes of `b` (at least its size).
    fn push_binary(&mut self, b: &[u8], little: bool) {
        each!(self, v => v.push(Binary::read(b, little)))
    }

    /// Appends a value from each `stride`-byte record of `records`, `offset` bytes in.
    fn extend_binary(&mut self, records: &[u8], stride: usize, offset: usize, little: bool) {
        fn extend<T: Binary>(v: &mut Vec<T>, records: &[u8], stride: usize, offset: usize, little: bool) {
            v.extend(records.chunks_exact(stride).map(|r| T::read(&r[offset..], little)));
        }
        each!(self, v => extend(v, records, stride, offset, little))
    }

    /// Writes value `i` in `format` (text: the shortest form that reads back exactly).
    pub(super) fn write(&self, i: usize, format: PlyFormat, out: &mut Vec<u8>) {
        use std::io::Write as _;
        let little = format == PlyFormat::BinaryLittleEndian;
        // Writing into a `Vec` cannot fail.
        each!(self, v => match format {
            PlyFormat::Ascii => {
                let _ = write!(out, "{:?}", v[i]);
            }
            _ => out.extend_from_slice(&if little { v[i].to_le_bytes() } else { v[i].to_be_bytes() }),
        })
    }
}

/// The scalar types' binary forms.
trait Binary: Sized {
    /// The value in the first bytes of `b` (at least its size).
    fn read(b: &[u8], little: bool) -> Self;
}

macro_rules! binary {
    ($($t:ty),*) => {$(
        impl Binary for $t {
            fn read(b: &[u8], little: bool) -> Self {
                const SIZE: usize = std::mem::size_of::<$t>();
                let mut a = [0u8; SIZE];
                a.copy_from_slice(&b[..SIZE]);
                if little { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }
            }
        }
    )*};
}
binary!(i8, u8, i16, u16, i32, u32, f32, f64);

/// What a property holds for each record: one value, or a list of values.
#[derive(Debug, Clone, PartialEq)]
pub enum PropertyData {
    /// One value per record.
    Scalar(Values),
    /// A list per record: record `r`'s items are `items[starts[r]..starts[r + 1]]`.
    List {
        /// The type of the lists' lengths.
        count: ScalarType,
        /// Where each record's list starts in `items`, and where the last one ends.
        starts: Vec<usize>,
        /// Every list's items, one after the other.
        items: Values,
    },
}

/// Keeps item `i` of `items` where `keep[i]` (items past `keep`'s end are kept).
pub(super) fn retain_where<T>(items: &mut Vec<T>, keep: &[bool]) {
    let mut flags = keep.iter();
    items.retain(|_| *flags.next().unwrap_or(&true));
}

impl PropertyData {
    /// Keeps record `r` where `keep[r]` (`keep` one entry per record).
    fn retain_records(&mut self, keep: &[bool]) {
        match self {
            PropertyData::Scalar(values) => values.retain_where(keep),
            PropertyData::List { starts, items, .. } => {
                let mut kept_items = vec![false; items.len()];
                let mut kept_starts = vec![0];
                for (r, _) in keep.iter().enumerate().filter(|(_, &k)| k) {
                    kept_items[starts[r]..starts[r + 1]].iter_mut().for_each(|k| *k = true);
                    kept_starts.push(kept_starts[kept_starts.len() - 1] + starts[r + 1] - starts[r]);
                }
                items.retain_where(&kept_items);
                *starts = kept_starts;
            }
        }
    }
}

/// A named property of an element.
#[derive(Debug, Clone, PartialEq)]
pub struct Property {
    name: String,
    data: PropertyData,
}

impl Property {
    /// The property's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its values.
    pub fn data(&self) -> &PropertyData {
        &self.data
    }

    /// Its values if it has one per record.
    pub fn scalars(&self) -> Option<&Values> {
        match &self.data {
            PropertyData::Scalar(v) => Some(v),
            PropertyData::List { .. } => None,
        }
    }
}

/// A PLY element (`vertex`, `face`, …): its records, property by property.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

impl Element {
    /// The `face` element's corner lists: its `vertex_indices` (or `vertex_index`) list
    /// property, by position.
    pub(super) fn corner_lists(&self) -> Option<usize> {
        let named = |name| self.properties.iter().position(|p| p.name == name);
        let at = named("vertex_indices").or_else(|| named("vertex_index"))?;
        matches!(self.properties[at].data, PropertyData::List { .. }).then_some(at)
    }

    /// Keeps record `r` where `keep[r]`.
    fn retain_records(&mut self, keep: &[bool]) {
        for property in &mut self.properties {
            property.data.retain_records(keep);
        }
        self.count = keep.iter().filter(|&&k| k).count();
    }

    /// The element's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The number of records.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether the element has no records.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The properties, in the file's order.
    pub fn properties(&self) -> &[Property] {
        &self.properties
    }

    /// The property called `name`.
    pub fn property(&self, name: &str) -> Option<&Property> {
        self.properties.iter().find(|p| p.name == name)
    }

    /// The properties in writing order: the file's, and for the `vertex` element those
    /// named in `vertex` replaced (or, when missing, added after the others).
    pub(super) fn columns_with<'a>(
        &'a self,
        vertex: &'a [(&str, PropertyData)],
    ) -> Vec<(&'a str, &'a PropertyData)> {
        let mut columns: Vec<(&str, &PropertyData)> =
            self.properties.iter().map(|p| (p.name.as_str(), &p.data)).collect();
        if self.name == "vertex" {
            for (name, data) in vertex {
                match columns.iter_mut().find(|(n, _)| n == name) {
                    Some(column) => column.1 = data,
                    None => columns.push((name, data)),
                }
            }
        }
        columns
    }
}

/// A whole PLY file: format, header comments and elements.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyDocument {
    /// The body's format; writing uses it.
    pub format: PlyFormat,
    /// The header's `comment` and `obj_info` lines, whole and in order (written after the
    /// `format` line).
    pub comments: Vec<String>,
    elements: Vec<Element>,
}

impl PlyDocument {
    /// The elements, in the file's order.
    pub fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// The element called `name`.
    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }

    /// Keeps the vertices where `keep` (one entry per vertex), drops the faces that use a
    /// dropped one and renumbers the others' corners (the `vertex_indices` or
    /// `vertex_index` lists of the `face` element).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when a vertex is dropped from a file with an element
    /// other than `vertex` and `face` (it could refer to vertices this cannot renumber),
    /// or `keep` is not one entry per vertex; nothing is changed then.
    pub(super) fn retain_vertices(&mut self, keep: &[bool]) -> Result<()> {
        let vertices = self.element("vertex").map_or(0, Element::len);
        if keep.len() != vertices {
            return Err(Error::invalid("keep", keep.len(), "must be one entry per vertex"));
        }
        if keep.iter().all(|&k| k) {
            return Ok(());
        }
        self.check_droppable()?;
        let mut renumbered = vec![None; keep.len()];
        for (new, old) in (0..keep.len()).filter(|&i| keep[i]).enumerate() {
            renumbered[old] = Some(new as f64);
        }
        // Only `vertex` and `face` elements are left (`check_droppable`).
        for element in &mut self.elements {
            if element.name == "vertex" {
                element.retain_records(keep);
                continue;
            }
            let Some(corners) = element.corner_lists() else { continue };
            let PropertyData::List { starts, items, .. } = &element.properties[corners].data else {
                continue;
            };
            // Indices were checked to be vertex indices when the file was read.
            let corner = |i: usize| renumbered.get(items.get(i).unwrap_or(0.0) as usize).copied().flatten();
            let faces: Vec<bool> =
                starts.windows(2).map(|f| (f[0]..f[1]).all(|i| corner(i).is_some())).collect();
            element.retain_records(&faces);
            if let PropertyData::List { items, .. } = &mut element.properties[corners].data {
                let old = items.to_f64().into_owned();
                *items = Values::from_f64(
                    items.kind(),
                    old.iter().map(|&v| renumbered[v as usize].unwrap_or(0.0)),
                );
            }
        }
        Ok(())
    }

    /// Whether vertices can be dropped: not with an element besides `vertex` and `face`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming that element.
    pub(super) fn check_droppable(&self) -> Result<()> {
        match self.elements.iter().find(|e| e.name != "vertex" && e.name != "face") {
            Some(other) => Err(Error::invalid(
                "element",
                &other.name,
                "may refer to vertices, which dropping points cannot renumber",
            )),
            None => Ok(()),
        }
    }

    /// Adds scalar properties (one value per vertex) after the vertex element's others.
    pub(super) fn add_vertex_columns(&mut self, columns: impl Iterator<Item = (String, Values)>) {
        if let Some(vertex) = self.elements.iter_mut().find(|e| e.name == "vertex") {
            for (name, values) in columns {
                vertex.properties.push(Property { name, data: PropertyData::Scalar(values) });
            }
        }
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.bytes_with(&[])
    }

    /// The file's bytes with the `vertex` element's scalar properties named in `vertex`
    /// replaced (or, when missing, added after the others). Each replacement must hold one
    /// value per vertex.
    pub(super) fn bytes_with(&self, vertex: &[(&str, PropertyData)]) -> Vec<u8> {
        let mut out = format!("ply\nformat {} 1.0\n", self.format.name()).into_bytes();
        for c in &self.comments {
            out.extend_from_slice(c.as_bytes());
            out.push(b'\n');
        }
        let columns: Vec<_> = self.elements.iter().map(|e| e.columns_with(vertex)).collect();
        for (e, columns) in self.elements.iter().zip(&columns) {
            out.extend_from_slice(format!("element {} {}\n", e.name, e.count).as_bytes());
            for (name, data) in columns {
                let line = match data {
                    PropertyData::Scalar(v) => format!("property {} {name}\n", v.kind().name()),
                    PropertyData::List { count, items, .. } => {
                        format!("property list {} {} {name}\n", count.name(), items.kind().name())
                    }
                };
                out.extend_from_slice(line.as_bytes());
            }
        }
        out.extend_from_slice(b"end_header\n");
        let ascii = self.format == PlyFormat::Ascii;
        for (e, columns) in self.elements.iter().zip(&columns) {
            for r in 0..e.count {
                for (k, (_, data)) in columns.iter().enumerate() {
                    if ascii && k > 0 {
                        out.push(b' ');
                    }
                    match data {
                        PropertyData::Scalar(v) => v.write(r, self.format, &mut out),
                        PropertyData::List { count, starts, items } => {
                            let (a, b) = (starts[r], starts[r + 1]);
                            count.write(b - a, self.format, &mut out);
                            for i in a..b {
                                if ascii {
                                    out.push(b' ');
                                }
                                items.write(i, self.format, &mut out);
                            }
                        }
                    }
                }
                if ascii {
                    out.push(b'\n');
                }
            }
        }
        out
    }
}

/// A PLY document of `points` alone (`double` x, y, z).
pub(super) fn points_document(points: &[nalgebra::Point3<f64>], format: PlyFormat) -> PlyDocument {
    let properties = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(a, name)| Property {
            name: name.to_string(),
            data: PropertyData::Scalar(Values::F64(points.iter().map(|p| p[a]).collect())),
        })
        .collect();
    let vertex = Element { name: "vertex".into(), count: points.len(), properties };
    PlyDocument { format, comments: vec!["comment cloud-dictionary".into()], elements: vec![vertex] }
}

/// Parses a whole PLY file (with finite vertex coordinates).
///
/// # Errors
/// [`Error::Malformed`] for a bad header or ASCII body (with the line);
/// [`Error::MalformedBinary`] for a truncated binary body (with the byte offset).
pub fn parse_document(bytes: &[u8]) -> Result<PlyDocument> {
    let (mut document, body_start, header_lines) = parse_header(bytes)?;
    let mut body = Body { bytes, pos: body_start, line: header_lines + 1, format: document.format };
    for element in &mut document.elements {
        read_element(&mut body, element)?;
    }
    body.finish()?;
    Ok(document)
}

/// Reads the header lines up to `end_header`: the document without records, where the
/// body starts and the header's line count.
fn parse_header(bytes: &[u8]) -> Result<(PlyDocument, usize, usize)> {
    parse_header_of(bytes, bytes.len())
}

/// [`parse_header`] of the first bytes of a file of `file_len` bytes (the header's at
/// least).
pub(super) fn parse_header_of(bytes: &[u8], file_len: usize) -> Result<(PlyDocument, usize, usize)> {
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
    let mut comments = Vec::new();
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
            ["comment", ..] | ["obj_info", ..] => comments.push(line.trim().to_string()),
            [] => {}
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| bad(n, "element count is not a number"))?,
                properties: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let element = elements.last_mut().ok_or(bad(n, "property before any element"))?;
                let (Some(count), Some(item)) = (ScalarType::parse(count), ScalarType::parse(item)) else {
                    return Err(bad(n, "unsupported list property type"));
                };
                let data = PropertyData::List { count, starts: vec![0], items: Values::new(item) };
                element.properties.push(Property { name: name.to_string(), data });
            }
            ["property", kind, name] => {
                let element = elements.last_mut().ok_or(bad(n, "property before any element"))?;
                let kind = ScalarType::parse(kind).ok_or(bad(n, "unsupported property type"))?;
                element
                    .properties
                    .push(Property { name: name.to_string(), data: PropertyData::Scalar(Values::new(kind)) });
            }
            ["end_header"] => break,
            _ => return Err(bad(n, "unrecognised header line")),
        }
    }
    let format = format.ok_or(bad(line_no, "missing `format` line"))?;
    // Every record takes at least one byte, so no element can hold more records than the
    // body has bytes; an element without properties would have records of no bytes at all.
    let body = file_len.saturating_sub(pos);
    for element in &elements {
        if element.count > 0 && element.properties.is_empty() {
            return Err(bad(line_no, "element with records but no properties"));
        }
        if element.count > body {
            return Err(bad(line_no, "element count exceeds the file size"));
        }
        let mut names: Vec<&str> = element.properties.iter().map(|p| p.name.as_str()).collect();
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1]) {
            return Err(bad(line_no, "two properties of an element have the same name"));
        }
    }
    let mut names: Vec<&str> = elements.iter().map(|e| e.name.as_str()).collect();
    names.sort_unstable();
    if names.windows(2).any(|w| w[0] == w[1]) {
        return Err(bad(line_no, "two elements have the same name"));
    }
    Ok((PlyDocument { format, comments, elements }, pos, line_no))
}

/// Reads every record of `element` into its properties; vertices' `x`, `y`, `z` must be
/// finite.
fn read_element(body: &mut Body<'_>, element: &mut Element) -> Result<()> {
    let axes: Vec<usize> = match element.name.as_str() {
        "vertex" => ["x", "y", "z"]
            .iter()
            .filter_map(|a| element.properties.iter().position(|p| p.name == *a && p.scalars().is_some()))
            .collect(),
        _ => Vec::new(),
    };
    if body.format != PlyFormat::Ascii {
        if let Some(record) = fixed_record_size(element) {
            return read_fixed_records(body, element, record, &axes);
        }
    }
    // Reserved up front only as far as the body could hold: each record takes at least a
    // byte per property.
    let reserve = element.count.min((body.bytes.len() - body.pos) / element.properties.len().max(1));
    for property in &mut element.properties {
        match &mut property.data {
            PropertyData::Scalar(v) => each!(v, v => v.reserve(reserve)),
            PropertyData::List { starts, .. } => starts.reserve(reserve),
        }
    }
    // One list length at a time, read into a reused value of its type.
    let mut lengths: Vec<Values> = element
        .properties
        .iter()
        .map(|p| match &p.data {
            PropertyData::List { count, .. } => Values::new(*count),
            PropertyData::Scalar(_) => Values::F64(Vec::new()),
        })
        .collect();
    for _ in 0..element.count {
        body.start_record()?;
        for (property, length) in element.properties.iter_mut().zip(&mut lengths) {
            match &mut property.data {
                PropertyData::Scalar(values) => body.value(values)?,
                PropertyData::List { starts, items, .. } => {
                    each!(length, v => v.clear());
                    body.value(length)?;
                    let len = length.get(0).unwrap_or(0.0);
                    // Each item takes at least one byte (binary: its size).
                    let item_bytes = if body.format == PlyFormat::Ascii { 1 } else { items.kind().size() };
                    if len < 0.0 || len * item_bytes as f64 > (body.bytes.len() - body.pos) as f64 {
                        return Err(body.error("list length exceeds the file size"));
                    }
                    for _ in 0..len as usize {
                        body.value(items)?;
                    }
                    starts.push(items.len());
                }
            }
        }
        let last = |k: usize| element.properties[k].scalars().and_then(|v| v.get(v.len().wrapping_sub(1)));
        if axes.iter().any(|&k| !last(k).is_some_and(f64::is_finite)) {
            return Err(body.error("non-finite vertex coordinate"));
        }
        body.end_record()?;
    }
    Ok(())
}

/// The bytes of each record when the element has no lists.
fn fixed_record_size(element: &Element) -> Option<usize> {
    element.properties.iter().map(|p| p.scalars().map(|v| v.kind().size())).sum()
}

/// A binary element without lists, read column by column: `record` bytes per record.
fn read_fixed_records(
    body: &mut Body<'_>,
    element: &mut Element,
    record: usize,
    axes: &[usize],
) -> Result<()> {
    let start = body.pos;
    let available = (body.bytes.len() - start) / record.max(1);
    if element.count > available {
        body.pos = start + available * record;
        return Err(body.error("file ends inside a record (truncated)"));
    }
    let little = body.format == PlyFormat::BinaryLittleEndian;
    let records = &body.bytes[start..start + element.count * record];
    let mut offset = 0;
    for property in &mut element.properties {
        if let PropertyData::Scalar(values) = &mut property.data {
            values.extend_binary(records, record, offset, little);
            offset += values.kind().size();
        }
    }
    for &k in axes {
        if let Some(values) = element.properties[k].scalars() {
            if let Some(r) = (0..element.count).find(|&r| !values.get(r).is_some_and(f64::is_finite)) {
                body.pos = start + r * record;
                return Err(body.error("non-finite vertex coordinate"));
            }
        }
    }
    body.pos = start + element.count * record;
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

    /// Reads one value onto `values`.
    fn value(&mut self, values: &mut Values) -> Result<()> {
        match self.format {
            PlyFormat::Ascii => {
                while self.pos < self.bytes.len() && matches!(self.bytes[self.pos], b' ' | b'\t') {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err(self.error("record has fewer values than the header declares"));
                }
                let text = std::str::from_utf8(&self.bytes[start..self.pos])
                    .map_err(|_| self.error("value is not a number"))?;
                values.push_text(text).map_err(|reason| self.error(reason))
            }
            PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian => {
                let size = values.kind().size();
                if self.pos + size > self.bytes.len() {
                    return Err(self.error("file ends inside a record (truncated)"));
                }
                values.push_binary(&self.bytes[self.pos..], self.format == PlyFormat::BinaryLittleEndian);
                self.pos += size;
                Ok(())
            }
        }
    }
}
