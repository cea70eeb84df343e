//! The `cloud-dictionary` command line (issue 16): help, exit status, checks before any
//! work, attributes carried through, reports, dictionaries, and the same bytes whatever
//! the thread count.

use cloud_dictionary::io::{self, PlyFormat, Values};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cloud-dictionary")).args(args).output().expect("the binary runs")
}

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cloud-dictionary-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A bumpy sphere of 3000 noisy points as binary PLY with colours, an intensity, faces
/// (one per 3 vertices) and a comment.
fn scan(dir: &Path) -> PathBuf {
    let mut rng = cloud_dictionary::rng::Rng::new(4);
    let n = 3000;
    let mut text = format!("ply\nformat ascii 1.0\ncomment made by the cli test\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort intensity\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n", n / 3);
    for i in 0..n {
        let v = nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        let p = v * (1.0 + 0.05 * (4.0 * v.x).sin())
            + 0.01 * nalgebra::Vector3::new(rng.normal(), rng.normal(), rng.normal());
        text.push_str(&format!(
            "{} {} {} {} {} {} {}\n",
            p.x as f32,
            p.y as f32,
            p.z as f32,
            i % 256,
            (i * 7) % 256,
            255 - i % 256,
            i
        ));
    }
    for f in 0..n / 3 {
        text.push_str(&format!("3 {} {} {}\n", 3 * f, 3 * f + 1, 3 * f + 2));
    }
    let mut file = io::parse_ply(text.as_bytes()).unwrap();
    file.ply_mut().unwrap().format = PlyFormat::BinaryLittleEndian;
    let path = dir.join("scan.ply");
    io::write_file(&path, &file).unwrap();
    path
}

const QUICK: [&str; 5] = ["--training-patches", "300", "--learning-iterations", "2", "-q"];

fn status(out: &Output) -> i32 {
    out.status.code().expect("an exit status")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn help_documents_every_flag_and_the_exit_status() {
    let out = cli(&["--help"]);
    assert_eq!(status(&out), 0);
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["denoise", "learn", "info", "Exit status"] {
        assert!(text.contains(word), "{word} missing from --help:\n{text}");
    }
    let out = cli(&["denoise", "--help"]);
    assert_eq!(status(&out), 0);
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--output",
        "--radius",
        "--noise",
        "--dictionary",
        "--passes",
        "--no-relax",
        "--normals",
        "--report",
        "--threads",
        "--seed",
        "--points-only",
        "--quiet",
        "--out-of-core",
        "--tile-points",
        "--work-dir",
        "--drop-outliers",
        "--patches-per-point",
        "--refine-patches-per-point",
        "Exit status",
    ] {
        assert!(text.contains(flag), "{flag} missing from denoise --help");
    }
    assert_eq!(status(&cli(&[])), 2, "no command is a usage error");
}

