//! Arbitrary text as a graph config: `somnav check`'s validation accepts it or names what is
//! wrong, never panics (ranges, overflowing products, durations).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = somnav::GraphConfig::from_text(text, Path::new("config/fuzz.toml"));
    }
});
