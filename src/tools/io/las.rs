//! LAS and LAZ files (feature `las`, through the `las` crate and its LAZ codec): every
//! point record kept with all its fields, and the header (scale, offset, VLRs and
//! extended VLRs with the coordinate reference system) kept to write the file back.

use super::ply::Values;
use crate::error::{Error, Result};
use nalgebra::Point3;
use std::cell::RefCell;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::mem::ManuallyDrop;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// A LAS file's header and point records.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LasData {
    pub(super) header: las::Header,
    pub(super) records: Vec<las::Point>,
}

fn failed(reason: &'static str) -> impl Fn(las::Error) -> Error {
    move |_| Error::malformed_binary(0, reason)
}

/// Most compressed points per byte of a LAZ file accepted: a bound on what a hostile
/// header can make the reader hold (about 100 bytes per point). Survey files hold about a
/// point per 10 bytes; a flat grid of identical records compresses to about 70 per byte.
const MOST_POINTS_PER_LAZ_BYTE: u64 = 1024;

/// A LAS file's bytes at any offset: in memory, or read from the file on demand.
trait LasBytes {
    fn len(&self) -> u64;

    /// The `n` bytes at `at`; `None` beyond the end (or if the file cannot be read there).
    fn get(&self, at: u64, n: usize) -> Option<Vec<u8>>;

    /// The little-endian field of `n ≤ 8` bytes at `at`.
    fn le(&self, at: u64, n: usize) -> Option<u64> {
        Some(self.get(at, n)?.iter().rev().fold(0u64, |v, &x| (v << 8) | u64::from(x)))
    }
}

impl LasBytes for [u8] {
    fn len(&self) -> u64 {
        <[u8]>::len(self) as u64
    }

    fn get(&self, at: u64, n: usize) -> Option<Vec<u8>> {
        let at = usize::try_from(at).ok()?;
        Some(<[u8]>::get(self, at..at.checked_add(n)?)?.to_vec())
    }
}

/// A file read where its fields are, with the buffer's position, so that reads a little
/// ahead keep the buffer.
struct FileBytes {
    file: RefCell<(BufReader<File>, u64)>,
    len: u64,
}

impl FileBytes {
    fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io("read", path, e))?;
        let len = file.metadata().map_err(|e| Error::io("read", path, e))?.len();
        Ok(Self { file: RefCell::new((BufReader::with_capacity(STREAM_BUFFER, file), 0)), len })
    }

    /// The file, at its start.
    fn rewound(self, path: &Path) -> Result<BufReader<File>> {
        let (mut file, _) = self.file.into_inner();
        file.seek(SeekFrom::Start(0)).map_err(|e| Error::io("read", path, e))?;
        Ok(file)
    }
}

impl LasBytes for FileBytes {
    fn len(&self) -> u64 {
        self.len
    }

    fn get(&self, at: u64, n: usize) -> Option<Vec<u8>> {
        if at.checked_add(n as u64)? > self.len {
            return None;
        }
        let (file, position) = &mut *self.file.borrow_mut();
        // A relative seek keeps the buffer when it lands in it.
        let step = i64::try_from(at).ok()?.checked_sub(i64::try_from(*position).ok()?)?;
        let mut out = vec![0u8; n];
        let read = file.seek_relative(step).and_then(|()| file.read_exact(&mut out));
        *position = match read {
            Ok(()) => at + n as u64,
            Err(_) => file.stream_position().ok()?,
        };
        read.ok().map(|()| out)
    }
}

