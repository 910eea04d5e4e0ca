//! `nadir replay`: tracking again from recorded observations.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use nadir::pipeline::engine::{Pipeline, PipelineOptions};
use nadir::pipeline::sink::{PoseWriter, SinkOptions};
use nadir::pipeline::wire::{Observation, RecordReader};

/// Track again from observations recorded by `nadir run --record`.
///
/// No video is read: each recorded frame set's blob tables go through
/// fusion and tracking as they did in the run, so the pose lines are the
/// run's, byte for byte (with the same rig, calibration and --max-sigma).
///
///   nadir run rig.json --out poses.jsonl --record obs.bin
///   nadir replay rig.json obs.bin --out again.jsonl
///
/// Messages that do not decode, or of another format version, are
/// counted, named in the summary and skipped.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The rig file of the recorded run (its cameras, fleet, calibration).
    pub rig: PathBuf,
    /// The record (`nadir run --record FILE`).
    pub record: PathBuf,
    /// Where the pose lines go (stdout if absent): .jsonl or .csv.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// As `nadir run --max-sigma`.
    #[arg(long, value_name = "METRES")]
    pub max_sigma: Option<f64>,
}

/// Runs `nadir replay`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut options = PipelineOptions::default();
    super::run::site_options(&args.rig, args.max_sigma, &mut options)?;
    let mut pipeline = Pipeline::open(&args.rig, options)?;
    let mut reader = RecordReader::open(&args.record)?;
    let format = PoseWriter::format_for(args.out.as_ref());
    let mut sink = PoseWriter::open(args.out.as_deref(), format, &SinkOptions::default())?;
    let cameras = pipeline.camera_names().len();
    let mut pending: Option<(u64, f64, Vec<Option<nadir::tracking::BlobTable>>)> = None;
    let (mut sets, mut lines, mut unknown) = (0u64, 0u64, 0u64);
    let mut flush = |pending: Option<(u64, f64, Vec<Option<nadir::tracking::BlobTable>>)>,
                     pipeline: &mut Pipeline|
     -> anyhow::Result<()> {
        if let Some((_, t_s, tables)) = pending {
            let written = pipeline.process_tables(t_s, tables)?;
            sink.write_frame_set(&written)?;
            sets += 1;
            lines += written.len() as u64;
        }
        Ok(())
    };
    for message in reader.by_ref() {
        let Observation { frame_set, set_t_s, .. } = message;
        let camera = message.camera_index as usize;
        if camera >= cameras || pipeline.camera_names()[camera] != message.camera {
            // A record of another rig, or a camera renamed since.
            unknown += 1;
            continue;
        }
        if pending.as_ref().is_some_and(|(set, _, _)| *set != frame_set) {
            flush(pending.take(), &mut pipeline)?;
        }
        let set = pending.get_or_insert_with(|| (frame_set, set_t_s, vec![None; cameras]));
        set.2[camera] = Some(message.to_table());
    }
    flush(pending.take(), &mut pipeline)
        .with_context(|| format!("replaying {}", args.record.display()))?;
    let (dropped, why) = reader.dropped();
    eprintln!("nadir replay: {sets} frame sets, {lines} pose lines");
    if dropped > 0 {
        eprintln!("  {dropped} messages dropped: {}", why.unwrap_or("malformed"));
    }
    if unknown > 0 {
        eprintln!("  {unknown} messages for cameras not in {}: skipped", args.rig.display());
    }
    Ok(ExitCode::SUCCESS)
}
