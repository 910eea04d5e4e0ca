//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh, empty folder under the system's temp folder, unique per test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nadir-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The example scene, tests/data/example (a copy of shared/spec/example).
pub fn example_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/example")
}

/// A writable copy of a folder's files (the example is read-only).
pub fn copy_dir(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
    for entry in std::fs::read_dir(to).unwrap() {
        let path = entry.unwrap().path();
        let mut permissions = std::fs::metadata(&path).unwrap().permissions();
        #[allow(clippy::permissions_set_readonly_false)]
        permissions.set_readonly(false);
        std::fs::set_permissions(&path, permissions).unwrap();
    }
}

/// Runs the nadir binary with `args`; panics with its output if it fails.
pub fn nadir(args: &[&str]) -> Output {
    let output = nadir_unchecked(args);
    assert!(
        output.status.success(),
        "nadir {args:?} failed ({}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// Runs the nadir binary with `args`, whatever its exit status.
pub fn nadir_unchecked(args: &[&str]) -> Output {
    nadir_command(args).output().expect("the nadir binary runs")
}

/// The nadir binary with `args`, its Vulkan runtime folder set, not started.
pub fn nadir_command(args: &[&str]) -> Command {
    let runtime = std::env::temp_dir().join("nadir-e2e-xdg");
    let _ = std::fs::create_dir_all(&runtime);
    let mut command = Command::new(env!("CARGO_BIN_EXE_nadir"));
    command.args(args).env("XDG_RUNTIME_DIR", runtime);
    // The mosaic table cache: never the user's own.
    if std::env::var_os("NADIR_CACHE_DIR").is_none() {
        command.env("NADIR_CACHE_DIR", std::env::temp_dir().join("nadir-e2e-cache"));
    }
    command
}

/// Renders a scene with `nadir sim SIM_ARGS DIR --calib-noise --seed 7`,
/// lets `edit` change its rig, runs it with `nadir run` and scores the
/// poses against its truth (printed with `name`).
pub fn render_and_score(
    name: &str,
    sim_args: &[&str],
    edit: impl FnOnce(&Path),
) -> (nadir::score::Score, Vec<nadir::tracking::PoseLine>, Vec<nadir::score::TruthRow>) {
    use nadir::score::{read_poses, read_truth, score};
    let dir = temp_dir(name);
    let dir_arg = dir.to_str().unwrap();
    let mut args = vec!["sim"];
    args.extend_from_slice(sim_args);
    args.extend_from_slice(&[dir_arg, "--calib-noise", "--seed", "7"]);
    nadir(&args);
    let rig = dir.join("rig.json");
    edit(&rig);
    let poses = dir.join("poses.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "--quiet"]);
    let (truth, lines) = (read_truth(&dir.join("truth.csv")).unwrap(), read_poses(&poses).unwrap());
    let result = score(&truth, &lines);
    eprintln!("{name}: {result}");
    std::fs::remove_dir_all(&dir).ok();
    (result, lines, truth)
}
