//! The `nadir` command line: see `nadir --help`.

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    ensure_runtime_dir();
    match cli::run(cli::Cli::parse()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("nadir: error: {}", error_chain(&err));
            ExitCode::FAILURE
        }
    }
}

/// The chain of causes on one line, each said once: an error whose text
/// already quotes its cause (as thiserror's `{source}` does) does not get
/// it repeated.
fn error_chain(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain().map(ToString::to_string) {
        if !text.contains(&cause) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&cause);
        }
    }
    text
}

/// The Vulkan loader (probed for `--backend auto|gpu`) complains on stderr
/// when XDG_RUNTIME_DIR is unset or unusable, as on servers and in
/// containers; give it a private folder then. Done first, while the
/// process has a single thread, as changing the environment requires.
fn ensure_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let usable = std::env::var_os("XDG_RUNTIME_DIR")
        .map(std::path::PathBuf::from)
        .and_then(|dir| std::fs::metadata(dir).ok())
        .is_some_and(|meta| meta.is_dir() && meta.permissions().mode() & 0o077 == 0);
    if usable {
        return;
    }
    // One folder per user (the owner of this process), reused across runs.
    let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(0);
    let dir = std::env::temp_dir().join(format!("nadir-runtime-{uid}"));
    if std::fs::DirBuilder::new().recursive(true).mode(0o700).create(&dir).is_ok() {
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}
