//! A stable-toolchain mutation test of the readers (issue 12): the fuzz corpus in
//! `fuzz/corpus/` (kept in the repository; `cargo +nightly fuzz run` grows it) and a few
//! built-in seeds are mutated with a seeded generator — bit flips, hostile bytes and
//! tokens, deleted, repeated and truncated ranges — and every mutant is read under
//! `catch_unwind` with an allocation cap of 64 bytes per input byte (per 64 bytes for tiny
//! inputs), the bound the fuzz targets check. What a reader accepts must survive a write
//! and a second read unchanged. Runs in CI without nightly; the fuzz targets go deeper.

#[path = "common/capped.rs"]
mod capped;

use capped::{capped, lift, reader_budget};
use cloud_dictionary::io::{
    parse_ply, parse_xyz, parse_xyz_file, ply_bytes, xyz_bytes, FileFormat, PlyFormat,
};
use cloud_dictionary::rng::Rng;
use std::path::Path;

/// Mutants read per reader.
const MUTANTS: usize = 20_000;

const TOKENS: [&[u8]; 16] = [
    b"4294967295",
    b"18446744073709551616",
    b"-1",
    b"1e400",
    b"nan",
    b"-0",
    b"\n",
    b"\r",
    b"\r\n",
    b"end_header\n",
    b"element vertex 1000000000\n",
    b"element junk 99999999999\n",
    b"property list uint int vertex_indices\n",
    b"property uchar x\n",
    b"format binary_big_endian 1.0\n",
    b"\"n_atoms\":4611686018427387905",
];

const BYTES: [u8; 10] = [0, 0xff, b'\n', b'\r', b' ', b'-', b'9', 0x7f, 0x80, b'"'];

fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut data = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(data.len() + 1);
        match rng.below(6) {
            0 if !data.is_empty() => {
                let i = at.min(data.len() - 1);
                data[i] ^= 1 << rng.below(8);
            }
            1 if !data.is_empty() => {
                let i = at.min(data.len() - 1);
                data[i] = BYTES[rng.below(BYTES.len())];
            }
            2 => {
                let end = (at + 1 + rng.below(16)).min(data.len());
                data.drain(at.min(end)..end);
            }
            3 => {
                let end = (at + 1 + rng.below(32)).min(data.len());
                let copy: Vec<u8> = data[at.min(end)..end].to_vec();
                let to = rng.below(data.len() + 1);
                data.splice(to..to, copy);
            }
            4 => {
                let token = TOKENS[rng.below(TOKENS.len())];
                data.splice(at..at, token.iter().copied());
            }
            _ => data.truncate(at),
        }
    }
    data
}

/// The committed corpus of one fuzz target, plus built-in seeds.
fn seeds(target: &str, built_in: &[&[u8]]) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("the fuzz corpus {} is part of the repository: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .collect();
    files.sort();
    let mut out: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
    assert!(!out.is_empty(), "no seeds in {}", dir.display());
    out.extend(built_in.iter().map(|s| s.to_vec()));
    out
}

/// Reads every seed and `MUTANTS` mutants of them with `read`, which returns whether the
/// input was read, and `Err(why)` when a successful read does not round-trip; collects panics, round-trip failures and
/// allocations beyond the cap (refused allocations the reader handles become its errors;
/// one it does not handle aborts the test). The cap is process-wide, so the readers run
/// one after the other in one test.
fn run(target: &str, seeds: &[Vec<u8>], read: impl Fn(&[u8]) -> Result<bool, String>) {
    run_with_budget(target, seeds, reader_budget, read)
}

/// [`run`] with `budget(input length)` as the allocation cap.
fn run_with_budget(
    target: &str,
    seeds: &[Vec<u8>],
    budget: impl Fn(usize) -> usize,
    read: impl Fn(&[u8]) -> Result<bool, String>,
) {
    let mut rng = Rng::new(0x6d75_7461);
    let (mut failures, mut accepted) = (Vec::new(), 0usize);
    let inputs =
        seeds.iter().cloned().chain((0..MUTANTS).map(|_| mutate(&seeds[rng.below(seeds.len())], &mut rng)));
    if std::env::var_os("SHOW_PANICS").is_none() {
        std::panic::set_hook(Box::new(|_| {}));
    }
    for (k, input) in inputs.enumerate() {
        match capped(budget(input.len()), || read(&input)) {
            Ok(Ok(true)) => accepted += 1,
            Ok(Ok(false)) => {}
            Ok(Err(why)) => failures.push(format!("input {k}: {why}: {:?}", String::from_utf8_lossy(&input))),
            Err(_) => failures.push(format!("input {k}: PANIC on {:?}", String::from_utf8_lossy(&input))),
        }
    }
    let _ = std::panic::take_hook();
    assert!(failures.is_empty(), "{target}: {} failures:\n{}", failures.len(), failures.join("\n"));
    let total = seeds.len() + MUTANTS;
    eprintln!("{target}: {total} inputs, {accepted} read, the others refused with an error");
    assert!(accepted >= 10, "{target}: only {accepted} inputs read: the mutants barely reach the happy path");
}

#[test]
fn mutated_files_are_read_or_refused_cleanly() {
    ply();
    xyz();
    #[cfg(feature = "serde")]
    dictionary_json();
    #[cfg(feature = "las")]
    las();
}

