//! PLY reader: no panic, memory bounded per input byte, and what it reads survives a
//! write and a second read unchanged.
#![no_main]

mod budget;

use cloud_dictionary::io::{parse_ply, ply_bytes, PlyFormat};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let read = budget::within_budget(data.len(), || parse_ply(data));
    if let Ok(file) = read {
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let again = parse_ply(&ply_bytes(&file.points, format)).expect("a written file reads back");
            assert_eq!(again.points, file.points, "{format:?}");
        }
    }
});
