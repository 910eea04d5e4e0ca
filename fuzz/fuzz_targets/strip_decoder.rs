//! Arbitrary blob tables through the tracker's strip decoding
//! (nadir_fuzz::strip_rig, FuzzRig::run).
#![no_main]

use std::sync::LazyLock;

use libfuzzer_sys::fuzz_target;
use nadir_fuzz::{FuzzRig, SessionInput};

static RIG: LazyLock<FuzzRig> = LazyLock::new(nadir_fuzz::strip_rig);

fuzz_target!(|session: SessionInput| {
    RIG.run(&session);
});
