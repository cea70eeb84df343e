//! Dictionary JSON: no panic, memory bounded per input byte, and a dictionary that loads
//! is usable (sampled at a point) and survives a save and a second load unchanged.
#![no_main]

mod budget;

use cloud_dictionary::basis::AnyBasis;
use cloud_dictionary::nalgebra::Point2;
use cloud_dictionary::{BasisDictionary, ContinuousDictionary};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let read = budget::within_budget(data.len(), || BasisDictionary::<f64, AnyBasis>::from_json(text));
    if let Ok(dictionary) = read {
        let atoms = dictionary.sample(&[Point2::new(0.25, -0.5)]).expect("a loaded dictionary samples");
        assert!(atoms.iter().all(|x| x.is_finite()));
        let again = BasisDictionary::<f64, AnyBasis>::from_json(&dictionary.to_json()).expect("reads back");
        assert_eq!(again.coefficients(), dictionary.coefficients());
    }
});
