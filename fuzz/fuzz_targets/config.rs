#![no_main]
//! Arbitrary UTF-8 into `FileConfig::parse`: it must return, never panic, and what
//! it accepts must be a configuration the detector accepts too.

use colormark::{Detector, Error, FileConfig};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    match FileConfig::parse(text) {
        // The parser validates every value, so the detector must take its output.
        Ok(cfg) => {
            if let Err(e) = Detector::new(cfg.detector) {
                panic!("parsed config rejected by Detector::new: {e}");
            }
        }
        // Errors name the key: an empty message would be useless to a user.
        Err(Error::Config { message }) => assert!(!message.is_empty()),
        Err(_) => {}
    }
});
