//! Rig files as TOML text: parse, round trip, validate (nadir_fuzz::check_rig_text).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        nadir_fuzz::check_rig_text(text, "rig.toml");
    }
});
