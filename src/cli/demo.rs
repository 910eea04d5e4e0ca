//! `nadir demo`: the whole chain on the built-in default scene.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use nadir::score::{read_poses, read_truth, score};

use super::{calibrate, run as run_cmd, sim};

/// Render the built-in scene, calibrate it, track it and score the poses.
///
///   nadir demo                   into ./demo-scene
///   nadir demo --dir /tmp/scene  elsewhere
///
/// Steps: `nadir sim --default DIR --calib-noise` (4 cameras at 1280x720,
/// 12 robots, 20 s at 30 fps; skipped when DIR already holds a rendering,
/// unless --render), `nadir calibrate DIR/rig.json`, `nadir run
/// DIR/rig.json --out DIR/poses.jsonl`, then the score against
/// DIR/truth.csv: a pose line matches a truth row by frame and id and is a
/// hit within 10 cm (recall over robot-frames some camera sees whole).
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The scene folder.
    #[arg(long, default_value = "demo-scene")]
    pub dir: PathBuf,
    /// Render again even if DIR holds a rendering.
    #[arg(long)]
    pub render: bool,
    /// Seed of the rendering.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs `nadir demo`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rig = args.dir.join("rig.json");
    if args.render || !rig.exists() || !args.dir.join("truth.csv").exists() {
        let sim_args = sim::Args {
            paths: vec![args.dir.clone()],
            default: true,
            write_default: None,
            seed: args.seed,
            calib_noise: true,
            duration: None,
            fps: None,
            colour_matrix: None,
            colour_range: None,
        };
        sim::run(sim_args)?;
    } else {
        eprintln!(
            "nadir demo: reusing the rendering in {} (--render to redo it)",
            args.dir.display()
        );
    }
    let calibration = calibrate::run(calibrate::Args {
        rig: rig.clone(),
        force: false,
        intrinsics: None,
        pixel_noise_px: None,
        dry_run: false,
    })?;
    let poses = args.dir.join("poses.jsonl");
    // The poses, and a snapshot of the stitched floor view every 5 s.
    let mut run_args = run_cmd::Args::defaults(&rig);
    run_args.out = Some(poses.clone());
    run_args.snapshot = Some(args.dir.join("mosaic"));
    run_args.every = 5.0;
    let (stats, _, _) = run_cmd::run_rig(&run_args)?;
    let lines = read_poses(&poses)?;
    let last_frame = lines.iter().map(|l| l.frame).max().unwrap_or(0);
    println!("last frame set's pose lines ({}):", poses.display());
    let text = std::fs::read_to_string(&poses).with_context(|| format!("{}", poses.display()))?;
    for (line, pose) in text.lines().zip(&lines) {
        if pose.frame == last_frame {
            println!("  {line}");
        }
    }
    let truth = read_truth(&args.dir.join("truth.csv"))?;
    let result = score(&truth, &lines);
    println!("nadir demo: {} frame sets; {result}", stats.frame_sets);
    Ok(if calibration == ExitCode::SUCCESS { ExitCode::SUCCESS } else { calibration })
}

/// Score pose lines against a rendered scene's truth.csv.
///
///   nadir score DIR/truth.csv poses.jsonl
///   nadir score DIR/truth.csv poses.jsonl --json   one JSON object
///
/// A pose line matches a truth row by frame and id and is a hit within
/// 10 cm; recall counts the robot-frames some camera sees whole. Also:
/// mean and p95 position error of the hits, heading error, wrong ids
/// (lines naming a robot that is not there), id switches (a robot's lines
/// changing track), and for the frames of uncovered gaps (no camera sees
/// the robot whole, after it was first seen) how many still have a line,
/// how many of those lie within 10 cm and the coasting error (mean and
/// max distance of those lines from the truth). A truth frame that is not
/// a whole number from 0, or a NaN or infinite number in either file, is
/// an error naming the file and line.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct ScoreArgs {
    /// The truth (frame,t,id,code,x,y,heading,visible_cams).
    pub truth: PathBuf,
    /// Pose lines (JSON lines) written by `nadir run`.
    pub poses: PathBuf,
    /// Print the score as one JSON object (every figure, the recall and
    /// the hit radius; distances in metres, angles in radians).
    #[arg(long)]
    pub json: bool,
}

/// Runs `nadir score`.
pub fn score_command(args: ScoreArgs) -> anyhow::Result<ExitCode> {
    let truth = read_truth(&args.truth)?;
    let lines = read_poses(&args.poses)?;
    let result = score(&truth, &lines);
    if args.json {
        println!("{}", result.to_json());
    } else {
        println!("{result}");
    }
    Ok(ExitCode::SUCCESS)
}
