//! `nadir colours`: tune the marker colour ranges to a site's light.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context as _};
use indicatif::{ProgressBar, ProgressStyle};
use nadir::pipeline::detect::lut::HsvRange;
use nadir::pipeline::site::colour_name;
use nadir::pipeline::survey::{survey, SurveyOptions};
use nadir::stitching::rig::RigFile;

/// Measure the fleet's marker colours on every camera and suggest ranges.
///
///   nadir colours rig.json               report, and the suggested site.colours
///   nadir colours rig.json --write       put the suggestion into rig.json's site section
///
/// Reads the first --frames frame sets of every ceiling camera, finds the
/// fleet's markers with permissive colour ranges (any hue, saturation >=
/// 0.2, value >= 0.1; the fleet's codes keep the floor out), and samples
/// the middle of every tag where the pose and the calibration put it.
/// Prints per camera and colour: tags sampled, how many the configured
/// ranges (the rig's site.colours, or markers.md's defaults) miss, and the
/// hue, saturation and value seen (median, spread, 5th percentile). The
/// suggestion centres each hue on what was seen and widens the tolerance
/// and lowers the minimums just enough to take all but 0.5 % of the tags'
/// pixels with a
/// margin; it never narrows a configured range, never goes below
/// saturation 0.25 / value 0.12 (grey floor stays out) and keeps the
/// classes' hues apart. --write keeps the old rig as <rig>.bak.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The rig file (JSON or TOML).
    pub rig: PathBuf,
    /// Frame sets to read from the start of the videos.
    #[arg(long, default_value_t = 150, value_name = "N")]
    pub frames: u64,
    /// Write the suggested ranges into the rig's site section.
    #[arg(long)]
    pub write: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `nadir colours`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(args.frames) };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frame sets, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let options = SurveyOptions { frames: args.frames };
    let result = survey(&args.rig, &options, &mut |set| bar.set_position(set + 1))?;
    bar.finish_and_clear();
    print!("{}", result.report());
    if result.robot_lines() == 0 {
        bail!(
            "{}: no fleet robot was found in {} frame sets, even with permissive ranges: check the fleet's codes and the calibration (nadir calibrate), or the lighting",
            args.rig.display(),
            result.frame_sets()
        );
    }
    let suggested = result.suggest();
    println!("\nsuggested ranges (configured -> suggested):");
    for (now, new) in result.configured().iter().zip(&suggested) {
        let range = |r: &HsvRange| {
            format!(
                "hue {:.1} +-{:.1}, sat >= {:.2}, value >= {:.2}",
                r.hue_deg, r.hue_tolerance_deg, r.min_saturation, r.min_value
            )
        };
        let change =
            if now == new { " (unchanged)".to_string() } else { format!(" -> {}", range(new)) };
        println!("  {:<8} {}{change}", colour_name(now.colour), range(now));
    }
    println!("\nas the rig's site section (TOML; in JSON \"site\": {{\"colours\": {{...}}}}):");
    print!("{}", colours_toml(&suggested));
    if args.write {
        write_into_rig(&args.rig, &suggested)?;
        println!(
            "\nwrote the suggestion into {} (the old one is {}.bak)",
            args.rig.display(),
            args.rig.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn colours_toml(ranges: &[HsvRange]) -> String {
    ranges
        .iter()
        .map(|r| {
            format!(
                "[site.colours.{}]\nhue_deg = {:.1}\nhue_tolerance_deg = {:.1}\nmin_saturation = {:.2}\nmin_value = {:.2}\n",
                colour_name(r.colour),
                r.hue_deg,
                r.hue_tolerance_deg,
                r.min_saturation,
                r.min_value
            )
        })
        .collect()
}

/// Puts `ranges` into the rig's `site.colours`, the rest of the file and
/// its site section kept (a TOML rig's comments are not: it is written
/// anew from its contents).
fn write_into_rig(rig: &Path, ranges: &[HsvRange]) -> anyhow::Result<()> {
    let mut file = RigFile::load(rig)?;
    let mut site = file.site.take().unwrap_or_else(|| serde_json::json!({}));
    let Some(sections) = site.as_object_mut() else {
        bail!("{}: site must be a table of sections", rig.display());
    };
    let colours = sections.entry("colours").or_insert_with(|| serde_json::json!({}));
    let Some(colours) = colours.as_object_mut() else {
        bail!("{}: site.colours must be a table of colours", rig.display());
    };
    for r in ranges {
        colours.insert(
            colour_name(r.colour).to_string(),
            serde_json::json!({
                "hue_deg": r.hue_deg,
                "hue_tolerance_deg": r.hue_tolerance_deg,
                "min_saturation": r.min_saturation,
                "min_value": r.min_value,
            }),
        );
    }
    file.site = Some(site);
    let toml_rig = rig.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let text = if toml_rig {
        toml::to_string_pretty(&file).context("writing the rig as TOML")?
    } else {
        file.to_json_pretty() + "\n"
    };
    let backup = PathBuf::from(format!("{}.bak", rig.display()));
    std::fs::copy(rig, &backup).with_context(|| format!("keeping {}", backup.display()))?;
    std::fs::write(rig, text).with_context(|| format!("writing {}", rig.display()))?;
    // What was written must read back as a valid rig and site section.
    nadir::pipeline::site::SiteConfig::load(rig)?;
    Ok(())
}
