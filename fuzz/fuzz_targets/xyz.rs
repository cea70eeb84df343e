//! XYZ reader: no panic, memory bounded per input byte, and what it reads survives a
//! write and a second read unchanged.
#![no_main]

mod budget;

use cloud_dictionary::io::{parse_xyz, xyz_bytes};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let read = budget::within_budget(data.len(), || parse_xyz(data));
    if let Ok(points) = read {
        assert_eq!(parse_xyz(&xyz_bytes(&points)).expect("a written file reads back"), points);
    }
});
