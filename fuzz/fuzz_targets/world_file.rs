//! Arbitrary text as a world file: it loads or is refused with a message, never panics or
//! hangs (huge coordinates and piece counts are bounded by `limits`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = somnav_world::World::parse(text, Path::new("fuzz.world"));
    }
});
