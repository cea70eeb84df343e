//! Out-of-core runs (issue 13): a file denoised through tile files on disk gives, point by
//! point and bit for bit, the in-memory run's output, keeps the file's other content,
//! leaves nothing behind, and fails clearly on what it cannot read.

use cloud_dictionary::io::{self, denoise_out_of_core, OutOfCore, PlyFormat, TileJob};
use cloud_dictionary::synthetic::{add_noise, BumpySphere};
use cloud_dictionary::{DenoiseParams, Denoiser, Error, PointCloud, Progress, StageHistory};
use nalgebra::{Point3, Vector3};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

fn go(_: Progress) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cloud-dictionary-ooc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn quick() -> Denoiser {
    Denoiser::new(DenoiseParams { training_patches: 400, learning_iterations: 2, ..Default::default() })
        .unwrap()
}

/// `n` noisy points of a bumpy sphere far from the origin (survey-like coordinates).
fn points(n: usize) -> Vec<Point3<f64>> {
    let offset = Vector3::new(1000.25, -20.5, 3.0);
    add_noise(&BumpySphere.sample(n, 8), 0.01, 9).into_iter().map(|p| p + offset).collect()
}

/// The in-memory run on `points`, as the command line does it: in the frame of the
/// bounding box's rounded centre, untouched points kept exactly.
fn in_memory(denoiser: &Denoiser, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
    let mut centre = Vector3::zeros();
    for a in 0..3 {
        let low = points.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
        let high = points.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
        let middle = 0.5 * (low + high);
        centre[a] = if middle.abs() >= 1.0 { middle.round() } else { 0.0 };
    }
    let local: Vec<_> = points.iter().map(|p| p - centre).collect();
    let report = denoiser.denoise(&PointCloud::new(local.clone()).unwrap()).unwrap();
    report
        .points
        .iter()
        .zip(&local)
        .zip(points)
        .map(|((p, l), input)| if p == l { *input } else { p + centre })
        .collect()
}

fn assert_same(a: &[Point3<f64>], b: &[Point3<f64>]) {
    assert_eq!(a.len(), b.len());
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        let same = p.coords.iter().zip(q.coords.iter()).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "point {i}: {p} in memory, {q} out of core");
    }
}

fn empty(dir: &Path) -> bool {
    std::fs::read_dir(dir).unwrap().next().is_none()
}

