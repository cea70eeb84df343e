//! `cloud-dictionary`, the crate's command line (feature `cli`): `denoise` a scan into a
//! file that keeps every attribute of its points, `learn` a dictionary, `info` on a file.
//! `cloud-dictionary --help` and `cloud-dictionary <command> --help` document every flag
//! and the exit status.

mod args;
mod progress;

use args::{Cli, Command, DenoiseArgs, InfoArgs, LearnArgs};
use clap::Parser;
use cloud_dictionary::io::{self, CloudFile, FileFormat, PropertyData};
use cloud_dictionary::{
    BasisDictionary, ContinuousDictionary, DenoiseReport, Denoiser, DictionaryChoice, Error, PointCloud,
};
use progress::Bars;
use std::path::Path;
use std::process::ExitCode;

/// Why a command failed, which decides its exit status.
enum Failure {
    /// A bad command line, found before any work (status 2).
    Usage(String),
    /// The work failed (status 1).
    Work(Error),
    /// The work failed on a file's content (status 1), named.
    WorkOn(std::path::PathBuf, Error),
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure::Work(e)
    }
}

type Outcome = Result<(), Failure>;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // `--help` and `--version` print to standard output and succeed.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let outcome = match cli.command {
        Command::Denoise(args) => denoise(&args),
        Command::Learn(args) => learn(&args),
        Command::Info(args) => info(&args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(message)) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
        Err(Failure::Work(error)) => {
            eprintln!("error: {error}");
            ExitCode::from(1)
        }
        Err(Failure::WorkOn(path, error)) => {
            eprintln!("error: `{}`: {error}", path.display());
            ExitCode::from(1)
        }
    }
}

/// The input must be an existing file with a known extension.
fn check_input(path: &Path) -> Result<FileFormat, Failure> {
    let format = FileFormat::of(path).map_err(|e| Failure::Usage(format!("input: {e}")))?;
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(format),
        Ok(_) => Err(Failure::Usage(format!("input `{}` is not a file", path.display()))),
        Err(e) => Err(Failure::Usage(format!("input `{}`: {e}", path.display()))),
    }
}

