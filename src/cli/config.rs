//! `nadir config`: the rig's site section.

use std::path::PathBuf;
use std::process::ExitCode;

/// Show the site section's defaults, or check a rig's site section.
///
///   nadir config --print-defaults            every setting at its default, commented (TOML)
///   nadir config rig.json                    check rig.json's site section
///
/// A rig file may hold a `site` section: the marker colour ranges (HSV per
/// class), the tracker's settings (coast limits, gates, the uncertainty
/// cut-off) and the calibration options. Every run, calibration and
/// replay of the rig uses it; flags given on the command line (--max-sigma,
/// --intrinsics, --pixel-noise-px) win over it. An unknown key is named
/// with the known ones, a value out of range with its range. In rig.toml
/// the printed defaults go in as they are; in rig.json as
/// "site": {"colours": {"red": {...}}, "tracker": {...}, "calibration": {...}}.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Print the whole site section at its defaults.
    #[arg(long, conflicts_with = "rig")]
    pub print_defaults: bool,
    /// A rig file whose site section to check.
    #[arg(required_unless_present = "print_defaults")]
    pub rig: Option<PathBuf>,
}

/// Runs `nadir config`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.print_defaults {
        print!("{}", nadir::pipeline::site::defaults_toml());
        return Ok(ExitCode::SUCCESS);
    }
    let rig = args.rig.expect("clap requires it");
    let site = nadir::pipeline::site::SiteConfig::load(&rig)?;
    if site == nadir::pipeline::site::SiteConfig::default() {
        println!("{}: no site section: every setting at its default", rig.display());
    } else {
        println!("{}: the site section is valid", rig.display());
    }
    Ok(ExitCode::SUCCESS)
}