#[test]
fn an_xyz_file_through_tile_files_is_the_in_memory_run_bit_for_bit() {
    let dir = folder("xyz");
    let work = dir.join("work");
    std::fs::create_dir(&work).unwrap();
    let input_points = points(12_000);
    let mut text = String::from("# a scan\n# x y z intensity\n");
    for (i, p) in input_points.iter().enumerate() {
        text.push_str(&format!("{:?} {:?} {:?} {}\n", p.x, p.y, p.z, i % 97));
    }
    let input = dir.join("scan.xyz");
    std::fs::write(&input, &text).unwrap();
    let output = dir.join("out.xyz");
    let options = OutOfCore { work_dir: Some(work.clone()), points_per_tile: Some(1500) };
    let mut tiles_seen = 0;
    let report = denoise_out_of_core(&quick(), &input, &output, &options, &mut |p| {
        if let Progress::Tile { total, .. } = p {
            tiles_seen = total;
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert!(report.tiles >= 6 && tiles_seen == report.tiles, "{} tiles", report.tiles);
    assert_eq!(report.points, 12_000);
    let written = io::read(&output).unwrap();
    assert_same(&in_memory(&quick(), &input_points), &written.points);
    // The header and every line's other columns are kept, in the input's order.
    let out_text = std::fs::read_to_string(&output).unwrap();
    let lines: Vec<&str> = out_text.lines().collect();
    assert_eq!(lines[..2], ["# a scan", "# x y z intensity"]);
    for (i, line) in lines[2..].iter().enumerate() {
        assert!(line.ends_with(&format!(" {}", i % 97)), "line {i}: {line}");
    }
    // The same bytes as the in-memory writer.
    let mut file = io::read(&input).unwrap();
    file.points = written.points.clone();
    assert_eq!(file.to_bytes(io::FileFormat::Xyz).unwrap(), out_text.as_bytes());
    assert!(empty(&work), "the tile files are removed");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_binary_ply_keeps_its_properties_and_faces_and_matches_the_in_memory_run() {
    let dir = folder("ply");
    let input_points = points(6000);
    let n = input_points.len();
    // Float positions (the run reads them as the file holds them), colours and faces.
    let mut text = format!("ply\nformat ascii 1.0\ncomment test scan\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n", n / 3);
    for (i, p) in input_points.iter().enumerate() {
        text.push_str(&format!("{} {} {} {}\n", p.x as f32, p.y as f32, p.z as f32, i % 256));
    }
    for f in 0..n / 3 {
        text.push_str(&format!("3 {} {} {}\n", 3 * f, 3 * f + 1, 3 * f + 2));
    }
    let mut file = io::parse_ply(text.as_bytes()).unwrap();
    file.ply_mut().unwrap().format = PlyFormat::BinaryBigEndian;
    let input = dir.join("scan.ply");
    io::write_file(&input, &file).unwrap();
    let output = dir.join("out.ply");
    let options = OutOfCore { points_per_tile: Some(1000), ..Default::default() };
    let report = denoise_out_of_core(&quick(), &input, &output, &options, &mut go).unwrap();
    assert!(report.tiles >= 4, "{} tiles", report.tiles);
    let written = io::read(&output).unwrap();
    let expected: Vec<Point3<f64>> =
        in_memory(&quick(), &file.points).iter().map(|p| p.map(|x| f64::from(x as f32))).collect();
    assert_same(&expected, &written.points);
    let (a, b) = (file.ply().unwrap(), written.ply().unwrap());
    assert_eq!(a.element("face"), b.element("face"));
    assert_eq!(a.element("vertex").unwrap().property("red"), b.element("vertex").unwrap().property("red"));
    assert_eq!(a.comments, b.comments);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn what_cannot_be_streamed_or_read_fails_clearly_and_leaves_no_output() {
    let dir = folder("errors");
    let options = OutOfCore { work_dir: Some(dir.clone()), points_per_tile: Some(1000) };
    let run = |input: &Path, output: &Path| denoise_out_of_core(&quick(), input, output, &options, &mut go);
    let out = dir.join("out.xyz");
    // A missing input, another output format, an ASCII PLY, a file that is not LAS.
    assert!(matches!(run(&dir.join("missing.xyz"), &out), Err(Error::Io { .. })));
    let xyz = dir.join("in.xyz");
    std::fs::write(&xyz, "0 0 0\n1 0 0\n0 1 0\n").unwrap();
    assert!(matches!(run(&xyz, &dir.join("out.ply")), Err(Error::InvalidParameter { .. })));
    let ascii = dir.join("in.ply");
    std::fs::write(&ascii, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").unwrap();
    let e = run(&ascii, &dir.join("out.ply")).unwrap_err();
    assert!(e.to_string().contains("binary PLY"), "{e}");
    let las = dir.join("in.las");
    std::fs::write(&las, b"LASF but nothing else").unwrap();
    let e = run(&las, &dir.join("out.las")).unwrap_err();
    if cfg!(feature = "las") {
        assert!(matches!(e, Error::MalformedBinary { .. }) && e.to_string().contains("in.las"), "{e}");
    } else {
        assert!(
            matches!(e, Error::InvalidParameter { .. }) && e.to_string().contains("`las` feature"),
            "{e}"
        );
    }
    // A malformed line is reported with its file and line.
    std::fs::write(&xyz, "0 0 0\n1 0 zero\n").unwrap();
    let e = run(&xyz, &out).unwrap_err();
    assert!(matches!(e, Error::Malformed { line: 2, .. }) && e.to_string().contains("in.xyz"), "{e}");
    // A truncated binary PLY, and no points at all.
    let truncated = dir.join("cut.ply");
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
    bytes.extend_from_slice(&[0u8; 80]);
    std::fs::write(&truncated, &bytes).unwrap();
    assert!(matches!(run(&truncated, &dir.join("cut-out.ply")), Err(Error::MalformedBinary { .. })));
    std::fs::write(&xyz, "# nothing\n").unwrap();
    assert!(matches!(run(&xyz, &out), Err(Error::Empty { .. })));
    // A line of 2 MiB is refused before it is held whole; a NaN in binary PLY is named.
    std::fs::write(&xyz, format!("0 0 0\n1 1 1 {}\n", "7".repeat(2 << 20))).unwrap();
    let e = run(&xyz, &out).unwrap_err();
    assert!(matches!(e, Error::Malformed { line: 2, .. }) && e.to_string().contains("1 MiB"), "{e}");
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
    for v in [0.0, 0.0, 0.0, 1.0, f64::NAN, 1.0] {
        bytes.extend_from_slice(&f64::to_le_bytes(v));
    }
    let nan = dir.join("nan.ply");
    std::fs::write(&nan, &bytes).unwrap();
    let e = run(&nan, &dir.join("nan-out.ply")).unwrap_err();
    assert!(matches!(e, Error::MalformedBinary { .. }) && e.to_string().contains("non-finite"), "{e}");
    // Zero points per tile.
    let zero = OutOfCore { points_per_tile: Some(0), ..options.clone() };
    assert!(denoise_out_of_core(&quick(), &xyz, &out, &zero, &mut go).is_err());
    assert!(!out.exists(), "no partial output");
    let left: Vec<_> =
        std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().starts_with("cloud-dictionary-")), "{left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Writes `points` as an XYZ file at `path`.
fn write_xyz(path: &Path, points: &[Point3<f64>]) {
    let text: String = points.iter().map(|p| format!("{:?} {:?} {:?}\n", p.x, p.y, p.z)).collect();
    std::fs::write(path, text).unwrap();
}

/// Runs every step of `job`, opening the folder again for each (as another process
/// would), the tiles of each stage in reverse order, one tile of each stage twice (a
/// retried task), with a stopped write of one stage file lying in the folder.
fn run_in_steps(denoiser: &Denoiser, dir: &Path) -> StageHistory {
    let job = TileJob::open(denoiser, dir).unwrap();
    let mut history = StageHistory::new();
    for stage in 1..=job.stages() {
        std::fs::write(dir.join(format!("stage-{stage}-0.partial-1-2")), b"cut short").unwrap();
        let mut outcomes: Vec<_> = (0..job.tiles())
            .rev()
            .map(|t| (t, TileJob::open(denoiser, dir).unwrap().run_tile(stage, t, &history).unwrap()))
            .collect();
        let again = job.run_tile(stage, 1, &history).unwrap();
        let first = outcomes.iter().find(|(t, _)| *t == 1).unwrap().1;
        assert_eq!((again.moved, again.low, again.high), (first.moved, first.low, first.high));
        outcomes.sort_by_key(|(t, _)| *t);
        history.push(outcomes.into_iter().map(|(_, o)| o).collect());
        job.prune(stage).unwrap();
    }
    history
}

#[test]
fn a_job_run_in_steps_by_other_processes_is_the_one_call_run_bit_for_bit() {
    let dir = folder("job");
    let input_points = points(9_000);
    let input = dir.join("scan.xyz");
    write_xyz(&input, &input_points);
    let denoiser = quick();
    let job_dir = dir.join("job");
    let job = TileJob::prepare(&denoiser, &input, &job_dir, Some(1200), &mut go).unwrap();
    assert!(job.tiles() >= 4, "{} tiles", job.tiles());
    assert_eq!(job.tile_points().iter().sum::<usize>(), 9_000);
    assert_eq!(job.stages(), 3);
    let opened = TileJob::open(&denoiser, &job_dir).unwrap();
    assert_eq!(opened.points_per_tile(), 1200);
    assert_eq!(opened.predicted_overhead().to_bits(), job.predicted_overhead().to_bits());
    assert_eq!(opened.plan().noise().to_bits(), job.plan().noise().to_bits());
    assert_eq!(opened.plan().radius().to_bits(), job.plan().radius().to_bits());
    let (a, b) = (opened.plan().dictionary().unwrap(), job.plan().dictionary().unwrap());
    assert_eq!(a.coefficients(), b.coefficients());
    let history = run_in_steps(&denoiser, &job_dir);
    let stepped = dir.join("stepped.xyz");
    let report = job.finish(&stepped, &history).unwrap();
    assert_eq!(report.points, 9_000);
    assert_eq!(report.tiles, job.tiles());
    assert!(report.load_factor > 1.0 && report.load_factor < 10.0, "{}", report.load_factor);
    // The plan's prediction of the halos' overhead, from a sample and before any motion,
    // is near what the run loaded.
    let (predicted, measured) = (report.predicted_overhead, report.load_factor - 1.0);
    assert!(predicted > 0.0 && (0.6..1.6).contains(&(measured / predicted)), "{predicted} for {measured}");
    let whole = dir.join("whole.xyz");
    let options = OutOfCore { work_dir: Some(dir.clone()), points_per_tile: Some(1200) };
    let one_call = denoise_out_of_core(&denoiser, &input, &whole, &options, &mut go).unwrap();
    assert_eq!(std::fs::read(&stepped).unwrap(), std::fs::read(&whole).unwrap());
    assert_eq!(report.mean_code_sizes, one_call.mean_code_sizes);
    assert_eq!(report.skipped_patches, one_call.skipped_patches);
    assert_same(&in_memory(&denoiser, &input_points), &io::read(&stepped).unwrap().points);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_job_refuses_what_does_not_fit_it_with_clear_errors() {
    let dir = folder("job-errors");
    let input = dir.join("scan.xyz");
    write_xyz(&input, &points(3_000));
    let denoiser = quick();
    let job_dir = dir.join("job");
    let job = TileJob::prepare(&denoiser, &input, &job_dir, Some(1000), &mut go).unwrap();
    let invalid = |r: Result<_, Error>, name: &str| match r {
        Err(Error::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
        other => panic!("expected an invalid {name}, got {other:?}"),
    };
    // A folder that holds files is not written over.
    invalid(TileJob::prepare(&denoiser, &input, &job_dir, Some(1000), &mut go).map(|_| ()), "job folder");
    // Without a tile size, a cloud smaller than the smallest automatic tile is one tile.
    let auto = TileJob::prepare(&denoiser, &input, &dir.join("auto"), None, &mut go).unwrap();
    assert_eq!((auto.tiles(), auto.points_per_tile()), (1, io::AUTO_TILE_POINTS[0]));
    assert_eq!(auto.predicted_overhead(), 0.0);
    // Other parameters than the job's.
    let other = Denoiser::new(DenoiseParams { seed: 7, ..quick().params().clone() }).unwrap();
    invalid(TileJob::open(&other, &job_dir).map(|_| ()), "parameters");
    // Steps out of order or out of range.
    let history = StageHistory::new();
    invalid(job.run_tile(2, 0, &history).map(|_| ()), "history");
    invalid(job.run_tile(0, 0, &history).map(|_| ()), "stage");
    invalid(job.run_tile(4, 0, &history).map(|_| ()), "stage");
    invalid(job.run_tile(1, job.tiles(), &history).map(|_| ()), "tile");
    let mut short = StageHistory::new();
    short.push(vec![job.run_tile(1, 0, &history).unwrap()]);
    invalid(job.run_tile(2, 0, &short).map(|_| ()), "history");
    invalid(job.finish(&dir.join("out.xyz"), &short).map(|_| ()), "history");
    // A stage whose stage before did not run for every tile: the missing file is named.
    let mut partial = StageHistory::new();
    partial.push((0..job.tiles()).map(|_| job.run_tile(1, 0, &history).unwrap()).collect());
    if job.tiles() > 1 {
        let _ = std::fs::remove_file(job_dir.join("stage-1-1"));
        match job.run_tile(2, 1, &partial) {
            Err(Error::Io { path, .. }) => assert!(path.ends_with("stage-1-1"), "{}", path.display()),
            other => panic!("expected the missing stage file, got {other:?}"),
        }
    }
    // Damaged manifests: a clear error, never a panic or a huge allocation.
    let manifest = std::fs::read_to_string(job_dir.join("job")).unwrap();
    let damaged = [
        String::new(),
        "not a job\n".to_string(),
        manifest.replace("\ntiles ", "\ntiles 99999999999999999999"),
        manifest.replace("\npoints 3000", "\npoints 2999"),
        manifest.replace("\npoints 3000", "\npoints 18446744073709551615"),
        manifest.replace("dictionary cosine", "dictionary nosuch"),
        manifest.replace("dictionary cosine 5 ", "dictionary cosine 5 4000000000 "),
        manifest.lines().take(12).collect::<Vec<_>>().join("\n"),
        manifest.replace("bounds ", "bounds NaN "),
        manifest.replace("\ntile_points ", "\ntile_points 0 "),
    ];
    for (k, text) in damaged.iter().enumerate() {
        assert!(*text != manifest, "damage {k} changed nothing");
        let copy = dir.join(format!("damaged-{k}"));
        std::fs::create_dir_all(&copy).unwrap();
        std::fs::write(copy.join("job"), text).unwrap();
        match TileJob::open(&denoiser, &copy) {
            Err(Error::Malformed { path: Some(p), .. }) => assert!(p.ends_with("job")),
            other => panic!("damage {k}: expected a malformed manifest, got {other:?}"),
        }
    }
    // An input changed since the job was prepared.
    std::thread::sleep(std::time::Duration::from_millis(20));
    write_xyz(&input, &points(3_001));
    invalid(TileJob::open(&denoiser, &job_dir).map(|_| ()), "input");
    std::fs::remove_dir_all(&dir).unwrap();
}