/// An output must name a file in an existing folder, and not the input.
fn check_output(what: &str, path: &Path, input: &Path) -> Outcome {
    let usage = |reason: String| Err(Failure::Usage(format!("{what} `{}` {reason}", path.display())));
    if path.is_dir() {
        return usage("is a folder; name a file".into());
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return usage(format!("is in `{}`, which is not an existing folder", parent.display()));
    }
    let same = match (std::fs::canonicalize(path), std::fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return usage("is the input: choose another name, so that the input is kept".into());
    }
    // Writable now, not only after the work: a probe file beside it, removed at once.
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let probe = parent.join(format!(".{name}.{}.probe", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => usage(format!("cannot be written in `{}`: {e}", parent.display())),
    }
}

fn threads(count: u64) -> Outcome {
    rayon::ThreadPoolBuilder::new()
        .num_threads(count as usize)
        .build_global()
        .map_err(|e| Failure::Usage(format!("--threads {count}: {e}")))
}

/// A denoiser for `params`; invalid choices are command-line errors.
fn denoiser(params: cloud_dictionary::DenoiseParams) -> Result<Denoiser, Failure> {
    Denoiser::new(params).map_err(|e| Failure::Usage(e.to_string()))
}

fn denoise(args: &DenoiseArgs) -> Outcome {
    check_input(&args.input)?;
    let output_format = FileFormat::of(&args.output).map_err(|e| Failure::Usage(format!("--output: {e}")))?;
    check_output("--output", &args.output, &args.input)?;
    if let Some(report) = &args.report {
        check_output("--report", report, &args.input)?;
        let same = |a: &Path, b: &Path| {
            a == b
                || std::fs::canonicalize(a)
                    .ok()
                    .zip(std::fs::canonicalize(b).ok())
                    .is_some_and(|(a, b)| a == b)
        };
        if same(report, &args.output) {
            return Err(Failure::Usage(format!("--report `{}` is the --output file", report.display())));
        }
    }
    let dictionary = match args.dictionary.to_ascii_lowercase().as_str() {
        "learned" => DictionaryChoice::Learned,
        "axiomatic" => DictionaryChoice::Axiomatic,
        "plane" => DictionaryChoice::PlaneProjection,
        _ => {
            let path = Path::new(&args.dictionary);
            if !path.is_file() {
                return Err(Failure::Usage(format!(
                    "--dictionary `{}` is neither learned, axiomatic, plane nor an existing file",
                    args.dictionary
                )));
            }
            DictionaryChoice::Given(BasisDictionary::load(path)?)
        }
    };
    let denoiser = denoiser(args.params(dictionary))?;
    threads(args.method.threads)?;
    let mut bars = Bars::new(args.method.quiet);
    if args.out_of_core {
        return out_of_core(args, &denoiser, output_format, bars);
    }
    if args.work_dir.is_some() || args.tile_points.is_some() {
        return Err(Failure::Usage("--work-dir and --tile-points need --out-of-core".into()));
    }
    bars.step(&format!("reading {}", args.input.display()));
    let file = io::read(&args.input)?;
    let mut file = if args.points_only { file.points_only() } else { file };
    file.check_format(output_format).map_err(|e| {
        Failure::Usage(format!("--output `{}`: {e}; or pass --points-only", args.output.display()))
    })?;
    if args.normals && matches!(output_format, FileFormat::Las | FileFormat::Laz) {
        return Err(Failure::Usage(
            "--normals: a LAS file has no field for normals; write .ply or .xyz".into(),
        ));
    }
    if args.drop_outliers {
        file.check_droppable()
            .map_err(|e| Failure::Usage(format!("--drop-outliers: {e}; or pass --points-only")))?;
    }
    // The work happens in a frame centred on the cloud, so that survey coordinates
    // (UTM-like, 10⁵–10⁷) keep the precision of small ones.
    let centre = local_origin(&file.points);
    let local: Vec<_> = file.points.iter().map(|p| p - centre).collect();
    let cloud = PointCloud::new(local).map_err(|e| Failure::WorkOn(args.input.clone(), e))?;
    bars.step("estimating noise and radii");
    let mut report = denoiser
        .denoise_with_progress(&cloud, &mut |p| bars.report(p))
        .map_err(|e| Failure::WorkOn(args.input.clone(), e))?;
    // Back to the file's frame; a point the run left where it was keeps its exact input.
    for ((p, local), input) in report.points.iter_mut().zip(cloud.points()).zip(&file.points) {
        *p = if p == local { *input } else { *p + centre };
    }
    let input = std::mem::replace(&mut file.points, report.points.clone());
    if let Some(normals) = &report.normals {
        file.set_normals(normals.clone())?;
    }
    if args.drop_outliers {
        if let Some(flags) = &report.outliers {
            file.retain(&flags.iter().map(|&o| !o).collect::<Vec<_>>())?;
        }
    }
    bars.step(&format!("writing {}", args.output.display()));
    io::write_file(&args.output, &file)?;
    if let Some(path) = &args.report {
        let json = report_json(args, &file, &input, &cloud, &report)?;
        std::fs::write(path, json).map_err(|e| Error::io("write", path, e))?;
    }
    bars.finish();
    if !args.method.quiet {
        let t = &report.timings;
        eprintln!(
            "denoised {} points in {:.1} s (noise {:.4e}, radius {:.4e}, {} left in place, {} outliers flagged{}); wrote {}",
            file.points.len(),
            t.total.as_secs_f64(),
            report.noise,
            report.radius,
            report.coverage.iter().filter(|&&c| c == 0).count(),
            report.outliers.iter().flatten().filter(|&&o| o).count(),
            if args.drop_outliers { " and dropped" } else { "" },
            args.output.display()
        );
    }
    Ok(())
}

/// `denoise --out-of-core`: through tile files on disk.
fn out_of_core(
    args: &DenoiseArgs,
    denoiser: &Denoiser,
    output_format: FileFormat,
    mut bars: Bars,
) -> Outcome {
    let input_format = FileFormat::of(&args.input).map_err(|e| Failure::Usage(format!("input: {e}")))?;
    if input_format != output_format {
        return Err(Failure::Usage("--out-of-core writes the input's format: name the output alike".into()));
    }
    if args.normals || args.points_only || args.drop_outliers {
        return Err(Failure::Usage(
            "--out-of-core writes the input's content: not with --normals, --points-only or --drop-outliers"
                .into(),
        ));
    }
    if let Some(dir) = &args.work_dir {
        if !dir.is_dir() {
            return Err(Failure::Usage(format!("--work-dir `{}` is not an existing folder", dir.display())));
        }
    }
    let points_per_tile = args.tile_points.map(|n| n as usize);
    let options = io::OutOfCore { work_dir: args.work_dir.clone(), points_per_tile };
    bars.step(&format!("reading and bucketing {}", args.input.display()));
    let report =
        io::denoise_out_of_core(denoiser, &args.input, &args.output, &options, &mut |p| bars.report(p))
            .map_err(|e| match e {
                Error::Io { .. } => Failure::Work(e),
                e => Failure::WorkOn(args.input.clone(), e),
            })?;
    if let Some(path) = &args.report {
        let json = serde_json::json!({
            "input": args.input.display().to_string(),
            "output": args.output.display().to_string(),
            "points": report.points,
            "out_of_core": {
                "tiles": report.tiles,
                "tile_points": report.points_per_tile,
                "predicted_overhead": report.predicted_overhead,
                "halo_growths": report.halo_growths,
                "largest_load": report.largest_load,
                "load_factor": report.load_factor,
                "patch_factor": report.patch_factor,
            },
            "noise": report.noise,
            "radius": report.radius,
            "refine_radius": report.refine_radius,
            "skipped_patches": report.skipped_patches,
            "mean_code_sizes": report.mean_code_sizes,
            "timings_seconds": timings_json(&report.timings),
            "left_in_place_count": report.left_in_place,
        });
        let text = serde_json::to_string_pretty(&json).map_err(|e| Failure::Usage(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| Error::io("write", path, e))?;
    }
    bars.finish();
    if !args.method.quiet {
        eprintln!(
            "denoised {} points out of core in {} tiles in {:.1} s (noise {:.4e}, radius {:.4e}, {} left in place); wrote {}",
            report.points,
            report.tiles,
            report.timings.total.as_secs_f64(),
            report.noise,
            report.radius,
            report.left_in_place,
            args.output.display()
        );
    }
    Ok(())
}

/// A run's stage times in seconds, as the JSON reports give them.
fn timings_json(t: &cloud_dictionary::denoise::Timings) -> serde_json::Value {
    serde_json::json!({
        "estimate": t.estimate.as_secs_f64(),
        "learn": t.learn.as_secs_f64(),
        "extract": t.extract.as_secs_f64(),
        "code": t.code.as_secs_f64(),
        "average": t.average.as_secs_f64(),
        "relax": t.relax.as_secs_f64(),
        "outliers": t.outliers.as_secs_f64(),
        "total": t.total.as_secs_f64(),
    })
}

/// The centre of the points' bounding box, rounded to whole units (zero when the cloud
/// lies near the origin already).
fn local_origin(points: &[nalgebra::Point3<f64>]) -> nalgebra::Vector3<f64> {
    let low = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min));
    let high = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max));
    io::local_origin(low, high)
}