fn ply() {
    let seeds = seeds(
        "ply",
        &[
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
            // Attributes of several types, a list, faces and comments: what is kept.
            b"ply\nformat ascii 1.0\ncomment c\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty short s\nproperty double q\nelement face 1\nproperty list uchar uint vertex_indices\nproperty int tag\nend_header\n0 0 0 1 -2 0.5\n1 0 0 2 3 1e-9\n0 1 0 3 4 7\n3 0 1 2 -5\n",
        ],
    );
    run("ply", &seeds, |data| {
        let Ok(file) = parse_ply(data) else { return Ok(false) };
        lift(); // the round trip allocates for its own copies
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let again =
                parse_ply(&ply_bytes(&file.points, format)).map_err(|e| format!("{format:?}: {e}"))?;
            if again.points != file.points {
                return Err(format!("{format:?} round trip changed the points"));
            }
            // The whole file (every element, property and comment), written in `format`
            // and read back, writes the same bytes again.
            let mut whole = file.clone();
            if let Some(document) = whole.ply_mut() {
                document.format = format;
            }
            let bytes = whole.to_bytes(FileFormat::Ply).map_err(|e| format!("{format:?}: {e}"))?;
            let back = parse_ply(&bytes).map_err(|e| format!("{format:?} whole file: {e}"))?;
            if back.points != file.points || back.to_bytes(FileFormat::Ply).ok() != Some(bytes) {
                return Err(format!("{format:?} round trip changed the whole file"));
            }
        }
        Ok(true)
    });
}

fn xyz() {
    let seeds = seeds("xyz", &[b"0 0 0\n1 2 3\n"]);
    run("xyz", &seeds, |data| {
        let Ok(points) = parse_xyz(data) else { return Ok(false) };
        lift();
        match parse_xyz(&xyz_bytes(&points)) {
            Ok(again) if again == points => {}
            Ok(_) => return Err("round trip changed the points".into()),
            Err(e) => return Err(e.to_string()),
        }
        // With the rest of each line kept, a second write gives the same bytes.
        let file = parse_xyz_file(data).map_err(|e| e.to_string())?;
        let bytes = file.to_bytes(FileFormat::Xyz).map_err(|e| e.to_string())?;
        let back = parse_xyz_file(&bytes).map_err(|e| format!("whole file: {e}"))?;
        if back.points != points || back.to_bytes(FileFormat::Xyz).ok() != Some(bytes) {
            return Err("round trip changed the whole file".into());
        }
        Ok(true)
    });
}

/// What a LAS/LAZ read may hold per input byte beyond the readers' common budget: a LAZ
/// file may declare up to 1,024 points per byte, each held as a record of about 150
/// bytes in a vector that may have doubled.
#[cfg(feature = "las")]
const LAS_BYTES_PER_INPUT_BYTE: usize = 1024 * 320;

/// LAS and LAZ (feature `las`): seeds written by the crate itself (points with colours
/// and intensities, compressed and not), read under the common budget plus
/// `LAS_BYTES_PER_INPUT_BYTE` and 4 MiB for the decoder's fixed buffers; what is read
/// must write back and read back with the same points.
#[cfg(feature = "las")]
fn las() {
    use cloud_dictionary::io::{parse_las, CloudFile};
    let ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty ushort intensity\nend_header\n500000.5 4000000.25 12 255 0 1 900\n500001 4000000 13.5 0 128 2 7\n500002.125 4000003 11 9 9 9 0\n500000 4000001 12.25 1 2 3 65535\n";
    let coloured = parse_ply(ply).unwrap();
    let plain = CloudFile::from_points(coloured.points.clone());
    let seeds: Vec<Vec<u8>> = [FileFormat::Las, FileFormat::Laz]
        .into_iter()
        .flat_map(|format| [coloured.to_bytes(format).unwrap(), plain.to_bytes(format).unwrap()])
        .collect();
    run_with_budget(
        "las",
        &seeds,
        |len| capped::reader_budget(len) + len * LAS_BYTES_PER_INPUT_BYTE + (4 << 20),
        |data| {
            let Ok(file) = parse_las(data.to_vec()) else { return Ok(false) };
            lift();
            for format in [FileFormat::Las, FileFormat::Laz] {
                let bytes = file.to_bytes(format).map_err(|e| format!("{format:?}: {e}"))?;
                let back = parse_las(bytes).map_err(|e| format!("{format:?} read back: {e}"))?;
                if back.points != file.points {
                    return Err(format!("{format:?} round trip changed the points"));
                }
            }
            Ok(true)
        },
    );
}

#[cfg(feature = "serde")]
fn dictionary_json() {
    use cloud_dictionary::{AnyBasis, BasisDictionary};
    let seeds = seeds("dictionary_json", &[]);
    run("dictionary_json", &seeds, |data| {
        let Ok(text) = std::str::from_utf8(data) else { return Ok(false) };
        let Ok(dictionary) = BasisDictionary::<f64, AnyBasis>::from_json(text) else { return Ok(false) };
        lift();
        let again =
            BasisDictionary::<f64, AnyBasis>::from_json(&dictionary.to_json()).map_err(|e| e.to_string())?;
        if again.coefficients() != dictionary.coefficients() {
            return Err("round trip changed the coefficients".into());
        }
        Ok(true)
    });
}
