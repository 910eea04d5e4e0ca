//! `nadir bench`: end-to-end speed against the decoder's own ceiling.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use nadir::pipeline::engine::{Pipeline, PipelineOptions};
use nadir::pipeline::ingest::{SourceOptions, VideoSource};
use nadir::pipeline::runner::{self, RunOptions};
use nadir::pipeline::sink::{PoseFormat, PoseWriter};
use nadir::stitching::Rig;

/// Measure end-to-end frame sets/s on a rendered scene against the decode-only rate of the same files.
///
///   nadir bench DIR              DIR holds rig.json (e.g. from `nadir sim`)
///   nadir bench DIR --rounds 5
///
/// Each round runs, one after the other on the same files: decode only
/// with the plain decoder (a thread per camera, as `nadir run` has, frames
/// dropped at once: the ceiling), the whole pipeline as `nadir run` runs it
/// (deblocking skipped), and the whole pipeline with `--deblock`.
/// Printed: the medians in frame sets/s and camera frames/s, and the ratios
/// of each end-to-end rate to the ceiling, each round's pair taken
/// together so that a noisy machine's drift cancels.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Scene folder with rig.json, or a rig file.
    pub scene: PathBuf,
    /// Rounds of (decode only, end to end).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Decoder threads per camera.
    #[arg(long, default_value_t = 1)]
    pub decoder_threads: usize,
}

/// Runs `nadir bench`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rig_path =
        if args.scene.is_dir() { args.scene.join("rig.json") } else { args.scene.clone() };
    let rig = Rig::load(&rig_path)?;
    let sources: Vec<(String, String)> =
        rig.cameras.iter().map(|c| (c.name.clone(), c.video.clone())).collect();
    let plain = SourceOptions {
        decoder_threads: args.decoder_threads,
        skip_loop_filter: false,
        ..SourceOptions::default()
    };
    let skipping = SourceOptions { skip_loop_filter: true, ..plain.clone() };
    let mut decode_rates = Vec::new();
    let mut pipeline_rates = Vec::new();
    let mut ratios = Vec::new();
    let mut deblock_ratios = Vec::new();
    let mut frame_sets = 0;
    for round in 0..args.rounds.max(1) {
        let (sets, decode_s) = decode_only(&sources, &plain)?;
        let stats = end_to_end(&rig_path, &sources, &skipping)?;
        frame_sets = stats.frame_sets;
        let decode_rate = sets as f64 / decode_s;
        let pipeline_rate = stats.frame_sets as f64 / stats.wall_s;
        eprintln!(
            "round {}: decode only {:.1} sets/s, end to end {:.1} sets/s, ratio {:.3}",
            round + 1,
            decode_rate,
            pipeline_rate,
            pipeline_rate / decode_rate
        );
        let deblocked = end_to_end(&rig_path, &sources, &plain)?;
        let deblocked_rate = deblocked.frame_sets as f64 / deblocked.wall_s;
        eprintln!(
            "round {}: end to end with --deblock {:.1} sets/s, ratio {:.3}",
            round + 1,
            deblocked_rate,
            deblocked_rate / decode_rate
        );
        deblock_ratios.push(deblocked_rate / decode_rate);
        decode_rates.push(decode_rate);
        pipeline_rates.push(pipeline_rate);
        ratios.push(pipeline_rate / decode_rate);
    }
    let cameras = sources.len() as f64;
    let (decode, pipeline, ratio) = (median(decode_rates), median(pipeline_rates), median(ratios));
    println!(
        "nadir bench: {} cameras, {frame_sets} frame sets; medians of {} rounds: decode only {:.1} sets/s ({:.0} camera frames/s), \
         end to end {:.1} sets/s ({:.0} camera frames/s), end to end / decode only = {:.3}",
        sources.len(),
        args.rounds.max(1),
        decode,
        decode * cameras,
        pipeline,
        pipeline * cameras,
        ratio
    );
    println!(
        "nadir bench: end to end with --deblock (the decoder's full work) / decode only = {:.3} (median)",
        median(deblock_ratios)
    );
    Ok(ExitCode::SUCCESS)
}

/// The whole pipeline over the sources, poses to a null sink.
fn end_to_end(
    rig_path: &std::path::Path,
    sources: &[(String, String)],
    source_options: &SourceOptions,
) -> anyhow::Result<runner::RunStats> {
    let mut pipeline = Pipeline::open(rig_path, PipelineOptions::default())?;
    let mut sink = PoseWriter::new(Box::new(std::io::sink()), "null".into(), PoseFormat::JsonLines);
    let options = RunOptions { source: source_options.clone(), ..RunOptions::default() };
    runner::run(
        &mut pipeline,
        sources,
        &mut sink,
        &options,
        Arc::new(AtomicBool::new(false)),
        |_| {},
    )
    .with_context(|| format!("running {}", rig_path.display()))
}

/// Decodes every camera to the end on its own thread; (frame sets, seconds).
fn decode_only(
    sources: &[(String, String)],
    options: &SourceOptions,
) -> anyhow::Result<(u64, f64)> {
    let started = Instant::now();
    let counts = std::thread::scope(|scope| {
        let handles: Vec<_> = sources
            .iter()
            .map(|(name, video)| {
                scope.spawn(move || -> anyhow::Result<u64> {
                    let mut source = VideoSource::open(name, video, options)?;
                    let mut frames = 0;
                    while source.next_frame()?.is_some() {
                        frames += 1;
                    }
                    Ok(frames)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("decoder thread"))
            .collect::<anyhow::Result<Vec<u64>>>()
    })?;
    let sets = counts.into_iter().max().unwrap_or(0);
    Ok((sets, started.elapsed().as_secs_f64()))
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}
