//! Poses and observations on the network (zenoh), on 127.0.0.1 only:
//! multicast scouting off, explicit TCP endpoints on free ports.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use nadir::pipeline::net::{open_session, subscribe_poses, NetOptions, Status};
use nadir::pipeline::wire::{encode, Observation};
use nadir::tracking::BlobTable;
use zenoh::Wait as _;

use crate::util::{copy_dir, example_dir, nadir, nadir_command, temp_dir};

/// A port nobody listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A zenoh configuration: peer mode, no multicast, `endpoints` to listen
/// on or connect to, and `extra` JSON5 members.
fn zenoh_config(
    dir: &Path,
    name: &str,
    listen: Option<u16>,
    connect: Option<u16>,
    extra: &str,
) -> PathBuf {
    let endpoints =
        |port: Option<u16>| port.map_or("[]".to_string(), |p| format!("[\"tcp/127.0.0.1:{p}\"]"));
    let text = format!(
        "{{ mode: \"peer\", scouting: {{ multicast: {{ enabled: false }} }},\n  listen: {{ endpoints: {} }},\n  connect: {{ endpoints: {} }},\n  {extra} }}\n",
        endpoints(listen),
        endpoints(connect)
    );
    let path = dir.join(format!("{name}.json5"));
    std::fs::write(&path, text).unwrap();
    path
}

fn example_copy(name: &str) -> (PathBuf, PathBuf) {
    let dir = temp_dir(name);
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    (dir, rig)
}

fn spawn(args: &[&str]) -> Child {
    nadir_command(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

fn finish(child: Child, what: &str) -> String {
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{what} failed ({}):\n{stderr}", output.status);
    stderr
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A session of the test itself, connected to `port`.
fn session(port: u16) -> zenoh::Session {
    let options = NetOptions {
        site: "test".into(),
        config_file: None,
        overrides: vec![
            ("scouting/multicast/enabled".into(), "false".into()),
            ("connect/endpoints".into(), format!("[\"tcp/127.0.0.1:{port}\"]")),
        ],
    };
    open_session(&options).unwrap()
}

/// A publisher on `camera`'s observation key of site "test", once the
/// fuse node has subscribed to it (within 20 s).
fn subscribed_publisher<'a>(
    session: &'a zenoh::Session,
    camera: &str,
) -> zenoh::pubsub::Publisher<'a> {
    let publisher = session.declare_publisher(format!("nadir/test/obs/{camera}")).wait().unwrap();
    let until = Instant::now() + Duration::from_secs(20);
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(Instant::now() < until, "the fuse node never subscribed");
        std::thread::sleep(Duration::from_millis(20));
    }
    publisher
}

/// A `nadir fuse` of site "test" listening on a free port, with the
/// configuration its edge nodes connect with.
struct FuseNode {
    child: Child,
    port: u16,
    edge_config: PathBuf,
    poses: PathBuf,
}

