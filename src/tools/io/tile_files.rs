//! The tile files of an out-of-core run: the points of a point file bucketed into one file
//! per tile (each point's index in the file and its position, in the cloud's spatial
//! order), each stage's results in one file per tile and stage, and the output written
//! back in the file's order. [`DiskStore`] is the [`TileStore`] over them.

use super::stream::PointFile;
use crate::code::SparseCode;
use crate::denoise::{
    in_box, stage_reads, Loaded, Partition, PatchCode, PatchRecord, PointStream, StageShare, TileBox,
    TileLayout, TileStore,
};
use crate::error::{check_at_most, Error, Result};
use crate::geometry::OrderKey;
use crate::support::rng::hash_key;
use nalgebra::{Point3, Vector3};
use std::collections::{BinaryHeap, HashMap};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// Bytes of a tile file's record: the point's index in the input and its position.
const INPUT_RECORD: usize = 32;

/// Points whose cubes size the tiles.
const SIDE_SAMPLE: usize = 1 << 16;

/// Bucketed records held before they are appended to the tile files.
const BUCKET_BUFFER: usize = 64 << 20;

/// What the name of a stage file being written holds until it is complete.
const PARTIAL: &str = ".partial-";

/// The origin of the frame a run works in for a cloud with bounding box `low..high`: the
/// box's centre rounded to whole units (zero when it lies within 1 of the origin), so that
/// survey coordinates (UTM-like, 10⁵–10⁷) keep the precision of small ones. The command
/// line and [`denoise_out_of_core`](super::denoise_out_of_core) both work in it.
pub fn local_origin(low: [f64; 3], high: [f64; 3]) -> Vector3<f64> {
    Vector3::from_fn(|a, _| {
        let middle = 0.5 * (low[a] + high[a]);
        if middle.is_finite() && middle.abs() >= 1.0 {
            middle.round()
        } else {
            0.0
        }
    })
}

/// What the first stream finds: the count, the local frame and the bounding box in it,
/// and a sample of the points for the tile side.
pub(super) struct Survey {
    pub(super) n: usize,
    /// The rounded centre of the bounding box: the run works on `p − centre`.
    pub(super) centre: Vector3<f64>,
    /// The local bounding box.
    pub(super) bounds: ([f64; 3], [f64; 3]),
    sample: Vec<Point3<f64>>,
}

impl Survey {
    pub(super) fn of(file: &PointFile) -> Result<Self> {
        let (mut low, mut high) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let mut heap: BinaryHeap<(u64, [u64; 3])> = BinaryHeap::new();
        let n = file.for_each(&mut |p| {
            for a in 0..3 {
                low[a] = low[a].min(p[a]);
                high[a] = high[a].max(p[a]);
            }
            let bits = [p.x, p.y, p.z].map(|x| (x + 0.0).to_bits());
            let entry = (hash_key(0x7469_6c65, &bits), bits);
            if heap.len() < SIDE_SAMPLE {
                heap.push(entry);
            } else if heap.peek().is_some_and(|top| entry < *top) {
                heap.pop();
                heap.push(entry);
            }
            Ok(())
        })?;
        let n = usize::try_from(n).unwrap_or(usize::MAX);
        if n == 0 {
            return Err(Error::Empty { what: "point file" });
        }
        // A run names points with 32 bits in its per-patch records.
        check_at_most("points", n, u32::MAX as usize)?;
        let centre = local_origin(low, high);
        // `x − c` rounds monotonically in `x`: the local box is the shifted box.
        let bounds = ([0, 1, 2].map(|a| low[a] - centre[a]), [0, 1, 2].map(|a| high[a] - centre[a]));
        let sample = heap.into_iter().map(|(_, b)| Point3::from(b.map(f64::from_bits)) - centre).collect();
        Ok(Self { n, centre, bounds, sample })
    }

    /// The sample of the points (local frame) the tiles are cut on.
    pub(super) fn sample(&self) -> &[Point3<f64>] {
        &self.sample
    }
}