/// Checks the sizes a LAS header declares against the file before the `las` crate reads
/// it (its readers reserve what the header says): the header, VLRs, extended VLRs, point
/// records and, for LAZ, the chunk table must fit the file. The bytes the `las` crate's
/// header will hold: the header and VLRs with their padding, the padding after the
/// points and the first extended VLR (the ones it reads).
fn check_sizes(bytes: &(impl LasBytes + ?Sized)) -> Result<u64> {
    let bad = |offset: usize, reason| Err(Error::malformed_binary(offset, reason));
    // A little-endian field of `n` bytes at `at` (any offset: beyond the file, `None`).
    let le = |at: u64, n: usize| bytes.le(at, n);
    let len = bytes.len();
    if len < 227 || bytes.get(0, 4).as_deref() != Some(&b"LASF"[..]) {
        return bad(0, "not a LAS file (too short, or no `LASF` signature)");
    }
    let header_size = le(94, 2).unwrap_or(0);
    let data_start = le(96, 4).unwrap_or(0);
    if header_size < 227 || header_size > data_start || data_start > len {
        return bad(94, "header or point data offset outside the file");
    }
    // VLRs: a 54-byte header (user id at 2, record id at 18, length at 20), then data.
    let mut at = header_size;
    for _ in 0..le(100, 4).unwrap_or(0) {
        let Some(length) = le(at + 20, 2) else { return bad(at as usize, "VLR outside the file") };
        let data = at + 54;
        if data + length > data_start {
            return bad(at as usize, "VLRs overlap the point data");
        }
        // The LAZ codec's record: at least one item, 34 bytes then 6 per item.
        if bytes.get(at + 2, 14).as_deref() == Some(&b"laszip encoded"[..]) {
            let items = le(data + 32, 2).unwrap_or(0);
            if items == 0 || length != 34 + 6 * items {
                return bad(data as usize, "LAZ codec record without items, or of the wrong size");
            }
        }
        at = data + length;
    }
    let compressed = le(104, 1).unwrap_or(0) & 0xc0 != 0;
    let record = le(105, 2).unwrap_or(0);
    let mut count = le(107, 4).unwrap_or(0);
    let mut held = data_start;
    // LAS 1.4 fields, which the `las` crate reads whatever the header size says.
    let extended = le(25, 1).unwrap_or(0) >= 4;
    if extended && header_size < 375 {
        return bad(94, "LAS 1.4 header shorter than 375 bytes");
    }
    let mut first_evlr = None;
    if extended {
        count = count.max(le(247, 8).unwrap_or(0));
        let (mut evlr, n) = (le(235, 8).unwrap_or(0), le(243, 4).unwrap_or(0));
        for k in 0..n {
            let Some(length) = le(evlr.saturating_add(20), 8) else {
                return bad(235, "extended VLR outside the file");
            };
            if k == 0 {
                first_evlr = Some(evlr);
                held = held.saturating_add(60).saturating_add(length);
            }
            evlr = evlr.saturating_add(60).saturating_add(length);
            if evlr > len {
                return bad(235, "extended VLR outside the file");
            }
        }
    }
    let data = len - data_start;
    if !compressed && count.saturating_mul(record) > data {
        return bad(107, "point count exceeds the file size");
    }
    if !compressed {
        // The bytes between the point records and the first extended VLR.
        let end_of_points = data_start + count * record;
        held = held.saturating_add(first_evlr.map_or(0, |e| e.saturating_sub(end_of_points)));
    }
    if compressed {
        if count > data.saturating_mul(MOST_POINTS_PER_LAZ_BYTE) {
            return bad(107, "point count exceeds what the compressed file can hold");
        }
        // The chunk table: its offset first in the point data (or, where that offset was
        // not written, in the file's last 8 bytes), then version and count. Each chunk
        // but an empty one (a file of no points) starts with one record stored whole.
        let offset = |at: u64| le(at, 8).map_or(-1, |t| t as i64);
        let mut table = offset(data_start);
        if table <= data_start as i64 {
            table = offset(len.saturating_sub(8));
        }
        if table > data_start as i64 {
            let table = table as u64;
            let chunks = le(table.saturating_add(4), 4).unwrap_or(0);
            if chunks > count.saturating_add(1)
                || (chunks.saturating_sub(1)).saturating_mul(record.max(1)) > data
            {
                return bad(table.min(len) as usize, "more LAZ chunks than the points or the file can hold");
            }
        }
    }
    Ok(held)
}

/// Reads a LAS or LAZ file: its positions (scaled and offset) and its records.
pub(super) fn parse(bytes: Vec<u8>) -> Result<(Vec<Point3<f64>>, LasData)> {
    check_sizes(bytes.as_slice())?;
    let mut reader =
        las::Reader::new(std::io::Cursor::new(bytes)).map_err(failed("not a readable LAS/LAZ header"))?;
    let header = reader.header().clone();
    let declared = header.number_of_points();
    let mut records = Vec::new();
    for point in reader.points() {
        records.push(point.map_err(failed("unreadable point record (truncated or corrupt)"))?);
    }
    if records.len() as u64 != declared {
        return Err(Error::malformed_binary(0, "fewer point records than the header declares"));
    }
    // What cannot be written back is refused now, not after a long run.
    if !writable(&header, &records) {
        return Err(Error::malformed_binary(0, UNWRITABLE_INPUT));
    }
    let points: Vec<Point3<f64>> = records.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect();
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::malformed_binary(0, "non-finite point position"));
    }
    Ok((points, LasData { header, records }))
}

