//! The network (zenoh, loopback) and a fuse node's capacity.
//!
//!     cargo bench --bench network
//!
//! - `loopback/pose_line` and `loopback/observation`: one put by one
//!   session to a callback of another session connected to it over TCP on
//!   127.0.0.1 (a pose line's JSON, 0.2 kB; an observation of the default
//!   scene, 0.4 kB), back to back. Before criterion runs, the same is
//!   measured 2000 times 2 ms apart (a camera's pace, not a burst) and the
//!   p50 and p99 are printed.
//! - `fuse/<cameras>`: what a fuse node does per frame set, on one core:
//!   decode every camera's observation message, then fusion and tracking
//!   (`Pipeline::process_tables`). The observations are those of the first
//!   4 s of the default scene (4 cameras, 12 robots, 30 fps), recorded
//!   once; rigs of 4 x K cameras lay K copies of its floor side by side,
//!   each copy's robots recoloured (a colour permutation per copy, so that
//!   every robot's code is its own: 3-tag strips allow 4 copies of these 12)
//!   and its cameras sending its messages, recoloured alike. Throughput is observations
//!   (camera frames) per second: divided by 30, the 30 fps cameras one
//!   fuse node keeps up with.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use nadir::pipeline::net::{open_session, NetOptions};
use nadir::pipeline::runner::{self, RunOptions};
use nadir::pipeline::sink::{PoseFormat, PoseWriter};
use nadir::pipeline::wire::{decode, encode, Observation, RecordReader, RecordWriter};
use nadir::pipeline::{Pipeline, PipelineOptions};
use nadir::stitching::rig::{Colour, RigFile};
use zenoh::Wait as _;

const SECONDS: f64 = 4.0;
/// Metres between the copies of the default scene's floor (it is 6 m wide).
const COPY_PITCH_M: f64 = 10.0;

/// Every camera frame's observation of the scene, by frame set.
fn record(dir: &Path) -> Vec<Vec<Observation>> {
    let rig = dir.join("rig.json");
    let path = dir.join("obs.bin");
    let mut pipeline = Pipeline::open(&rig, PipelineOptions::default()).expect("pipeline");
    pipeline.record_to(RecordWriter::create(&path).expect("record"));
    let rig_cameras = nadir::stitching::Rig::load(&rig).expect("rig");
    let sources: Vec<_> =
        rig_cameras.cameras.iter().map(|c| (c.name.clone(), c.video.clone())).collect();
    let mut sink = PoseWriter::new(Box::new(std::io::sink()), "null".into(), PoseFormat::JsonLines);
    let stop = Arc::new(AtomicBool::new(false));
    runner::run(&mut pipeline, &sources, &mut sink, &RunOptions::default(), stop, |_| {})
        .expect("run");
    pipeline.finish_record().expect("record flushed");
    let mut sets: Vec<Vec<Observation>> = Vec::new();
    for message in RecordReader::open(&path).expect("record") {
        match sets.last_mut() {
            Some(set) if set[0].frame_set == message.frame_set => set.push(message),
            _ => sets.push(vec![message]),
        }
    }
    sets
}

/// A colour permutation per copy of the floor, so that no two copies'
/// robots share a code (either way round): identity first. 3-tag strips
/// have 60 codes, so at most 5 copies of the scene's 12 robots exist.
fn copy_palettes(fleet: &[String], copies: usize) -> Vec<[Colour; 6]> {
    let mut all: Vec<[Colour; 6]> = Vec::new();
    let mut order = [0usize, 1, 2, 3, 4, 5];
    loop {
        all.push(order.map(|i| Colour::ALL[i]));
        // The next permutation in lexicographic order.
        let Some(i) = (0..5).rev().find(|&i| order[i] < order[i + 1]) else { break };
        let j = (i + 1..6).rev().find(|&j| order[j] > order[i]).expect("one exists");
        order.swap(i, j);
        order[i + 1..].reverse();
    }
    let codes = |palette: &[Colour; 6]| -> Vec<String> {
        let forward: Vec<String> = fleet.iter().map(|code| recolour(code, palette)).collect();
        let backward = forward.iter().map(|c| reversed(c));
        forward.iter().cloned().chain(backward).collect()
    };
    // Depth first, identity first: the first set of `copies` palettes
    // whose codes are pairwise disjoint.
    fn extend(
        chosen: &mut Vec<usize>,
        used: &mut std::collections::HashSet<String>,
        all: &[Vec<String>],
        copies: usize,
    ) -> bool {
        if chosen.len() == copies {
            return true;
        }
        let from = chosen.last().map_or(0, |&last| last + 1);
        for candidate in from..all.len() {
            if all[candidate].iter().any(|c| used.contains(c)) {
                continue;
            }
            used.extend(all[candidate].iter().cloned());
            chosen.push(candidate);
            if extend(chosen, used, all, copies) {
                return true;
            }
            chosen.pop();
            for c in &all[candidate] {
                used.remove(c);
            }
            if chosen.is_empty() {
                break; // the first copy keeps the scene's own colours
            }
        }
        false
    }
    let all_codes: Vec<Vec<String>> = all.iter().map(codes).collect();
    let (mut chosen, mut used) = (Vec::new(), std::collections::HashSet::new());
    assert!(
        extend(&mut chosen, &mut used, &all_codes, copies),
        "no {copies} copies of the fleet with distinct codes"
    );
    chosen.into_iter().map(|i| all[i]).collect()
}