/// The [`TileStore`] of tile files: each tile's points (index and local position, in
/// spatial order) in one file, each stage's results for them in another.
#[derive(Debug, Clone)]
pub(super) struct DiskStore {
    pub(super) dir: PathBuf,
    pub(super) tiles: Vec<TileBox>,
    /// Each tile's points.
    pub(super) sizes: Vec<usize>,
    pub(super) bounds: ([f64; 3], [f64; 3]),
    pub(super) n: usize,
    pub(super) passes: usize,
}

/// One point of a tile file with what a stage reads of it, and whether it is the loaded
/// tile's own.
struct Record {
    input: Point3<f64>,
    neighbourhood: Point3<f64>,
    last: Point3<f64>,
    code: PatchCode,
    own: bool,
}

/// One point of a stage file.
struct StageRecord {
    point: Point3<f64>,
    coverage: u32,
    code: PatchCode,
}

impl DiskStore {
    /// Buckets the points of `file` into tiles of about `points_per_tile`, each tile file
    /// sorted in spatial order.
    pub(super) fn bucket(
        file: &PointFile,
        survey: &Survey,
        points_per_tile: usize,
        dir: &Path,
        passes: usize,
    ) -> Result<Self> {
        let layout = TileLayout::PointsPerTile(points_per_tile);
        let partition = Partition::new(layout, &survey.sample, survey.n, survey.bounds)?;
        let mut ids: HashMap<[u64; 3], usize> = HashMap::new();
        let mut buffers: Vec<Vec<u8>> = Vec::new();
        let mut buffered = 0usize;
        let dir = dir.to_path_buf();
        let flush = |buffers: &mut Vec<Vec<u8>>| -> Result<()> {
            for (t, buffer) in buffers.iter_mut().enumerate().filter(|(_, b)| !b.is_empty()) {
                let path = dir.join(format!("tile-{t}"));
                let mut f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path)
                    .map_err(|e| Error::io("write", &path, e))?;
                f.write_all(buffer).map_err(|e| Error::io("write", &path, e))?;
                // Freed, not kept: a spatially sorted input fills one tile after another.
                *buffer = Vec::new();
            }
            Ok(())
        };
        let mut index = 0u64;
        file.for_each(&mut |p| {
            let p = p - survey.centre;
            let cube = partition.key(&p);
            let next = ids.len();
            let t = *ids.entry(cube).or_insert(next);
            if t == buffers.len() {
                buffers.push(Vec::new());
            }
            let buffer = &mut buffers[t];
            buffer.extend_from_slice(&index.to_le_bytes());
            for x in [p.x, p.y, p.z] {
                buffer.extend_from_slice(&x.to_le_bytes());
            }
            index += 1;
            buffered += INPUT_RECORD;
            if buffered >= BUCKET_BUFFER {
                buffered = 0;
                flush(&mut buffers)?;
            }
            Ok(())
        })?;
        flush(&mut buffers)?;
        drop(buffers);
        // Tiles in the order of their cubes, each file sorted in spatial order.
        let mut cubes: Vec<([u64; 3], usize)> = ids.into_iter().collect();
        cubes.sort_unstable();
        let mut tiles = Vec::with_capacity(cubes.len());
        let mut sizes = Vec::with_capacity(cubes.len());
        for (t, &(cube, bucket)) in cubes.iter().enumerate() {
            let from = dir.join(format!("tile-{bucket}"));
            let mut records = read_input(&from, survey.bounds)?;
            records.sort_unstable_by_key(|r| r.0);
            let mut bytes = Vec::with_capacity(records.len() * INPUT_RECORD);
            for (key, p) in &records {
                bytes.extend_from_slice(&key.id.to_le_bytes());
                for x in [p.x, p.y, p.z] {
                    bytes.extend_from_slice(&x.to_le_bytes());
                }
            }
            let to = dir.join(format!("input-{t}"));
            std::fs::write(&to, bytes).map_err(|e| Error::io("write", &to, e))?;
            std::fs::remove_file(&from).map_err(|e| Error::io("remove", &from, e))?;
            tiles.push(partition.tile_box(cube));
            sizes.push(records.len());
        }
        Ok(Self { dir, tiles, sizes, bounds: survey.bounds, n: survey.n, passes })
    }

    /// Removes the tile files (before the points are bucketed again).
    pub(super) fn remove_inputs(&self) -> Result<()> {
        for tile in 0..self.tiles.len() {
            let path = self.input_path(tile);
            std::fs::remove_file(&path).map_err(|e| Error::io("remove", &path, e))?;
        }
        Ok(())
    }

    fn input_path(&self, tile: usize) -> PathBuf {
        self.dir.join(format!("input-{tile}"))
    }

    fn stage_path(&self, tile: usize, stage: usize) -> PathBuf {
        self.dir.join(format!("stage-{stage}-{tile}"))
    }

    /// A tile's stage file, in the order of its points.
    fn read_stage(&self, tile: usize, stage: usize) -> Result<Vec<StageRecord>> {
        let path = self.stage_path(tile, stage);
        let bytes = std::fs::read(&path).map_err(|e| Error::io("read", &path, e))?;
        let mut reader = Bytes { bytes: &bytes, pos: 0, path: &path };
        let mut records = Vec::with_capacity(self.sizes[tile]);
        // The last pass also keeps each patch's normal and offset for the relaxation.
        let motion = stage == self.passes;
        for _ in 0..self.sizes[tile] {
            let point = Point3::new(reader.f64()?, reader.f64()?, reader.f64()?);
            let coverage = reader.u32()?;
            let weight = reader.f64()?;
            let len = reader.u32()? as usize;
            let code = if weight > 0.0 {
                let residual_norm = reader.f64()?;
                let mut code = SparseCode { residual_norm, ..SparseCode::new() };
                for _ in 0..len {
                    code.support.push(reader.u32()? as usize);
                    code.values.push(reader.f64()?);
                }
                let mut record = PatchRecord { code, weight, ..PatchRecord::default() };
                if motion {
                    record.normal = Vector3::new(reader.f64()?, reader.f64()?, reader.f64()?);
                    record.offset = reader.f64()?;
                }
                Some(record)
            } else {
                None
            };
            records.push(StageRecord { point, coverage, code });
        }
        Ok(records)
    }

    /// Removes the stage files no stage after `done` reads (those of stage `done − 2` and
    /// before), and files a stopped write left.
    pub(super) fn prune(&self, done: usize) -> Result<()> {
        let entries = std::fs::read_dir(&self.dir).map_err(|e| Error::io("read", &self.dir, e))?;
        for entry in entries {
            let path = entry.map_err(|e| Error::io("read", &self.dir, e))?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let stage = name.strip_prefix("stage-").and_then(|r| r.split('-').next()?.parse::<usize>().ok());
            if name.contains(PARTIAL) || stage.is_some_and(|s| s + 2 <= done) {
                std::fs::remove_file(&path).map_err(|e| Error::io("remove", &path, e))?;
            }
        }
        Ok(())
    }

    /// The positions of stage `last` by input index into `path` (24 bytes a point); the
    /// count of points no patch covered.
    pub(super) fn write_results(&self, path: &Path, last: usize) -> Result<usize> {
        let mut left_in_place = 0;
        let file = File::create(path).map_err(|e| Error::io("create", path, e))?;
        file.set_len(self.n as u64 * 24).map_err(|e| Error::io("write", path, e))?;
        for tile in 0..self.tiles.len() {
            let ids = read_records(&self.input_path(tile))?;
            let results = self.read_stage(tile, last)?;
            let mut rows: Vec<(u64, Point3<f64>)> =
                ids.iter().zip(&results).map(|(&(id, _), r)| (id, r.point)).collect();
            left_in_place += results.iter().filter(|r| r.coverage == 0).count();
            rows.sort_unstable_by_key(|r| r.0);
            // Runs of consecutive indices in one write each.
            let mut k = 0;
            while k < rows.len() {
                let mut end = k + 1;
                while end < rows.len() && rows[end].0 == rows[end - 1].0 + 1 {
                    end += 1;
                }
                let mut bytes = Vec::with_capacity((end - k) * 24);
                for (_, p) in &rows[k..end] {
                    for x in [p.x, p.y, p.z] {
                        bytes.extend_from_slice(&x.to_le_bytes());
                    }
                }
                file.write_all_at(&bytes, rows[k].0 * 24).map_err(|e| Error::io("write", path, e))?;
                k = end;
            }
        }
        Ok(left_in_place)
    }
}