/// The file's bytes with `points` as the positions (quantised by the header's scale and
/// offset), compressed (LAZ) or not.
pub(super) fn bytes(data: &LasData, points: &[Point3<f64>], compressed: bool) -> Result<Vec<u8>> {
    write(
        rewritten(&data.header, compressed),
        data.records
            .iter()
            .zip(points)
            .map(|(r, p)| las::Point { x: p.x, y: p.y, z: p.z, ..r.clone() })
            .collect(),
    )
}

/// Whether `vlr` is the LAZ codec's own record.
/// The header a file read with `header` is written back with (LAZ if `compressed`).
fn rewritten(header: &las::Header, compressed: bool) -> las::Builder {
    let mut builder = las::Builder::from(header.clone());
    builder.point_format.is_compressed = compressed;
    // The codec's own record describes the compression read, not the one written: the
    // writer adds its own for LAZ.
    builder.vlrs.retain(|vlr| !is_laszip(vlr));
    builder
}

pub(super) fn is_laszip(vlr: &las::Vlr) -> bool {
    vlr.user_id == "laszip encoded"
}

/// The record fields a point attribute of this name fills ([`new_file`]), as
/// [`columns`] names them.
pub(super) const FIELDS: [&str; 18] = [
    "intensity",
    "return_number",
    "number_of_returns",
    "classification",
    "scan_direction",
    "edge_of_flight_line",
    "synthetic",
    "key_point",
    "withheld",
    "overlap",
    "scanner_channel",
    "scan_angle",
    "user_data",
    "point_source_id",
    "gps_time",
    "red",
    "green",
    "blue",
];

/// A LAS file of `points`, their record fields taken from the attributes `field` gives
/// by name ([`FIELDS`]; missing ones are zero): the smallest point format that holds
/// them (LAS 1.2's 0–3, else LAS 1.4's 6 or 7), the offset at the low corner and a scale
/// of a ten-millionth of the extent, rounded down to a power of ten.
pub(super) fn new_file<'a>(
    points: &[Point3<f64>],
    field: impl Fn(&str) -> Option<&'a Values>,
    compressed: bool,
) -> Result<Vec<u8>> {
    let colours = match (field("red"), field("green"), field("blue")) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    // LAS 1.2's formats 0–3 when they hold every value (no overlap flag or scanner
    // channel, classes below 32, at most 5 returns, whole scan angles), else LAS 1.4's 6/7.
    let all = |name: &str, holds: &dyn Fn(f64) -> bool| {
        field(name).is_none_or(|v| (0..v.len()).all(|i| v.get(i).is_some_and(holds)))
    };
    let legacy = all("overlap", &|v| v == 0.0)
        && all("scanner_channel", &|v| v == 0.0)
        && all("classification", &|v| v < 32.0)
        && all("return_number", &|v| v <= 5.0)
        && all("number_of_returns", &|v| v <= 5.0)
        && all("scan_angle", &|v| v.fract() == 0.0 && v.abs() <= 90.0);
    let gps = field("gps_time").is_some();
    let (version, format) = match (legacy, gps, colours.is_some()) {
        (true, false, false) => ((1, 2), 0),
        (true, true, false) => ((1, 2), 1),
        (true, false, true) => ((1, 2), 2),
        (true, true, true) => ((1, 2), 3),
        (false, _, false) => ((1, 4), 6),
        (false, _, true) => ((1, 4), 7),
    };
    let mut builder = las::Builder::from(version);
    builder.point_format = las::point::Format::new(format)
        .map_err(|_| Error::invalid("format", "las", "point format unavailable"))?;
    builder.point_format.is_compressed = compressed;
    builder.generating_software = "cloud-dictionary".into();
    for (a, transform) in [&mut builder.transforms.x, &mut builder.transforms.y, &mut builder.transforms.z]
        .into_iter()
        .enumerate()
    {
        let low = points.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
        let high = points.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
        let extent = (high - low).max(f64::MIN_POSITIVE);
        let scale = 10f64.powf((extent * 1e-7).log10().floor()).max(1e-12);
        *transform = las::Transform { scale, offset: if low.is_finite() { low } else { 0.0 } };
    }
    // Colour channels to 16 bits: 8-bit ones stretched by 257, floats taken as fractions
    // of full scale (the PLY convention for float colours).
    let channel = |values: &Values, i: usize| {
        let v = values.get(i).unwrap_or(0.0);
        let v = match values.kind() {
            super::ply::ScalarType::U8 => v * 257.0,
            super::ply::ScalarType::F32 | super::ply::ScalarType::F64 => v * 65535.0,
            _ => v,
        };
        v.clamp(0.0, 65535.0).round() as u16
    };
    let value = |name: &str, i: usize| field(name).and_then(|v| v.get(i)).unwrap_or(0.0);
    let byte = |name: &str, i: usize| value(name, i).clamp(0.0, 255.0).round() as u8;
    let flag = |name: &str, i: usize| value(name, i) != 0.0;
    let mut records = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let classification = las::point::Classification::new(byte("classification", i))
            .map_err(|_| Error::invalid("classification", byte("classification", i), "is not a LAS class"))?;
        records.push(las::Point {
            x: p.x,
            y: p.y,
            z: p.z,
            intensity: value("intensity", i).clamp(0.0, 65535.0).round() as u16,
            return_number: byte("return_number", i),
            number_of_returns: byte("number_of_returns", i),
            scan_direction: if flag("scan_direction", i) {
                las::point::ScanDirection::LeftToRight
            } else {
                las::point::ScanDirection::RightToLeft
            },
            is_edge_of_flight_line: flag("edge_of_flight_line", i),
            classification,
            is_synthetic: flag("synthetic", i),
            is_key_point: flag("key_point", i),
            is_withheld: flag("withheld", i),
            is_overlap: flag("overlap", i),
            scanner_channel: byte("scanner_channel", i),
            scan_angle: value("scan_angle", i) as f32,
            user_data: byte("user_data", i),
            point_source_id: value("point_source_id", i).clamp(0.0, 65535.0).round() as u16,
            gps_time: builder.point_format.has_gps_time.then(|| value("gps_time", i)),
            color: colours.map(|[r, g, b]| las::Color::new(channel(r, i), channel(g, i), channel(b, i))),
            ..Default::default()
        });
    }
    write(builder, records)
}