/// The JSON report: estimates, timings, what moved how far, the points left in place and
/// the outliers flagged.
fn report_json(
    args: &DenoiseArgs,
    file: &CloudFile,
    input: &[nalgebra::Point3<f64>],
    cloud: &PointCloud<f64>,
    report: &DenoiseReport,
) -> Result<String, Failure> {
    let spacing = cloud.spacing()?.mean_nearest();
    let in_spacings = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).map(|d| d / spacing);
        serde_json::json!({ "median": at(0.5), "p99": at(0.99), "max": at(1.0) })
    };
    let moves: Vec<_> = input.iter().zip(&report.points).map(|(a, b)| b - a).collect();
    let tangential = report.normals.as_ref().map(|normals| {
        in_spacings(moves.iter().zip(normals).map(|(d, n)| (d - n * d.dot(n)).norm()).collect())
    });
    let json = serde_json::json!({
        "input": args.input.display().to_string(),
        "output": args.output.display().to_string(),
        "points": input.len(),
        "attributes": file.attributes(),
        "spacing": spacing,
        "noise": report.noise,
        "radius": report.radius,
        "refine_radius": report.refine_radius,
        "skipped_patches": report.skipped_patches,
        "mean_code_sizes": report.mean_code_sizes,
        "timings_seconds": timings_json(&report.timings),
        "move_in_spacings": in_spacings(moves.iter().map(|d| d.norm()).collect()),
        "tangential_move_in_spacings": tangential,
        "left_in_place": report.coverage.iter().enumerate().filter(|(_, &c)| c == 0).map(|(i, _)| i).collect::<Vec<_>>(),
        "outliers": report.outliers.as_ref().map(|flags| (0..flags.len()).filter(|&i| flags[i]).collect::<Vec<_>>()),
    });
    serde_json::to_string_pretty(&json).map_err(|e| Failure::Usage(e.to_string()))
}

