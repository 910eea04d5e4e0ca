//! ROS camera_info YAML text: parse, round trip (nadir_fuzz::check_camera_info).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        nadir_fuzz::check_camera_info(text);
    }
});