fn write(builder: las::Builder, records: Vec<las::Point>) -> Result<Vec<u8>> {
    let unwritable = |_| Error::invalid("format", "las", "the header cannot be written");
    let header = builder.into_header().map_err(unwritable)?;
    // A writer that meets an error panics when it is dropped, so what it will check is
    // checked first: each record, then the header it finishes with (counts by return,
    // bounds).
    if !writable(&header, &records) {
        return Err(Error::invalid("points", "las", RECORD_MISFIT));
    }
    let mut writer = las::Writer::new(std::io::Cursor::new(Vec::new()), header).map_err(unwritable)?;
    for record in records {
        writer.write_point(record).map_err(|_| Error::invalid("points", "las", RECORD_MISFIT))?;
    }
    writer.into_inner().map(std::io::Cursor::into_inner).map_err(unwritable)
}

/// Whether a writer given `header` can write `records` and finish the file: each record
/// in the point format, and the final header (counts by return, bounds).
fn writable(header: &las::Header, records: &[las::Point]) -> bool {
    let mut check = RecordCheck::new(header);
    records.iter().all(|record| check.record(record)) && check.finish()
}

/// Why a file's records are refused although they could be read.
const UNWRITABLE_INPUT: &str =
    "records the file's LAS version or scale cannot hold (written back, they would not fit)";

/// Why a record cannot be written.
const RECORD_MISFIT: &str = "a record does not fit the file: a position beyond the 32-bit range of its scale and offset, or a field its version cannot hold";