impl FuseNode {
    fn start(dir: &Path, rig: &Path, extra: &[&str]) -> Self {
        let port = free_port();
        let config = zenoh_config(dir, "fuse", Some(port), None, "");
        let poses = dir.join("fused.jsonl");
        let mut args = vec![
            "fuse",
            rig.to_str().unwrap(),
            "--site",
            "test",
            "--out",
            poses.to_str().unwrap(),
            "-q",
            "--zenoh-config",
            config.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let child = spawn(&args);
        let edge_config = zenoh_config(dir, "edge", None, Some(port), "");
        Self { child, port, edge_config, poses }
    }
}

/// `nadir edge` of site "test" for `camera`, at recorded speed, connecting
/// as `config` says, with `extra` arguments.
fn spawn_edge(rig: &Path, camera: &str, config: &Path, extra: &[&str]) -> Child {
    let mut args = vec![
        "edge",
        rig.to_str().unwrap(),
        "--cameras",
        camera,
        "--site",
        "test",
        "--realtime",
        "-q",
        "--zenoh-config",
        config.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    spawn(&args)
}

#[test]
fn two_edge_nodes_and_a_fuse_node_give_the_single_process_poses() {
    let (dir, rig) = example_copy("net-fuse");
    let rig_arg = rig.to_str().unwrap();
    let single = dir.join("single.jsonl");
    nadir(&["run", rig_arg, "--out", single.to_str().unwrap(), "-q"]);

    let FuseNode { child: fuse, port, edge_config, poses: fused } =
        FuseNode::start(&dir, &rig, &["--stall-timeout-ms", "2000"]);
    // Bad messages first: malformed, another format version, another
    // camera on cam0's key, a grid that does not cover the image. Each is
    // counted and dropped; none stops the fuse node.
    let test = session(port);
    let cam0 = subscribed_publisher(&test, "cam0");
    let table = BlobTable {
        camera: 0,
        cell_size_px: 2,
        width_cells: 160,
        height_cells: 120,
        blobs: vec![],
        capture_t_s: Some(0.0),
        tags: Vec::new(),
    };
    let mut other_version = Observation::of_table(&table, "cam0", (320, 240), 0, 0, 0.0);
    other_version.version = 99;
    let stranger = Observation::of_table(&table, "cam9", (320, 240), 0, 0, 0.0);
    let mut impossible = Observation::of_table(&table, "cam0", (320, 240), 0, 0, 0.0);
    impossible.grid_cells = (16, 12);
    let bad = [b"not a message".to_vec(), encode(&other_version), encode(&stranger)];
    for payload in bad.into_iter().chain([encode(&impossible)]) {
        cam0.put(payload).wait().unwrap();
    }
    let edges = ["cam0", "cam1"].map(|camera| spawn_edge(&rig, camera, &edge_config, &[]));
    for (edge, name) in edges.into_iter().zip(["cam0", "cam1"]) {
        let stderr = finish(edge, name);
        assert!(stderr.contains("published 30 observations"), "{stderr}");
    }
    let stderr = finish(fuse, "fuse");
    assert!(stderr.contains("4 dropped as malformed"), "{stderr}");
    let (single, fused) = (lines(&single), lines(&fused));
    assert_eq!(single.len(), fused.len(), "{stderr}");
    for (a, b) in single.iter().zip(&fused) {
        for field in ["frame", "track", "id", "cameras", "coasting"] {
            assert_eq!(a[field], b[field], "{field}: {a} vs {b}");
        }
        for field in ["x", "y"] {
            let d = (a[field].as_f64().unwrap() - b[field].as_f64().unwrap()).abs();
            assert!(d <= 1e-3, "{field} off by {d} m: {a} vs {b}");
        }
    }
    drop(cam0);
    drop(test);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn printed_tags_travel_from_edge_nodes_to_the_fuse_node() {
    // Two seconds of issue 16's AprilTag seam scene, each camera on an edge
    // node: the tags' corners cross the wire and the fuse node tracks them.
    let dir = temp_dir("net-tags");
    let scene_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/tags_seam.toml");
    let scene = std::fs::read_to_string(&scene_path).unwrap();
    assert!(scene.contains("duration_s = 6.0"));
    let short = dir.join("scene.toml");
    std::fs::write(&short, scene.replace("duration_s = 6.0", "duration_s = 2.0")).unwrap();
    let render = dir.join("render");
    nadir(&[
        "sim",
        short.to_str().unwrap(),
        render.to_str().unwrap(),
        "--calib-noise",
        "--seed",
        "7",
    ]);
    let rig = render.join("rig.json");
    let FuseNode { child: fuse, port, edge_config, poses } =
        FuseNode::start(&dir, &rig, &["--stall-timeout-ms", "2000"]);
    // The edge nodes start once the fuse node listens, so that it has
    // every frame.
    let test = session(port);
    let west = subscribed_publisher(&test, "west");
    let edges = ["west", "east"].map(|camera| spawn_edge(&rig, camera, &edge_config, &[]));
    for (edge, name) in edges.into_iter().zip(["west", "east"]) {
        let stderr = finish(edge, name);
        assert!(stderr.contains("published 30 observations"), "{stderr}");
    }
    finish(fuse, "fuse");
    let truth = nadir::score::read_truth(&render.join("truth.csv")).unwrap();
    // The fuse node numbers its own frame sets: the truth's frame is the
    // line's time at the scene's 15 fps.
    let mut fused = nadir::score::read_poses(&poses).unwrap();
    for line in &mut fused {
        line.frame = (line.t_s * 15.0).round() as u64;
    }
    let result = nadir::score::score(&truth, &fused);
    eprintln!("tags through edge nodes: {result}");
    assert!(result.visible_robot_frames > 100, "{result}");
    assert!(result.recall() >= 0.99, "{result}");
    assert!(result.mean_error_m <= 0.006, "{result}");
    assert_eq!((result.wrong_ids, result.id_switches), (0, 0), "{result}");
    assert!(fused.iter().any(|l| l.code.as_deref() == Some("36h11:0")), "no line of 36h11:0");
    drop(west);
    drop(test);
    std::fs::remove_dir_all(&dir).ok();
}

/// The status messages and pose lines a session receives, with when.
fn listen(
    session: &zenoh::Session,
) -> (Vec<zenoh::pubsub::Subscriber<()>>, crossbeam_channel::Receiver<(String, String)>) {
    subscribe_poses(session, "test", true).unwrap()
}

/// Waits up to `limit` for a status that `wanted` accepts; its arrival.
fn await_status(
    received: &crossbeam_channel::Receiver<(String, String)>,
    limit: Duration,
    mut wanted: impl FnMut(&Status) -> bool,
) -> Option<Instant> {
    let until = Instant::now() + limit;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        let Ok((key, text)) = received.recv_timeout(left) else { break };
        if key.ends_with("/status") && wanted(&serde_json::from_str(&text).unwrap()) {
            return Some(Instant::now());
        }
    }
    None
}

fn camera_up(status: &Status, camera: &str) -> bool {
    status.cameras.iter().any(|c| c.name == camera && c.up)
}

#[test]
fn an_edge_node_that_dies_is_reported_down_within_a_second_and_taken_back() {
    let (dir, rig) = example_copy("net-kill");
    let FuseNode { child: fuse, port, edge_config, poses: fused } =
        FuseNode::start(&dir, &rig, &[]);
    let edge =
        |camera: &str| spawn_edge(&rig, camera, &edge_config, &["--loop", "--clock", "wall"]);
    let test = session(port);
    let (_subscribers, received) = listen(&test);
    let mut edge0 = edge("cam0");
    let mut edge1 = edge("cam1");
    let both_up = |s: &Status| camera_up(s, "cam0") && camera_up(s, "cam1");
    assert!(await_status(&received, Duration::from_secs(20), both_up).is_some(), "never both up");
    std::thread::sleep(Duration::from_millis(1500));
    edge1.kill().unwrap();
    let killed = Instant::now();
    edge1.wait().unwrap();
    let down = await_status(&received, Duration::from_secs(5), |s| {
        camera_up(s, "cam0") && !camera_up(s, "cam1")
    })
    .expect("cam1 never reported down");
    let after = down - killed;
    eprintln!("cam1 reported down on the status topic {after:?} after its edge node was killed");
    assert!(after < Duration::from_secs(1), "cam1 reported down after {after:?}");
    std::thread::sleep(Duration::from_millis(1500));
    let mut edge1 = edge("cam1");
    assert!(await_status(&received, Duration::from_secs(20), both_up).is_some(), "cam1 not back");
    std::thread::sleep(Duration::from_millis(1000));
    for child in [&mut edge0, &mut edge1] {
        child.kill().unwrap();
        child.wait().unwrap();
    }
    // The fuse node stops on SIGTERM, its lines written.
    let stderr = stop(fuse);
    assert!(stderr.contains("camera \"cam1\" down: its edge node vanished"), "{stderr}");
    let lines = lines(&fused);
    // cam1's robot came back with cam1: lines measured by it after the restart.
    let killed_t = lines
        .iter()
        .filter(|l| l["cameras"].as_array().unwrap().iter().any(|c| c == "cam1"))
        .map(|l| l["t"].as_f64().unwrap())
        .collect::<Vec<_>>();
    let gap = killed_t.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(gap > 1.0, "cam1 measured without a gap: it was never down ({gap} s)");
    // amr-01, seen by cam0 alone, kept its track through it all: a new
    // track only where the looped file starts over (the robot jumps).
    let amr01: Vec<&serde_json::Value> = lines.iter().filter(|l| l["id"] == "amr-01").collect();
    assert!(amr01.len() > 60, "{} lines of amr-01", amr01.len());
    for pair in amr01.windows(2) {
        if pair[0]["track"] != pair[1]["track"] {
            let dx = pair[1]["x"].as_f64().unwrap() - pair[0]["x"].as_f64().unwrap();
            let dy = pair[1]["y"].as_f64().unwrap() - pair[0]["y"].as_f64().unwrap();
            assert!(dx.hypot(dy) > 0.2, "amr-01 changed track without a jump: {pair:?}");
        }
    }
    drop(test);
    std::fs::remove_dir_all(&dir).ok();
}

/// `nadir run --publish` of the example in `dir` at recorded speed, in a
/// loop, configured by `config`.
fn publishing_run(dir: &Path, rig: &Path, config: &Path) -> Child {
    spawn(&[
        "run",
        rig.to_str().unwrap(),
        "--out",
        dir.join("poses.jsonl").to_str().unwrap(),
        "--publish",
        "--site",
        "test",
        "--zenoh-config",
        config.to_str().unwrap(),
        "--realtime",
        "--loop",
        "-q",
    ])
}

/// What each of `configs`' subscribers receives within `wait`, side by side.
fn poses_received_by(configs: Vec<PathBuf>, wait: f64) -> Vec<Vec<String>> {
    let subscribers: Vec<_> = configs
        .into_iter()
        .map(|config| std::thread::spawn(move || poses_received(&config, wait)))
        .collect();
    subscribers.into_iter().map(|s| s.join().unwrap()).collect()
}

/// Stops a run with SIGTERM; its stderr, once it has exited with 143.
fn stop(run: Child) -> String {
    let pid = run.id().to_string();
    std::process::Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    let output = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(output.status.code(), Some(143), "{stderr}");
    stderr
}

/// Pose lines a subscriber configured as `config` receives within `wait`.
fn poses_received(config: &Path, wait: f64) -> Vec<String> {
    let output = nadir_command(&[
        "subscribe",
        "--site",
        "test",
        "--zenoh-config",
        config.to_str().unwrap(),
        "--timeout",
        &wait.to_string(),
    ])
    .output()
    .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    String::from_utf8_lossy(&output.stdout).lines().map(str::to_string).collect()
}

#[test]
fn only_subscribers_with_the_right_credentials_receive_the_poses() {
    let (dir, rig) = example_copy("net-auth");
    let port = free_port();
    let users = dir.join("users.txt");
    std::fs::write(&users, "robot:right-password\nintruder:its-own-password\n").unwrap();
    // The publisher: password login required, and only "robot" may
    // receive (access control, the default deny).
    let acl = r#"access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [{ id: "poses", permission: "allow", flows: ["egress", "ingress"],
              messages: ["put", "declare_subscriber", "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
              key_exprs: ["nadir/**"] }],
    subjects: [{ id: "robots", usernames: ["robot"] }],
    policies: [{ rules: ["poses"], subjects: ["robots"] }],
  },"#;
    let auth = |user: &str, password: &str, dictionary: Option<&Path>| {
        let dictionary =
            dictionary.map_or(String::new(), |d| format!(", dictionary_file: \"{}\"", d.display()));
        format!("transport: {{ auth: {{ usrpwd: {{ user: \"{user}\", password: \"{password}\"{dictionary} }} }} }},")
    };
    let publisher = zenoh_config(
        &dir,
        "publisher",
        Some(port),
        None,
        &format!("{}\n  {acl}", auth("nadir", "publisher-password", Some(&users))),
    );
    let config = |name: &str, user: &str, password: &str| {
        zenoh_config(&dir, name, None, Some(port), &auth(user, password, None))
    };
    let (right, wrong, denied) = (
        config("right", "robot", "right-password"),
        config("wrong", "robot", "not-the-password"),
        config("denied", "intruder", "its-own-password"),
    );
    let run = publishing_run(&dir, &rig, &publisher);
    let received = poses_received_by([right, wrong, denied].into(), 4.0);
    let stderr = stop(run);
    assert!(
        received[0].len() > 30,
        "the right credentials got {} lines: {stderr}",
        received[0].len()
    );
    let line: serde_json::Value = serde_json::from_str(&received[0][0]).unwrap();
    assert!(line["id"].is_string() && line["x"].is_f64(), "{line}");
    assert!(received[1].is_empty(), "a wrong password got {} lines", received[1].len());
    assert!(received[2].is_empty(), "a denied user got {} lines", received[2].len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn clients_of_a_router_receive_the_poses_through_it() {
    // The router is a zenoh session of the test in router mode (as zenohd
    // runs); nadir and the subscriber are its clients, as the README's
    // router example configures them.
    let (dir, rig) = example_copy("net-router");
    let port = free_port();
    let router = open_session(&NetOptions {
        site: "test".into(),
        config_file: None,
        overrides: vec![
            ("mode".into(), "\"router\"".into()),
            ("scouting/multicast/enabled".into(), "false".into()),
            ("listen/endpoints".into(), format!("[\"tcp/127.0.0.1:{port}\"]")),
        ],
    })
    .unwrap();
    let client = |name: &str| {
        let config = zenoh_config(&dir, name, None, Some(port), "");
        let text = std::fs::read_to_string(&config).unwrap();
        std::fs::write(&config, text.replace("mode: \"peer\"", "mode: \"client\"")).unwrap();
        config
    };
    let (publisher, subscriber) = (client("publisher"), client("subscriber"));
    let run = publishing_run(&dir, &rig, &publisher);
    let received = poses_received(&subscriber, 4.0);
    stop(run);
    assert!(received.len() > 30, "{} lines through the router", received.len());
    drop(router);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_python_example_prints_the_poses_of_a_publishing_run() {
    let venv = std::env::temp_dir().join("nadir-e2e-python-zenoh");
    let python = venv.join("bin/python");
    if !python.exists() {
        let made = std::process::Command::new("python3")
            .args(["-m", "venv", venv.to_str().unwrap()])
            .output()
            .is_ok_and(|o| o.status.success())
            && std::process::Command::new(venv.join("bin/pip"))
                .args(["install", "--quiet", "eclipse-zenoh==1.10.2"])
                .output()
                .is_ok_and(|o| o.status.success());
        if !made {
            let _ = std::fs::remove_dir_all(&venv);
            eprintln!("SKIPPED: eclipse-zenoh 1.10.2 could not be installed from PyPI (python3 -m venv, pip)");
            return;
        }
    }
    let (dir, rig) = example_copy("net-python");
    let port = free_port();
    let publisher = zenoh_config(&dir, "publisher", Some(port), None, "");
    // A client (the mode of a site with routers), connected to the run.
    let subscriber = zenoh_config(&dir, "subscriber", None, Some(port), "");
    let text =
        std::fs::read_to_string(&subscriber).unwrap().replace("mode: \"peer\"", "mode: \"client\"");
    std::fs::write(&subscriber, text).unwrap();
    let run = publishing_run(&dir, &rig, &publisher);
    // A client gives up if nothing listens yet: it starts once the run does.
    let until = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < until, "the run never listened on {port}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/subscribe.py");
    let mut python = std::process::Command::new(python)
        .arg(script)
        .args([
            "--site",
            "test",
            "--config",
            subscriber.to_str().unwrap(),
            "--count",
            "20",
            "--timeout",
            "30",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = python.stdout.take().unwrap();
    let printed: Vec<String> = BufReader::new(stdout).lines().map_while(Result::ok).collect();
    let mut python_errors = String::new();
    std::io::Read::read_to_string(&mut python.stderr.take().unwrap(), &mut python_errors).unwrap();
    let status = python.wait().unwrap();
    stop(run);
    assert!(status.success(), "the python example failed: {printed:?}\n{python_errors}");
    assert_eq!(printed.len(), 20, "{printed:?}");
    assert!(printed.iter().all(|l| l.contains("amr-0")), "{printed:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs openssl in `dir`.
#[cfg(feature = "tls")]
fn openssl(dir: &Path, args: &[&str]) {
    let output =
        std::process::Command::new("openssl").args(args).current_dir(dir).output().unwrap();
    assert!(
        output.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// A certificate authority `name` and a "localhost" certificate it signs.
#[cfg(feature = "tls")]
fn certificates(dir: &Path, name: &str) {
    let (ca_key, ca) = (format!("{name}-ca.key"), format!("{name}-ca.crt"));
    let (key, request, cert) =
        (format!("{name}.key"), format!("{name}.csr"), format!("{name}.crt"));
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "2",
            "-subj",
            "/CN=nadir test CA",
            "-keyout",
            &ca_key,
            "-out",
            &ca,
        ],
    );
    openssl(
        dir,
        &[
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-subj",
            "/CN=localhost",
            "-keyout",
            &key,
            "-out",
            &request,
        ],
    );
    std::fs::write(dir.join("san.ext"), "subjectAltName=DNS:localhost\n").unwrap();
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &request,
            "-CA",
            &ca,
            "-CAkey",
            &ca_key,
            "-CAcreateserial",
            "-days",
            "2",
            "-extfile",
            "san.ext",
            "-out",
            &cert,
        ],
    );
}

#[cfg(feature = "tls")]
#[test]
fn over_tls_only_a_subscriber_that_trusts_the_certificate_receives_the_poses() {
    let (dir, rig) = example_copy("net-tls");
    certificates(&dir, "site");
    certificates(&dir, "other");
    let port = free_port();
    let file = |name: &str| dir.join(name).display().to_string();
    let config = |name: &str, text: String| {
        let path = dir.join(format!("{name}.json5"));
        std::fs::write(&path, text).unwrap();
        path
    };
    let publisher = config(
        "publisher",
        format!(
            "{{ mode: \"peer\", scouting: {{ multicast: {{ enabled: false }} }}, listen: {{ endpoints: [\"tls/localhost:{port}\"] }},\n  transport: {{ link: {{ tls: {{ listen_private_key: \"{}\", listen_certificate: \"{}\" }} }} }} }}",
            file("site.key"),
            file("site.crt")
        ),
    );
    let subscriber = |name: &str, ca: &str| {
        config(
            name,
            format!(
                "{{ mode: \"peer\", scouting: {{ multicast: {{ enabled: false }} }}, connect: {{ endpoints: [\"tls/localhost:{port}\"] }},\n  transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}",
                file(ca)
            ),
        )
    };
    let (trusting, other) =
        (subscriber("trusting", "site-ca.crt"), subscriber("other", "other-ca.crt"));
    let run = publishing_run(&dir, &rig, &publisher);
    let received = poses_received_by([trusting, other].into(), 4.0);
    let stderr = stop(run);
    assert!(
        received[0].len() > 30,
        "the trusting subscriber got {} lines: {stderr}",
        received[0].len()
    );
    assert!(received[1].is_empty(), "a subscriber of another CA got {} lines", received[1].len());
    std::fs::remove_dir_all(&dir).ok();
}