fn recolour(code: &str, palette: &[Colour; 6]) -> String {
    code.chars()
        .map(|letter| {
            let colour = Colour::from_letter(letter).expect("a colour letter");
            palette[Colour::ALL.iter().position(|&c| c == colour).expect("in ALL")].letter()
        })
        .collect()
}

fn reversed(code: &str) -> String {
    code.chars().rev().collect()
}

/// The scene's rig laid out once per palette along x, each copy's robots
/// recoloured by its palette.
fn tiled_rig(dir: &Path, palettes: &[[Colour; 6]]) -> PathBuf {
    let base = RigFile::load(&dir.join("rig.json")).expect("rendered rig");
    let mut rig = base.clone();
    rig.cameras.clear();
    rig.fleet.clear();
    for (k, palette) in palettes.iter().enumerate() {
        for camera in &base.cameras {
            let mut camera = camera.clone();
            camera.name = format!("{}-{k}", camera.name);
            for point in &mut camera.floor_points {
                point.world[0] += k as f64 * COPY_PITCH_M;
            }
            rig.cameras.push(camera);
        }
        for robot in &base.fleet {
            let mut robot = robot.clone();
            robot.id = format!("{}-{k}", robot.id);
            robot.code = robot.code.map(|code| recolour(&code, palette));
            rig.fleet.push(robot);
        }
    }
    let path = dir.join(format!("rig-x{}.json", palettes.len()));
    std::fs::write(&path, rig.to_json_pretty()).expect("rig written");
    path
}

fn loopback(c: &mut Criterion, observation: &Observation) {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("[\"tcp/127.0.0.1:{port}\"]");
    let options = |role: &str| NetOptions {
        site: "bench".into(),
        config_file: None,
        overrides: vec![
            ("scouting/multicast/enabled".into(), "false".into()),
            (format!("{role}/endpoints"), endpoint.clone()),
        ],
    };
    let publisher_session = open_session(&options("listen")).expect("publisher session");
    let subscriber_session = open_session(&options("connect")).expect("subscriber session");
    let (sender, received) = crossbeam_channel::unbounded::<Instant>();
    let _subscriber = subscriber_session
        .declare_subscriber("nadir/bench/**")
        .callback(move |_| {
            let _ = sender.send(Instant::now());
        })
        .wait()
        .expect("subscriber");
    let pose_line = br#"{"t":12.366667,"frame":371,"track":4,"id":"amr-07","code":"RGB","x":1.234,"y":0.5671,"heading":1.5708,"cameras":["cam0","cam1"],"sigma":0.0021,"coasting":false}"#.to_vec();
    let payloads = [("pose_line", pose_line), ("observation", encode(observation))];
    let publishers: Vec<_> = payloads
        .iter()
        .map(|(name, _)| {
            let publisher =
                publisher_session.declare_publisher(format!("nadir/bench/{name}")).wait().unwrap();
            let until = Instant::now() + Duration::from_secs(10);
            while !publisher.matching_status().wait().unwrap().matching() {
                assert!(Instant::now() < until, "the subscriber never matched");
                std::thread::sleep(Duration::from_millis(10));
            }
            publisher
        })
        .collect();
    for ((name, payload), publisher) in payloads.iter().zip(&publishers) {
        let mut latencies_us: Vec<f64> = (0..2000)
            .map(|_| {
                std::thread::sleep(Duration::from_millis(2));
                let sent = Instant::now();
                publisher.put(payload.as_slice()).wait().unwrap();
                let arrived = received.recv_timeout(Duration::from_secs(5)).expect("received");
                1e6 * (arrived - sent).as_secs_f64()
            })
            .collect();
        latencies_us.sort_by(f64::total_cmp);
        let at = |p: f64| latencies_us[((p / 100.0) * (latencies_us.len() - 1) as f64) as usize];
        println!(
            "loopback {name} ({} bytes), 2000 puts 2 ms apart: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            payload.len(),
            at(50.0),
            at(99.0),
            at(100.0)
        );
    }
    let mut group = c.benchmark_group("loopback");
    for ((name, payload), publisher) in payloads.iter().zip(&publishers) {
        group.bench_function(*name, |b| {
            b.iter(|| {
                publisher.put(payload.as_slice()).wait().unwrap();
                received.recv_timeout(Duration::from_secs(5)).expect("received")
            })
        });
    }
    group.finish();
}