/// The records' fields as named columns (for PLY or XYZ): the standard fields, and GPS
/// time, colour and near infrared when the point format has them; `None` when the
/// records hold what columns cannot (waveforms, extra bytes).
pub(super) fn columns(data: &LasData) -> Option<Vec<(String, Values)>> {
    let records = &data.records;
    let format = data.header.point_format();
    if format.has_waveform || format.extra_bytes > 0 {
        return None;
    }
    let u8s = |f: fn(&las::Point) -> u8| Values::U8(records.iter().map(f).collect());
    let u16s = |f: fn(&las::Point) -> u16| Values::U16(records.iter().map(f).collect());
    let mut out = vec![
        ("intensity".to_string(), u16s(|p| p.intensity)),
        ("return_number".into(), u8s(|p| p.return_number)),
        ("number_of_returns".into(), u8s(|p| p.number_of_returns)),
        ("classification".into(), u8s(|p| u8::from(p.classification))),
        (
            "scan_direction".into(),
            u8s(|p| u8::from(p.scan_direction == las::point::ScanDirection::LeftToRight)),
        ),
        ("edge_of_flight_line".into(), u8s(|p| u8::from(p.is_edge_of_flight_line))),
        ("synthetic".into(), u8s(|p| u8::from(p.is_synthetic))),
        ("key_point".into(), u8s(|p| u8::from(p.is_key_point))),
        ("withheld".into(), u8s(|p| u8::from(p.is_withheld))),
        ("overlap".into(), u8s(|p| u8::from(p.is_overlap))),
        ("scanner_channel".into(), u8s(|p| p.scanner_channel)),
        ("scan_angle".into(), Values::F32(records.iter().map(|p| p.scan_angle).collect())),
        ("user_data".into(), u8s(|p| p.user_data)),
        ("point_source_id".into(), u16s(|p| p.point_source_id)),
    ];
    if format.has_gps_time {
        out.push((
            "gps_time".into(),
            Values::F64(records.iter().map(|p| p.gps_time.unwrap_or(0.0)).collect()),
        ));
    }
    if format.has_color {
        let channel = |f: fn(&las::Color) -> u16| {
            Values::U16(records.iter().map(|p| p.color.as_ref().map_or(0, f)).collect())
        };
        out.push(("red".into(), channel(|c| c.red)));
        out.push(("green".into(), channel(|c| c.green)));
        out.push(("blue".into(), channel(|c| c.blue)));
    }
    if format.has_nir {
        out.push(("nir".into(), u16s(|p| p.nir.unwrap_or(0))));
    }
    Some(out)
}

/// A LAS or LAZ file read and rewritten record by record, never whole (out-of-core runs):
/// every record keeps all its fields and only its position changes; the header, VLRs and
/// extended VLRs are kept, its bounds follow the new positions.
pub(super) struct LasStream {
    header: las::Header,
    /// Whether a pass has checked that every record can be written back (the later
    /// passes need not check again).
    records_checked: AtomicBool,
}

/// Bytes read or written at a time.
const STREAM_BUFFER: usize = 1 << 20;

/// The most bytes of a streamed file's header the `las` crate may hold (the header and
/// VLRs with their padding, the padding after the points, the first extended VLR): the
/// header is copied a few times while a file is read and written.
const MOST_STREAMED_HEADER_BYTES: u64 = 16 << 20;

/// An error of the `las` crate reading `path`: the I/O error it carries, or `reason`.
fn read_failure<'a>(path: &'a Path, reason: &'static str) -> impl Fn(las::Error) -> Error + 'a {
    move |e| match e {
        las::Error::Io(e) => Error::io("read", path, e),
        _ => Error::malformed_binary(0, reason).in_file(path),
    }
}

impl LasStream {
    /// Opens `path`, its declared sizes checked against the file as [`parse`] checks them.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::MalformedBinary`] (naming the file) for sizes that do not
    /// fit the file or a header the `las` crate cannot read.
    pub(super) fn open(path: &Path) -> Result<Self> {
        Ok(Self { header: Self::reader(path)?.header().clone(), records_checked: AtomicBool::new(false) })
    }

    /// A reader of `path`, on the handle whose sizes were checked; a header that would
    /// hold more than [`MOST_STREAMED_HEADER_BYTES`] is refused.
    fn reader(path: &Path) -> Result<las::Reader> {
        let bytes = FileBytes::open(path)?;
        let held = check_sizes(&bytes).map_err(|e| e.in_file(path))?;
        if held > MOST_STREAMED_HEADER_BYTES {
            return Err(Error::invalid(
                "LAS file",
                path.display(),
                "its header, VLRs and extended VLR hold more than 16 MiB, which out-of-core runs keep in memory; run it in memory",
            ));
        }
        las::Reader::new(bytes.rewound(path)?).map_err(read_failure(path, "not a readable LAS/LAZ header"))
    }