#[test]
fn bad_command_lines_fail_with_status_2_before_any_work() {
    let dir = folder("usage");
    let input = scan(&dir);
    let input = input.to_str().unwrap();
    let missing_folder = dir.join("no/such/out.ply");
    let cases: Vec<(&str, Vec<String>)> = vec![
        (
            "missing input",
            vec![
                "denoise".into(),
                dir.join("none.ply").display().to_string(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
            ],
        ),
        (
            "unknown output extension",
            vec!["denoise".into(), input.into(), "-o".into(), dir.join("o.obj").display().to_string()],
        ),
        (
            "output in a missing folder",
            vec!["denoise".into(), input.into(), "-o".into(), missing_folder.display().to_string()],
        ),
        ("output is the input", vec!["denoise".into(), input.into(), "-o".into(), input.into()]),
        (
            "output is a folder",
            vec!["denoise".into(), input.into(), "-o".into(), format!("{}/x.ply/", dir.display())],
        ),
        (
            "negative noise",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--noise".into(),
                "-1".into(),
            ],
        ),
        (
            "zero radius",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--radius".into(),
                "0".into(),
            ],
        ),
        (
            "patches per point above the limit",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--patches-per-point".into(),
                "99999999999".into(),
            ],
        ),
        (
            "refinement patches per point above the limit",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--refine-patches-per-point".into(),
                "99999999999".into(),
            ],
        ),
        (
            "unknown basis",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--basis".into(),
                "wavelet:3".into(),
            ],
        ),
        (
            "faces into XYZ",
            vec!["denoise".into(), input.into(), "-o".into(), dir.join("o.xyz").display().to_string()],
        ),
        (
            "dictionary output not JSON",
            vec!["learn".into(), input.into(), "-o".into(), dir.join("d.txt").display().to_string()],
        ),
        (
            "report is the output",
            vec![
                "denoise".into(),
                input.into(),
                "-o".into(),
                dir.join("o.ply").display().to_string(),
                "--report".into(),
                dir.join("o.ply").display().to_string(),
            ],
        ),
        (
            "output where nothing can be written",
            vec!["denoise".into(), input.into(), "-o".into(), "/proc/cloud-dictionary-test.ply".into()],
        ),
    ];
    std::fs::create_dir_all(dir.join("x.ply")).unwrap();
    for (what, args) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = cli(&args);
        assert_eq!(status(&out), 2, "{what}: {}", stderr(&out));
        assert!(stderr(&out).starts_with("error"), "{what}: {}", stderr(&out));
    }
    // Faces into XYZ work once dropped on purpose.
    let xyz = dir.join("o.xyz");
    let out = cli(&[&["denoise", input, "-o", xyz.to_str().unwrap(), "--points-only"][..], &QUICK].concat());
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    assert_eq!(io::read(&xyz).unwrap().points.len(), 3000);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn malformed_input_fails_with_status_1_naming_the_file() {
    let dir = folder("malformed");
    let path = dir.join("bad.ply");
    std::fs::write(&path, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n").unwrap();
    let out = cli(&["denoise", path.to_str().unwrap(), "-o", dir.join("o.ply").to_str().unwrap(), "-q"]);
    assert_eq!(status(&out), 1);
    assert!(stderr(&out).contains("bad.ply"), "{}", stderr(&out));
    assert!(!dir.join("o.ply").exists(), "nothing written");
    // A cloud too small to denoise: the message names the file.
    let tiny = dir.join("tiny.xyz");
    std::fs::write(&tiny, "0 0 0\n1 0 0\n").unwrap();
    let out = cli(&["denoise", tiny.to_str().unwrap(), "-o", dir.join("o.xyz").to_str().unwrap(), "-q"]);
    assert_eq!(status(&out), 1);
    assert!(stderr(&out).contains("tiny.xyz"), "{}", stderr(&out));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn denoising_keeps_every_attribute_and_face_and_writes_normals_and_a_report() {
    let dir = folder("denoise");
    let input = scan(&dir);
    let (one, two, report) = (dir.join("one.ply"), dir.join("two.ply"), dir.join("report.json"));
    let run = |output: &Path, threads: &str, extra: &[&str]| {
        let args = [
            &["denoise", input.to_str().unwrap(), "-o", output.to_str().unwrap(), "--threads", threads][..],
            extra,
            &QUICK,
        ]
        .concat();
        let out = cli(&args);
        assert_eq!(status(&out), 0, "{}", stderr(&out));
    };
    run(&one, "1", &["--normals", "--report", report.to_str().unwrap()]);
    run(&two, "2", &["--normals"]);
    assert_eq!(
        std::fs::read(&one).unwrap(),
        std::fs::read(&two).unwrap(),
        "the same bytes on 1 and 2 threads"
    );
    let (before, after) = (io::read(&input).unwrap(), io::read(&one).unwrap());
    let (a, b) = (before.ply().unwrap(), after.ply().unwrap());
    assert_eq!(b.format, PlyFormat::BinaryLittleEndian);
    assert_eq!(a.comments, b.comments);
    assert_eq!(a.element("face"), b.element("face"));
    for name in ["red", "green", "blue", "intensity"] {
        let property = |d: &io::PlyDocument| d.element("vertex").unwrap().property(name).unwrap().clone();
        assert_eq!(property(a), property(b), "{name}");
    }
    let x = b.element("vertex").unwrap().property("x").unwrap().scalars().unwrap();
    assert!(matches!(x, Values::F32(_)), "positions keep their type");
    assert_eq!(after.attributes(), ["red", "green", "blue", "intensity", "nx", "ny", "nz"]);
    let moved = before.points.iter().zip(&after.points).filter(|(p, q)| p != q).count();
    assert!(moved > 2900, "only {moved} points moved");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["points"], 3000);
    assert!(
        report["noise"].as_f64().unwrap() > 0.003 && report["noise"].as_f64().unwrap() < 0.03,
        "{report}"
    );
    assert!(report["tangential_move_in_spacings"]["median"].as_f64().is_some());
    assert!(report["left_in_place"].is_array());
    assert_eq!(report["outliers"].as_array().map(Vec::len), Some(0), "a clean synthetic scan has none");
    let stages = ["estimate", "learn", "extract", "code", "average", "relax", "outliers"];
    let seconds = |key: &str| report["timings_seconds"][key].as_f64().unwrap();
    assert!(stages.iter().all(|&s| seconds(s) > 0.0), "{report}");
    assert!(stages.iter().map(|&s| seconds(s)).sum::<f64>() <= seconds("total"), "{report}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14: two stray points added to the scan are flagged in the report and, with
/// `--drop-outliers`, leave the output with their attributes and faces; the other
/// faces are renumbered.
#[test]
fn outliers_are_reported_and_dropped_with_their_attributes_and_faces() {
    let dir = folder("outliers");
    let mut file = io::read(scan(&dir)).unwrap();
    // Vertices 7 and 1500 become strays far outside the sphere.
    file.points[7] = nalgebra::Point3::new(2.0, 0.1, 0.0);
    file.points[1500] = nalgebra::Point3::new(0.0, -1.9, 0.4);
    let input = dir.join("strays.ply");
    io::write_file(&input, &file).unwrap();
    let (output, report) = (dir.join("out.ply"), dir.join("report.json"));
    let args = [
        &["denoise", input.to_str().unwrap(), "-o", output.to_str().unwrap(), "--drop-outliers"][..],
        &["--report", report.to_str().unwrap()],
        &QUICK,
    ]
    .concat();
    let out = cli(&args);
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["outliers"], serde_json::json!([7, 1500]));
    let after = io::read(&output).unwrap();
    assert_eq!(after.points.len(), 2998);
    let vertex = |f: &io::CloudFile, name: &str| {
        f.ply()
            .unwrap()
            .element("vertex")
            .unwrap()
            .property(name)
            .unwrap()
            .scalars()
            .unwrap()
            .to_f64()
            .into_owned()
    };
    let mut kept = vertex(&file, "intensity");
    kept.remove(1500);
    kept.remove(7);
    assert_eq!(vertex(&after, "intensity"), kept, "attributes stay with their points");
    // Faces 2 (vertices 6, 7, 8) and 500 (1500–1502) go; face 600 (1800–1802) is renumbered.
    let faces = after.triangles();
    assert_eq!(faces.len(), 998);
    assert_eq!(faces[598], [1798, 1799, 1800]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_learned_dictionary_is_saved_and_used_and_info_describes_files() {
    let dir = folder("learn");
    let input = scan(&dir);
    let json = dir.join("dictionary.json");
    let out = cli(&[&["learn", input.to_str().unwrap(), "-o", json.to_str().unwrap()][..], &QUICK].concat());
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    let dictionary =
        cloud_dictionary::BasisDictionary::<f64, cloud_dictionary::AnyBasis>::load(&json).unwrap();
    assert_eq!(cloud_dictionary::ContinuousDictionary::n_atoms(&dictionary), 25);
    let output = dir.join("out.ply");
    let out = cli(&[
        "denoise",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--dictionary",
        json.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    let out = cli(&["info", output.to_str().unwrap()]);
    assert_eq!(status(&out), 0);
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["points     3000", "uchar red", "ushort intensity", "face × 1000", "made by the cli test"] {
        assert!(text.contains(word), "{word} missing from info:\n{text}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// LAZ in, LAZ out, at survey coordinates: every field and the scale and offset kept, the
/// positions denoised as they would be near the origin (the work is done in a local frame).
#[test]
fn survey_coordinates_in_laz_are_denoised_in_a_local_frame() {
    let dir = folder("laz");
    let scan = io::read(scan(&dir)).unwrap().points_only();
    let shift = nalgebra::Vector3::new(500_000.0, 4_000_000.0, 200.0);
    let text = |points: &[nalgebra::Point3<f64>]| {
        let mut t = format!("ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort intensity\nend_header\n", points.len());
        for (i, p) in points.iter().enumerate() {
            t.push_str(&format!("{:?} {:?} {:?} {} {} {} {}\n", p.x, p.y, p.z, i % 256, 3, 200, i));
        }
        t
    };
    let survey: Vec<_> = scan.points.iter().map(|p| p + shift).collect();
    let laz = dir.join("survey.laz");
    std::fs::write(
        &laz,
        io::parse_ply(text(&survey).as_bytes()).unwrap().to_bytes(io::FileFormat::Laz).unwrap(),
    )
    .unwrap();
    let near = dir.join("near.ply");
    let read_back = io::read(&laz).unwrap();
    let local: Vec<_> = read_back.points.iter().map(|p| p - shift).collect();
    io::write(&near, &local).unwrap();
    let (out, out_near) = (dir.join("out.laz"), dir.join("out_near.ply"));
    for (input, output) in [(&laz, &out), (&near, &out_near)] {
        let o = cli(
            &[&["denoise", input.to_str().unwrap(), "-o", output.to_str().unwrap()][..], &QUICK].concat()
        );
        assert_eq!(status(&o), 0, "{}", stderr(&o));
    }
    let (before, after, reference) = (read_back, io::read(&out).unwrap(), io::read(&out_near).unwrap());
    assert_eq!(before.attributes(), after.attributes());
    let before_ply = io::parse_ply(&before.to_bytes(io::FileFormat::Ply).unwrap()).unwrap();
    let after_ply = io::parse_ply(&after.to_bytes(io::FileFormat::Ply).unwrap()).unwrap();
    for name in ["red", "green", "blue", "intensity", "gps_time", "classification"] {
        let field = |f: &io::CloudFile| f.ply().unwrap().element("vertex").unwrap().property(name).cloned();
        assert_eq!(field(&before_ply), field(&after_ply), "{name}");
    }
    let scale = 1e-7 * 2.2; // the file's quantisation is below a ten-millionth of the extent
    let worst =
        after.points.iter().zip(&reference.points).map(|(a, b)| (a - shift - b).norm()).fold(0.0, f64::max);
    assert!(worst < 10.0 * scale, "survey and local runs differ by {worst}");
    let moved = before.points.iter().zip(&after.points).filter(|(a, b)| (*a - *b).norm() > 1e-4).count();
    assert!(moved > 2900, "{moved}");
    let o = cli(&[
        "denoise",
        laz.to_str().unwrap(),
        "-o",
        dir.join("n.laz").to_str().unwrap(),
        "--normals",
        "-q",
    ]);
    assert_eq!(status(&o), 2, "normals into LAS are refused before the work: {}", stderr(&o));
    std::fs::remove_dir_all(&dir).ok();
}

/// `--out-of-core` on LAS and LAZ at survey coordinates writes the file the in-memory run
/// writes, byte for byte: every record's fields, the scale, offset and VLRs kept, the
/// bounds those of the new positions.
#[test]
fn out_of_core_las_and_laz_are_the_in_memory_output() {
    let dir = folder("out-of-core-las");
    let scan = io::read(scan(&dir)).unwrap();
    let shift = nalgebra::Vector3::new(500_000.0, 4_000_000.0, 200.0);
    let mut text = format!("ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort intensity\nproperty double gps_time\nend_header\n", scan.points.len());
    for (i, p) in scan.points.iter().enumerate() {
        let p = p + shift;
        text.push_str(&format!(
            "{:?} {:?} {:?} {} {} {} {} {}\n",
            p.x,
            p.y,
            p.z,
            i % 256,
            3,
            200,
            i,
            i as f64 * 0.5
        ));
    }
    let survey = io::parse_ply(text.as_bytes()).unwrap();
    for (format, extension) in [(io::FileFormat::Las, "las"), (io::FileFormat::Laz, "laz")] {
        let input = dir.join(format!("survey.{extension}"));
        std::fs::write(&input, survey.to_bytes(format).unwrap()).unwrap();
        let (memory, tiled) =
            (dir.join(format!("memory.{extension}")), dir.join(format!("tiled.{extension}")));
        let (i, m, t) = (input.to_str().unwrap(), memory.to_str().unwrap(), tiled.to_str().unwrap());
        let out = cli(&[&["denoise", i, "-o", m], &QUICK[..]].concat());
        assert_eq!(status(&out), 0, "{}", stderr(&out));
        let out =
            cli(&[&["denoise", i, "-o", t, "--out-of-core", "--tile-points", "400"], &QUICK[..]].concat());
        assert_eq!(status(&out), 0, "{extension}: {}", stderr(&out));
        assert_eq!(
            std::fs::read(&memory).unwrap(),
            std::fs::read(&tiled).unwrap(),
            "{extension}: the same bytes"
        );
        let (before, after) = (io::read(&input).unwrap(), io::read(&tiled).unwrap());
        assert_eq!(before.attributes(), after.attributes(), "{extension}");
        let moved = before.points.iter().zip(&after.points).filter(|(a, b)| (*a - *b).norm() > 1e-4).count();
        assert!(moved > 2900, "{extension}: {moved} points moved");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--out-of-core` writes the file the in-memory run writes, byte for byte, through tile
/// files it removes; its own flags are checked before any work.
#[test]
fn out_of_core_writes_the_in_memory_output() {
    let dir = folder("out-of-core");
    let input = scan(&dir);
    let memory = dir.join("memory.ply");
    let tiled = dir.join("tiled.ply");
    let (i, m, t) = (input.to_str().unwrap(), memory.to_str().unwrap(), tiled.to_str().unwrap());
    let out = cli(&[&["denoise", i, "-o", m], &QUICK[..]].concat());
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    let report = dir.join("tiled.json");
    let r = report.to_str().unwrap();
    let out =
        cli(&[&["denoise", i, "-o", t, "--out-of-core", "--tile-points", "400", "--report", r], &QUICK[..]]
            .concat());
    assert_eq!(status(&out), 0, "{}", stderr(&out));
    assert_eq!(std::fs::read(&memory).unwrap(), std::fs::read(&tiled).unwrap(), "the same bytes");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert!(json["out_of_core"]["tiles"].as_u64().unwrap() >= 4, "{json}");
    let left: Vec<_> =
        std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert!(left.iter().all(|n| !n.to_string_lossy().starts_with("cloud-dictionary-")), "{left:?}");
    for bad in [
        vec!["--out-of-core", "--normals"],
        vec!["--out-of-core", "--points-only"],
        vec!["--tile-points", "1000"],
        vec!["--out-of-core", "--tile-points", "0"],
        vec!["--out-of-core", "--work-dir", "no/such/folder"],
    ] {
        let out = cli(&[&["denoise", i, "-o", t], &bad[..], &QUICK[..]].concat());
        assert_eq!(status(&out), 2, "{bad:?}: {}", stderr(&out));
    }
    let xyz = dir.join("tiled.xyz");
    let out = cli(&[&["denoise", i, "-o", xyz.to_str().unwrap(), "--out-of-core"], &QUICK[..]].concat());
    assert_eq!(status(&out), 2, "{}", stderr(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}