/// Little-endian values read one after the other from a file's bytes.
struct Bytes<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl Bytes<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        let end = self.pos + N;
        let chunk = self.bytes.get(self.pos..end).and_then(|b| <[u8; N]>::try_from(b).ok());
        self.pos = end;
        chunk.ok_or_else(|| Error::malformed_binary(self.pos, "tile file ends early").in_file(self.path))
    }

    fn f64(&mut self) -> Result<f64> {
        self.take::<8>().map(f64::from_le_bytes)
    }

    fn u32(&mut self) -> Result<u32> {
        self.take::<4>().map(u32::from_le_bytes)
    }

    fn u64(&mut self) -> Result<u64> {
        self.take::<8>().map(u64::from_le_bytes)
    }
}

/// A tile file's points: each one's input index and position.
fn read_records(path: &Path) -> Result<Vec<(u64, Point3<f64>)>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
    let mut reader = Bytes { bytes: &bytes, pos: 0, path };
    let mut out = Vec::with_capacity(bytes.len() / INPUT_RECORD);
    while reader.pos < bytes.len() {
        let id = reader.u64()?;
        out.push((id, Point3::new(reader.f64()?, reader.f64()?, reader.f64()?)));
    }
    Ok(out)
}

/// A tile file's points: each one's key in the cloud's spatial order and its position.
fn read_input(path: &Path, bounds: ([f64; 3], [f64; 3])) -> Result<Vec<(OrderKey, Point3<f64>)>> {
    let records = read_records(path)?;
    Ok(records.into_iter().map(|(id, p)| (OrderKey::new([p.x, p.y, p.z], bounds, id), p)).collect())
}

