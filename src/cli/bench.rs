//! `nadir bench`: end-to-end speed against the decoder's own ceiling.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use nadir::pipeline::engine::{Pipeline, PipelineOptions};
use nadir::pipeline::ingest::{decode_to_end, SourceOptions};
use nadir::pipeline::runner::{self, RunOptions};
use nadir::pipeline::sink::{PoseFormat, PoseWriter};
use nadir::stitching::Rig;

/// Measure end-to-end frame sets/s on a rendered scene against decoding alone.
///
///   nadir bench DIR              DIR holds rig.json (e.g. from `nadir sim`)
///   nadir bench DIR --rounds 5
///
/// Each round runs four jobs on the same files, their order rotated from
/// round to round (after one untimed decode that warms the file cache):
///   decode, plain      the plain decoder (deblocking on), a thread per
///                      camera, frames dropped at once: the usual ceiling
///   decode, skipping   the same with deblocking skipped, as nadir decodes
///   end to end         the whole pipeline as `nadir run` runs it
///   end to end, --deblock   the whole pipeline decoding fully
/// Printed: each job's median in frame sets/s and camera frames/s, and the
/// median per-round ratios: end to end against decoding with the same
/// settings (what detection, tracking and scheduling cost), and end to end
/// against the plain decoder (the figure to compare with other systems).
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Scene folder with rig.json, or a rig file.
    pub scene: PathBuf,
    /// Rounds of the four jobs.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Decoder threads per camera.
    #[arg(long, default_value_t = 1)]
    pub decoder_threads: usize,
    /// Detection backend of the end-to-end jobs (as `nadir run --backend`).
    #[arg(long, value_enum, default_value_t = super::run::Backend::Cpu)]
    pub backend: super::run::Backend,
}

/// The four timed jobs of a round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Job {
    DecodePlain,
    DecodeSkipping,
    EndToEnd,
    EndToEndDeblock,
}

impl Job {
    /// Every job, in declaration order: `job as usize` indexes this.
    const ALL: [Job; 4] =
        [Job::DecodePlain, Job::DecodeSkipping, Job::EndToEnd, Job::EndToEndDeblock];

    fn label(self) -> &'static str {
        match self {
            Job::DecodePlain => "decode only, plain decoder",
            Job::DecodeSkipping => "decode only, deblocking skipped",
            Job::EndToEnd => "end to end (nadir run)",
            Job::EndToEndDeblock => "end to end with --deblock",
        }
    }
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
    decode_to_end(&sources, &skipping).context("warm-up decode")?;
    let rounds = args.rounds.max(1);
    let mut rates: Vec<Vec<f64>> = vec![Vec::new(); Job::ALL.len()];
    let mut frame_sets = 0;
    for round in 0..rounds {
        let mut this_round = [0.0; 4];
        for k in 0..Job::ALL.len() {
            let job = Job::ALL[(k + round) % Job::ALL.len()];
            let (sets, seconds) = match job {
                Job::DecodePlain | Job::DecodeSkipping => {
                    let options = if job == Job::DecodePlain { &plain } else { &skipping };
                    let started = Instant::now();
                    let frames = decode_to_end(&sources, options)?;
                    (frames.into_iter().max().unwrap_or(0), started.elapsed().as_secs_f64())
                }
                Job::EndToEnd | Job::EndToEndDeblock => {
                    let options = if job == Job::EndToEnd { &skipping } else { &plain };
                    let stats = end_to_end(&rig_path, &sources, options, args.backend)?;
                    (stats.frame_sets, stats.wall_s)
                }
            };
            frame_sets = frame_sets.max(sets);
            let index = job as usize;
            this_round[index] = sets as f64 / seconds;
            eprintln!(
                "round {}: {:<32} {:>8.1} frame sets/s",
                round + 1,
                job.label(),
                this_round[index]
            );
        }
        for (rate, all) in this_round.iter().zip(&mut rates) {
            all.push(*rate);
        }
    }
    let cameras = sources.len() as f64;
    println!(
        "nadir bench: {} cameras, {frame_sets} frame sets, medians of {rounds} rounds:",
        sources.len()
    );
    for (job, all) in Job::ALL.iter().zip(&rates) {
        let rate = median(all.clone());
        println!(
            "  {:<32} {:>8.1} frame sets/s {:>8.0} camera frames/s",
            job.label(),
            rate,
            rate * cameras
        );
    }
    let ratio = |num: Job, den: Job| {
        let (n, d) = (num as usize, den as usize);
        median(rates[n].iter().zip(&rates[d]).map(|(a, b)| a / b).collect())
    };
    println!(
        "  end to end / decode with the same settings: {:.3} (deblocking skipped), {:.3} (--deblock)",
        ratio(Job::EndToEnd, Job::DecodeSkipping),
        ratio(Job::EndToEndDeblock, Job::DecodePlain)
    );
    println!(
        "  end to end / the plain decoder: {:.3} (as nadir run runs), {:.3} (--deblock)",
        ratio(Job::EndToEnd, Job::DecodePlain),
        ratio(Job::EndToEndDeblock, Job::DecodePlain)
    );
    Ok(ExitCode::SUCCESS)
}

/// The whole pipeline over the sources, poses to a null sink.
fn end_to_end(
    rig_path: &std::path::Path,
    sources: &[(String, String)],
    source_options: &SourceOptions,
    backend: super::run::Backend,
) -> anyhow::Result<runner::RunStats> {
    let mut options = PipelineOptions { backend: backend.into(), ..PipelineOptions::default() };
    // As `nadir run` would track this rig: its site section applies.
    super::run::site_options(rig_path, None, &mut options)?;
    let mut pipeline = Pipeline::open(rig_path, options)?;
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

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}