fn fuse(c: &mut Criterion, dir: &Path, sets: &[Vec<Observation>]) {
    let mut group = c.benchmark_group("fuse");
    group.sample_size(10);
    let fleet: Vec<String> = RigFile::load(&dir.join("rig.json"))
        .expect("rig")
        .fleet
        .into_iter()
        .filter_map(|r| r.code)
        .collect();
    for copies in [1usize, 2, 4] {
        let palettes = copy_palettes(&fleet, copies);
        let rig = tiled_rig(dir, &palettes);
        // Fit once here, so that the pipelines below load the cache.
        let pipeline = Pipeline::open(&rig, PipelineOptions::default()).expect("calibration");
        let names = pipeline.camera_names().to_vec();
        drop(pipeline);
        // Each frame set's messages as the edge nodes would send them.
        let wire: Vec<(f64, Vec<Vec<u8>>)> = sets
            .iter()
            .map(|set| {
                let messages = (0..copies)
                    .flat_map(|k| {
                        let palette = palettes[k];
                        set.iter().map(move |message| {
                            let mut message = message.clone();
                            message.camera_index += 4 * k as u32;
                            for blob in &mut message.blobs {
                                let colour = Colour::ALL.iter().position(|&c| c == blob.class);
                                blob.class = palette[colour.expect("in ALL")];
                            }
                            message
                        })
                    })
                    .map(|mut message| {
                        message.camera = names[message.camera_index as usize].clone();
                        encode(&message)
                    })
                    .collect();
                (set[0].set_t_s, messages)
            })
            .collect();
        let observations: u64 = wire.iter().map(|(_, m)| m.len() as u64).sum();
        // Each copy of the floor is tracked apart: K times the lines.
        let mut pipeline = Pipeline::open(&rig, PipelineOptions::default()).expect("pipeline");
        let (mut lines, mut ids) = (0usize, std::collections::BTreeSet::new());
        for (t_s, messages) in &wire {
            let mut tables = vec![None; names.len()];
            for bytes in messages {
                let message = decode(bytes).expect("a valid message");
                tables[message.camera_index as usize] = Some(message.to_table());
            }
            for line in pipeline.process_tables(*t_s, tables).expect("tracked") {
                lines += 1;
                ids.extend(line.id);
            }
        }
        println!(
            "fuse/{}: {observations} observations, {lines} pose lines ({:.0} per copy of the floor), {} robots",
            4 * copies,
            lines as f64 / copies as f64,
            ids.len()
        );
        group.throughput(Throughput::Elements(observations));
        group.bench_with_input(BenchmarkId::from_parameter(4 * copies), &wire, |b, wire| {
            b.iter_batched(
                || Pipeline::open(&rig, PipelineOptions::default()).expect("pipeline"),
                |mut pipeline| {
                    let mut lines = 0usize;
                    for (t_s, messages) in wire {
                        let mut tables = vec![None; names.len()];
                        for bytes in messages {
                            let message = decode(bytes).expect("a valid message");
                            tables[message.camera_index as usize] = Some(message.to_table());
                        }
                        lines += pipeline.process_tables(*t_s, tables).expect("tracked").len();
                    }
                    lines
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn network(c: &mut Criterion) {
    let dir = common::render_default_scene("network", SECONDS);
    let sets = record(&dir);
    let busiest = sets.iter().flatten().max_by_key(|m| m.blobs.len()).expect("observations");
    loopback(c, busiest);
    fuse(c, &dir, &sets);
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, network);
criterion_main!(benches);