    /// Visits every record's position in the file's order; the number of records. Each
    /// record is checked as [`parse`] checks them: a finite position, and (until a pass
    /// has passed) a record, and in the end a header, that could be written back.
    ///
    /// # Errors
    /// [`Error::MalformedBinary`] naming the file; `visit`'s errors.
    pub(super) fn for_each(
        &self,
        path: &Path,
        visit: &mut dyn FnMut(Point3<f64>) -> Result<()>,
    ) -> Result<u64> {
        let mut reader = Self::reader(path)?;
        let mut check =
            (!self.records_checked.load(Ordering::Relaxed)).then(|| RecordCheck::new(&self.header));
        let mut count = 0u64;
        for record in reader.points() {
            let record =
                record.map_err(read_failure(path, "unreadable point record (truncated or corrupt)"))?;
            let position = Point3::new(record.x, record.y, record.z);
            if !position.iter().all(|v| v.is_finite()) {
                return Err(Error::malformed_binary(0, "non-finite point position").in_file(path));
            }
            if check.as_mut().is_some_and(|check| !check.record(&record)) {
                return Err(Error::malformed_binary(0, UNWRITABLE_INPUT).in_file(path));
            }
            count += 1;
            visit(position)?;
        }
        if count != self.header.number_of_points() {
            let error = Error::malformed_binary(0, "fewer point records than the header declares");
            return Err(error.in_file(path));
        }
        if check.is_some_and(|check| !check.finish()) {
            return Err(Error::malformed_binary(0, UNWRITABLE_INPUT).in_file(path));
        }
        self.records_checked.store(true, Ordering::Relaxed);
        Ok(count)
    }

    /// Writes `output` (LAZ if `compressed`): the file at `path` with the positions `next`
    /// gives for each input position, in the file's order.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::InvalidParameter`] for a new position the file's scale and
    /// offset cannot hold; `next`'s errors.
    pub(super) fn rewrite(
        &self,
        path: &Path,
        output: &Path,
        compressed: bool,
        next: &mut dyn FnMut(Point3<f64>) -> Result<Point3<f64>>,
    ) -> Result<()> {
        let mut reader = Self::reader(path)?;
        let unwritable = |_| Error::invalid("format", output.display(), "the header cannot be written");
        let header = rewritten(&self.header, compressed).into_header().map_err(unwritable)?;
        let mut check = RecordCheck::new(&header);
        let file = File::create(output).map_err(|e| Error::io("create", output, e))?;
        let write_error = |e: las::Error| match e {
            las::Error::Io(e) => Error::io("write", output, e),
            e => Error::io("write", output, std::io::Error::other(e.to_string())),
        };
        // A `las::Writer` that cannot finish panics when dropped. What it checks is
        // checked first (each record, then the final header); it is dropped only once
        // closed. On an error it is left undropped (its buffers leak) and its file is
        // taken from it and closed, so that the caller can remove it.
        let file = SharedFile(Arc::new(Mutex::new(Some(BufWriter::with_capacity(STREAM_BUFFER, file)))));
        let mut writer = ManuallyDrop::new(las::Writer::new(file.clone(), header).map_err(unwritable)?);
        let mut write = || -> Result<()> {
            for record in reader.points() {
                let record =
                    record.map_err(read_failure(path, "unreadable point record (truncated or corrupt)"))?;
                let p = next(Point3::new(record.x, record.y, record.z))?;
                let moved = las::Point { x: p.x, y: p.y, z: p.z, ..record };
                if !check.record(&moved) {
                    return Err(Error::invalid("points", output.display(), RECORD_MISFIT));
                }
                writer.write_point(moved).map_err(write_error)?;
            }
            if !check.finish() {
                return Err(Error::invalid("points", output.display(), RECORD_MISFIT));
            }
            writer.close().map_err(write_error)
        };
        match write() {
            Ok(()) => {
                drop(ManuallyDrop::into_inner(writer));
                file.close().map_err(|e| Error::io("write", output, e))
            }
            Err(e) => {
                let _ = file.close();
                Err(e)
            }
        }
    }
}

/// The output file behind a `las::Writer`, shared so that it can be taken back from the
/// writer and closed.
#[derive(Clone)]
struct SharedFile(Arc<Mutex<Option<BufWriter<File>>>>);

impl SharedFile {
    fn with<R>(&self, f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<R>) -> std::io::Result<R> {
        let mut file =
            self.0.lock().map_err(|_| std::io::Error::other("the output file's lock is poisoned"))?;
        f(file.as_mut().ok_or_else(|| std::io::Error::other("the output file is closed"))?)
    }

    /// Flushes and closes the file (a no-op once closed).
    fn close(&self) -> std::io::Result<()> {
        let taken = self.0.lock().map(|mut file| file.take()).unwrap_or_default();
        taken.map_or(Ok(()), |mut file| file.flush())
    }
}

impl Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.with(|file| file.write(buf))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.with(|file| file.flush())
    }
}

