//! The command line itself: help texts.

#[test]
fn every_subcommand_help_teaches_beyond_its_summary() {
    // Each subcommand's long help is its Args' doc: a summary line, then
    // examples and what the output means.
    for (command, taught) in [
        ("sim", "nadir sim SCENE OUTDIR"),
        ("calibrate", "rig.calib.json"),
        ("run", "--network-timeout-ms"),
        ("run", "SIGTERM stops at once"),
        ("demo", "nadir demo"),
        ("view", "nadir view DIR/rig.json --poses poses.jsonl"),
        ("run", "a bearer token"),
        ("bench", "end to end against decoding with the same"),
        ("score", "nadir score DIR/truth.csv poses.jsonl"),
    ] {
        let output = crate::util::nadir(&[command, "--help"]);
        let help = String::from_utf8_lossy(&output.stdout);
        assert!(help.contains(taught), "nadir {command} --help lacks {taught:?}:\n{help}");
    }
}