impl PointStream for DiskStore {
    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        self.bounds
    }

    fn n_points(&self) -> usize {
        self.n
    }

    fn stream(&mut self, visit: &mut dyn FnMut(OrderKey)) -> Result<()> {
        for tile in 0..self.tiles.len() {
            for (key, _) in read_input(&self.input_path(tile), self.bounds)? {
                visit(key);
            }
        }
        Ok(())
    }
}

impl TileStore for DiskStore {
    fn tiles(&self) -> &[TileBox] {
        &self.tiles
    }

    fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        self.bounds
    }

    fn n_points(&self) -> usize {
        self.n
    }

    fn load(
        &mut self,
        tile: usize,
        low: [f64; 3],
        high: [f64; 3],
        search: f64,
        stage: usize,
    ) -> Result<Loaded> {
        let (neighbourhoods, last_pass) = stage_reads(stage, self.passes);
        let relax = last_pass.is_some();
        let inside = |p: &Point3<f64>| in_box(p, low, high);
        let meets =
            |b: &TileBox| (0..3).all(|a| b.low[a] <= high[a] + search && low[a] - search <= b.high[a]);
        let mut records: Vec<Record> = Vec::new();
        let mut order: Vec<(OrderKey, u32)> = Vec::new();
        for (u, _) in self.tiles.iter().enumerate().filter(|(_, b)| meets(b)) {
            let points = read_records(&self.input_path(u))?;
            let before = neighbourhoods.map(|s| self.read_stage(u, s)).transpose()?;
            let mut last = last_pass.map(|s| self.read_stage(u, s)).transpose()?;
            for (k, (id, input)) in points.into_iter().enumerate() {
                let neighbourhood = before.as_ref().map_or(input, |b| b[k].point);
                let moved_in = last.as_ref().is_some_and(|l| inside(&l[k].point));
                // The tile's own points always (a box rebuilt from the grid can miss one by
                // rounding); the input is searched only when the patches are extracted from
                // it (`neighbourhood` is then the input).
                if !(u == tile || inside(&neighbourhood) || moved_in) {
                    continue;
                }
                let (last, code) = match last.as_mut() {
                    Some(l) => (l[k].point, l[k].code.take()),
                    None => (input, None),
                };
                // Loads hold fewer points than a run names with 32 bits.
                order.push((
                    OrderKey::new([input.x, input.y, input.z], self.bounds, id),
                    records.len() as u32,
                ));
                records.push(Record { input, neighbourhood, last, code, own: u == tile });
            }
        }
        order.sort_unstable();
        let mut loaded = Loaded::default();
        let mut before = Vec::with_capacity(order.len());
        for (k, &(_, r)) in order.iter().enumerate() {
            let record = &mut records[r as usize];
            loaded.input.push(record.input);
            before.push(record.neighbourhood);
            if relax {
                loaded.last.push(record.last);
                loaded.codes.push(record.code.take());
            }
            if record.own {
                loaded.own.push(k);
            }
        }
        loaded.neighbourhoods = neighbourhoods.map(|_| before);
        Ok(loaded)
    }

    /// Writes the stage file beside its place and renames it there: a stopped run (a lost
    /// worker) leaves no partial stage file, and a stage run again writes the same bytes.
    fn keep(&mut self, tile: usize, stage: usize, share: StageShare) -> Result<()> {
        let target = self.stage_path(tile, stage);
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let path = self.dir.join(format!("stage-{stage}-{tile}{PARTIAL}{}-{nanos}", std::process::id()));
        let file = File::create(&path).map_err(|e| Error::io("create", &path, e))?;
        let mut out = BufWriter::new(file);
        let mut bytes = Vec::with_capacity(64);
        let motion = stage == self.passes;
        for (k, p) in share.points.iter().enumerate() {
            bytes.clear();
            for x in [p.x, p.y, p.z] {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
            bytes.extend_from_slice(&share.coverage[k].to_le_bytes());
            match share.codes.get(k).and_then(Option::as_ref) {
                Some(PatchRecord { code, weight, normal, offset }) => {
                    bytes.extend_from_slice(&weight.to_le_bytes());
                    bytes.extend_from_slice(&(code.support.len() as u32).to_le_bytes());
                    bytes.extend_from_slice(&code.residual_norm.to_le_bytes());
                    for (&atom, &value) in code.support.iter().zip(&code.values) {
                        bytes.extend_from_slice(&(atom as u32).to_le_bytes());
                        bytes.extend_from_slice(&value.to_le_bytes());
                    }
                    if motion {
                        for x in [normal.x, normal.y, normal.z, *offset] {
                            bytes.extend_from_slice(&x.to_le_bytes());
                        }
                    }
                }
                None => {
                    bytes.extend_from_slice(&0.0f64.to_le_bytes());
                    bytes.extend_from_slice(&0u32.to_le_bytes());
                }
            }
            out.write_all(&bytes).map_err(|e| Error::io("write", &path, e))?;
        }
        out.flush().map_err(|e| Error::io("write", &path, e))?;
        drop(out);
        std::fs::rename(&path, &target).map_err(|e| Error::io("rename", &target, e))
    }
}

/// Writes `output`: `file` with the positions of `results` (local, by input index) moved
/// back by `centre`; a point the run left where it was keeps its exact input. Written
/// beside `output` first and renamed, so a failed run leaves no partial output.
pub(super) fn write_output(
    file: &PointFile,
    output: &Path,
    results: &Path,
    centre: Vector3<f64>,
) -> Result<()> {
    let source = File::open(results).map_err(|e| Error::io("read", results, e))?;
    let mut reader = BufReader::with_capacity(1 << 20, source);
    let mut record = [0u8; 24];
    crate::tools::write_atomically_with(output, |temporary| {
        file.rewrite(temporary, &mut |input| {
            reader.read_exact(&mut record).map_err(|e| Error::io("read", results, e))?;
            let x = |k: usize| {
                f64::from_le_bytes(<[u8; 8]>::try_from(&record[8 * k..8 * k + 8]).unwrap_or_default())
            };
            let p = Point3::new(x(0), x(1), x(2));
            Ok(if p == input - centre { input } else { p + centre })
        })
    })
}
