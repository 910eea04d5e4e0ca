//! Subcommands of the `nadir` binary. Each module owns one subcommand: its
//! clap `Args` and its `run`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod bench;
pub mod calibrate;
pub mod colours;
pub mod config;
pub mod demo;
pub mod mosaic;
pub mod net;
pub mod replay;
pub mod run;
pub mod sim;
pub mod web;

/// nadir: where every robot is, from cameras on the ceiling.
///
/// Overhead cameras look straight down at the floor; nadir finds the colour
/// markers on the robots, maps them to floor metres through each camera's
/// calibrated homography, and reports every robot's id, x, y and heading.
///
/// A first session:
///
///   nadir sim --default /tmp/scene        # render the built-in 4-camera scene
///   nadir calibrate /tmp/scene/rig.json   # fit every camera once, print residuals
///   nadir run /tmp/scene/rig.json --out poses.jsonl
///   nadir run /tmp/scene/rig.json --out poses.jsonl --mosaic floor.mp4
///                                         # and the stitched floor view, tracks drawn
///   nadir run /tmp/scene/rig.json --web   # and the live view at http://127.0.0.1:8080/
///   nadir demo                            # all of it on the default scene, scored
#[derive(Debug, Parser)]
#[command(name = "nadir", version, about, long_about, verbatim_doc_comment)]
pub struct Cli {
    /// Log filter, as RUST_LOG (e.g. `info`, `nadir=debug`).
    #[arg(long, global = true, default_value = "info", env = "NADIR_LOG")]
    pub log: String,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands. Each one's help (short and long) is its Args' doc.
#[derive(Debug, Subcommand)]
#[allow(missing_docs)]
pub enum Command {
    Sim(sim::Args),
    Calibrate(calibrate::Args),
    Config(config::Args),
    Colours(colours::Args),
    Run(run::Args),
    Mosaic(mosaic::Args),
    Replay(replay::Args),
    Edge(net::EdgeArgs),
    Fuse(net::FuseArgs),
    Subscribe(net::SubscribeArgs),
    View(web::ViewArgs),
    Demo(demo::Args),
    Bench(bench::Args),
    Score(demo::ScoreArgs),
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let trace = match &cli.command {
        Command::Run(args) => args.trace.clone(),
        _ => None,
    };
    // Held to the end: dropping it finishes the trace file.
    let _trace_guard = init_logging(&cli.log, trace.as_deref())?;
    match cli.command {
        Command::Sim(args) => sim::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Config(args) => config::run(args),
        Command::Colours(args) => colours::run(args),
        Command::Run(args) => run::run(args),
        Command::Mosaic(args) => mosaic::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Edge(args) => net::edge(args),
        Command::Fuse(args) => net::fuse(args),
        Command::Subscribe(args) => net::subscribe(args),
        Command::View(args) => web::view(args),
        Command::Demo(args) => demo::run(args),
        Command::Score(args) => demo::score_command(args),
        Command::Bench(args) => bench::run(args),
    }
}

fn init_logging(
    filter: &str,
    trace: Option<&std::path::Path>,
) -> anyhow::Result<Option<tracing_chrome::FlushGuard>> {
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    use tracing_subscriber::Layer as _;

    // zenoh's own info lines (its id, its endpoints, sessions closing) are
    // noise beside nadir's, unless asked for by name.
    let quiet_zenoh;
    let filter = if filter.contains("zenoh") {
        filter
    } else {
        quiet_zenoh = format!("{filter},zenoh=warn,zenoh_transport=warn,zenoh_link_tcp=warn");
        &quiet_zenoh
    };
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Logs go to stderr so that stdout stays clean for poses and tables.
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_filter(filter);
    let (chrome, guard) = match trace {
        Some(path) => {
            let file = std::fs::File::create(path)
                .map_err(|e| anyhow::anyhow!("--trace {}: {e}", path.display()))?;
            let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new().writer(file).build();
            // nadir's own spans only: per frame decode, detect, track, write.
            let targets = tracing_subscriber::filter::Targets::new()
                .with_target("nadir_pipeline", tracing::Level::INFO);
            (Some(layer.with_filter(targets)), Some(guard))
        }
        None => (None, None),
    };
    let _ = tracing_subscriber::registry().with(fmt).with(chrome).try_init();
    Ok(guard)
}