impl Seek for SharedFile {
    fn seek(&mut self, position: SeekFrom) -> std::io::Result<u64> {
        self.with(|file| file.seek(position))
    }
}

/// What a `las::Writer` given a header will check, record by record and at the end: that
/// each record fits the point format and its scale and offset, and that the header it
/// finishes with (counts by return, bounds) can be written.
struct RecordCheck {
    transforms: las::Vector<las::Transform>,
    format: las::point::Format,
    finished: las::Header,
    scratch: Vec<u8>,
}

impl RecordCheck {
    fn new(header: &las::Header) -> Self {
        let mut finished = header.clone();
        finished.clear();
        Self {
            transforms: *header.transforms(),
            format: *header.point_format(),
            finished,
            scratch: Vec::new(),
        }
    }

    fn record(&mut self, record: &las::Point) -> bool {
        self.scratch.clear();
        let fits = record
            .clone()
            .into_raw(&self.transforms)
            .and_then(|raw| raw.write_to(&mut self.scratch, &self.format))
            .is_ok();
        if fits {
            self.finished.add_point(record);
        }
        fits
    }

    fn finish(&self) -> bool {
        self.finished.clone().into_raw().is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::LasStream;
    use crate::io::{parse_las, parse_ply, FileFormat};
    use crate::support::rng::Rng;
    use nalgebra::Point3;

    /// Mutated LAS and LAZ files (bit flips, hostile bytes, cut and repeated ranges) read
    /// and rewritten record by record: an error or the points, never a panic; what is read
    /// is what the in-memory reader reads (and what it refuses is refused), and the rewrite
    /// reads back the same.
    #[test]
    fn mutated_files_stream_like_they_read_whole() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort intensity\nend_header\n500000.5 4000000.25 12 255 0 1 900\n500001 4000000 13.5 0 128 2 7\n500002.125 4000003 11 9 9 9 0\n500000 4000001 12.25 1 2 3 65535\n500001.5 4000002 12 4 5 6 1\n";
        let file = parse_ply(ply).unwrap();
        // LAS 1.4 (a class above 31 needs it), with an extended VLR appended.
        let extended = parse_ply(&ply_with_class(ply, 40)).unwrap().to_bytes(FileFormat::Las).unwrap();
        let dir = std::env::temp_dir().join(format!("cloud-dictionary-las-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rng = Rng::new(17);
        let (mut streamed, mut refused) = (0, 0);
        let seeds = [
            (FileFormat::Las, file.to_bytes(FileFormat::Las).unwrap()),
            (FileFormat::Laz, file.to_bytes(FileFormat::Laz).unwrap()),
            (FileFormat::Las, with_evlr(&extended, 100)),
        ];
        for (format, seed) in seeds {
            let extension = if format == FileFormat::Las { "las" } else { "laz" };
            let (input, output) = (dir.join(format!("in.{extension}")), dir.join(format!("out.{extension}")));
            for mutant in 0..400 {
                let mut data = seed.clone();
                for _ in 0..1 + rng.below(3) {
                    let at = rng.below(data.len());
                    match rng.below(4) {
                        0 => data[at] ^= 1 << rng.below(8),
                        1 => data[at] = [0u8, 0xff, 0x7f, 0x80][rng.below(4)],
                        2 => data.truncate(at),
                        _ => {
                            let copy = data[at..(at + 1 + rng.below(16)).min(data.len())].to_vec();
                            data.splice(at..at, copy);
                        }
                    }
                    if data.is_empty() {
                        break;
                    }
                }
                if mutant == 0 {
                    data = seed.clone();
                }
                std::fs::write(&input, &data).unwrap();
                let whole = parse_las(data.clone());
                let read = LasStream::open(&input).and_then(|stream| {
                    let mut points = Vec::new();
                    stream.for_each(&input, &mut |p| {
                        points.push(p);
                        Ok(())
                    })?;
                    Ok((stream, points))
                });
                let Ok((stream, points)) = read else {
                    assert!(whole.is_err(), "mutant {mutant}: read whole, refused streamed");
                    refused += 1;
                    continue;
                };
                streamed += 1;
                let whole = whole.unwrap_or_else(|e| panic!("mutant {mutant}: streamed, but whole: {e}"));
                assert_eq!(whole.points, points, "mutant {mutant}");
                let mut next = |p: Point3<f64>| Ok(p);
                stream.rewrite(&input, &output, format == FileFormat::Laz, &mut next).unwrap();
                let back = parse_las(std::fs::read(&output).unwrap()).unwrap();
                assert_eq!(back.points, points, "mutant {mutant}: rewritten");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(streamed > 100 && refused > 100, "{streamed} streamed, {refused} refused");
    }

    /// `ply` with a `classification` column of `class`.
    fn ply_with_class(ply: &[u8], class: u8) -> Vec<u8> {
        let text = std::str::from_utf8(ply).unwrap();
        let text = text.replace("end_header\n", "property uchar classification\nend_header\n");
        let (head, body) = text.split_once("end_header\n").unwrap();
        let rows: String = body.lines().map(|l| format!("{l} {class}\n")).collect();
        format!("{head}end_header\n{rows}").into_bytes()
    }

    /// A LAS 1.4 file with one extended VLR of `length` bytes appended.
    fn with_evlr(las: &[u8], length: u64) -> Vec<u8> {
        assert_eq!(las[25], 4, "a LAS 1.4 file");
        let mut bytes = las.to_vec();
        let start = bytes.len() as u64;
        bytes[235..243].copy_from_slice(&start.to_le_bytes());
        bytes[243..247].copy_from_slice(&1u32.to_le_bytes());
        let mut evlr = vec![0u8; 60];
        evlr[2..9].copy_from_slice(b"testing");
        evlr[20..28].copy_from_slice(&length.to_le_bytes());
        bytes.extend_from_slice(&evlr);
        bytes.resize(bytes.len() + length as usize, 7);
        bytes
    }

    fn write(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let path = std::env::temp_dir().join(format!("cloud-dictionary-las-{}-{name}", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        path
    }

    /// Headers the `las` crate would trust too far are refused, whole and streamed: a LAS
    /// 1.4 header shorter than 1.4's fields, and LAZ chunk tables (at the start of the
    /// point data, or at the file's end where that offset is missing) with more chunks
    /// than the file can hold.
    #[test]
    fn short_extended_headers_and_oversized_chunk_tables_are_refused() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
        let file = parse_ply(ply).unwrap();
        let mut short = file.to_bytes(FileFormat::Las).unwrap();
        short[25] = 4;
        let laz = file.to_bytes(FileFormat::Laz).unwrap();
        let data_start = u32::from_le_bytes(laz[96..100].try_into().unwrap()) as usize;
        let table = u64::from_le_bytes(laz[data_start..data_start + 8].try_into().unwrap()) as usize;
        // 1,000 points declared (within what the file's bytes may compress) in 500 chunks:
        // more chunks than the file has bytes for their first records.
        let mut many = laz.clone();
        many[107..111].copy_from_slice(&1000u32.to_le_bytes());
        many[table + 4..table + 8].copy_from_slice(&500u32.to_le_bytes());
        let mut at_end = many.clone();
        at_end[data_start..data_start + 8].copy_from_slice(&0u64.to_le_bytes());
        at_end.extend_from_slice(&(table as u64).to_le_bytes());
        for (name, bytes, reason) in [
            ("short.las", short, "1.4 header"),
            ("many.laz", many, "LAZ chunks"),
            ("at-end.laz", at_end, "LAZ chunks"),
        ] {
            let whole = parse_las(bytes.clone()).unwrap_err();
            assert!(whole.to_string().contains(reason), "{name}: {whole}");
            let path = write(name, &bytes);
            let streamed = LasStream::open(&path).err().unwrap();
            assert!(
                streamed.to_string().contains(reason) && streamed.to_string().contains(name),
                "{streamed}"
            );
            std::fs::remove_file(&path).unwrap();
        }
    }

    /// A streamed file's header is held in memory, a few copies of it: one whose extended
    /// VLR is above 16 MiB is refused streamed, read whole.
    #[test]
    fn streamed_headers_are_bounded() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
        let las = parse_ply(&ply_with_class(ply, 40)).unwrap().to_bytes(FileFormat::Las).unwrap();
        for (length, accepted) in [(1 << 20, true), (17 << 20, false)] {
            let bytes = with_evlr(&las, length);
            assert!(parse_las(bytes.clone()).is_ok(), "read whole");
            let path = write("evlr.las", &bytes);
            let streamed = LasStream::open(&path);
            assert_eq!(streamed.is_ok(), accepted, "{length} bytes: {:?}", streamed.err());
            if !accepted {
                let e = streamed.err().unwrap().to_string();
                assert!(e.contains("16 MiB") && e.contains("evlr.las"), "{e}");
            }
            std::fs::remove_file(&path).unwrap();
        }
    }
}