fn learn(args: &LearnArgs) -> Outcome {
    check_input(&args.input)?;
    if !args.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
        return Err(Failure::Usage(format!("--output `{}` must end in .json", args.output.display())));
    }
    check_output("--output", &args.output, &args.input)?;
    let denoiser = denoiser(args.method.params())?;
    threads(args.method.threads)?;
    let mut bars = Bars::new(args.method.quiet);
    bars.step(&format!("reading {}", args.input.display()));
    let cloud =
        PointCloud::new(io::read(&args.input)?.points).map_err(|e| Failure::WorkOn(args.input.clone(), e))?;
    bars.step("estimating and learning");
    let plan = denoiser.plan(&cloud).map_err(|e| Failure::WorkOn(args.input.clone(), e))?;
    let Some(dictionary) = plan.dictionary() else {
        return Err(Failure::Usage("the chosen method uses no dictionary".into()));
    };
    dictionary.save(&args.output)?;
    bars.finish();
    if !args.method.quiet {
        eprintln!(
            "learned {} atoms (noise {:.4e}, radius {:.4e}); wrote {}",
            dictionary.n_atoms(),
            plan.noise(),
            plan.radius(),
            args.output.display()
        );
    }
    Ok(())
}

fn info(args: &InfoArgs) -> Outcome {
    let format = check_input(&args.input)?;
    let file = io::read(&args.input)?;
    let n = file.points.len();
    println!("file       {}", args.input.display());
    println!("points     {n}");
    if n > 0 {
        let cloud = PointCloud::new(file.points.clone())?;
        let fold = |f: fn(f64, f64) -> f64, start: f64| {
            [0, 1, 2].map(|a| file.points.iter().map(|p| p[a]).fold(start, f))
        };
        let (low, high) = (fold(f64::min, f64::INFINITY), fold(f64::max, f64::NEG_INFINITY));
        println!(
            "box        [{:.6}, {:.6}, {:.6}] to [{:.6}, {:.6}, {:.6}]",
            low[0], low[1], low[2], high[0], high[1], high[2]
        );
        if n > 1 {
            println!(
                "spacing    {:.6e} (mean distance to the nearest other point)",
                cloud.spacing()?.mean_nearest()
            );
        }
    }
    match (format, file.ply()) {
        (FileFormat::Ply, Some(document)) => {
            println!("format     PLY {:?}", document.format);
            for element in document.elements() {
                let properties: Vec<String> = element
                    .properties()
                    .iter()
                    .map(|p| match p.data() {
                        PropertyData::Scalar(v) => format!("{} {}", v.kind().name(), p.name()),
                        PropertyData::List { count, items, .. } => {
                            format!("list {} {} {}", count.name(), items.kind().name(), p.name())
                        }
                    })
                    .collect();
                println!("element    {} × {}: {}", element.name(), element.len(), properties.join(", "));
            }
            for comment in &document.comments {
                println!("header     {comment}");
            }
            let triangles = file.triangles().len();
            if triangles > 0 {
                println!("triangles  {triangles}");
            }
        }
        (FileFormat::Las | FileFormat::Laz, _) => {
            println!("format     {}", if format == FileFormat::Laz { "LAZ (compressed LAS)" } else { "LAS" });
            println!("fields     {}", file.attributes().join(" "));
        }
        _ => {
            println!("format     XYZ text");
            let attributes = file.attributes();
            if !attributes.is_empty() {
                println!("columns    x y z {}", attributes.join(" "));
            }
            for line in file.xyz().map_or(&[][..], |x| &x.header) {
                println!("header     {line}");
            }
        }
    }
    Ok(())
}
