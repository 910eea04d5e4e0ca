//! `nadir run` on live RTSP cameras: a small RTSP server on 127.0.0.1
//! (RFC 2326 over TCP, RTP/H.264 per RFC 6184, interleaved on the RTSP
//! connection) serves the example's videos in real time, looping, as an IP
//! camera would. It can drop the connection or fall silent after some
//! frames, to show reconnection, read timeouts and stop requests.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ffmpeg_next as ffmpeg;

use crate::util::{copy_dir, example_dir, nadir_command, temp_dir};

/// An H.264 clip as NAL units per frame (decode order, with each frame's
/// presentation time in seconds), with its parameter sets.
struct Clip {
    sps: Vec<u8>,
    pps: Vec<u8>,
    frames: Vec<(f64, Vec<Vec<u8>>)>,
    fps: f64,
}

/// Reads an MP4's H.264 packets (length-prefixed NAL units, avcC extradata).
fn load_clip(path: &Path) -> Clip {
    ffmpeg::init().unwrap();
    let mut input = ffmpeg::format::input(path).unwrap();
    let stream = input.streams().best(ffmpeg::media::Type::Video).unwrap();
    let index = stream.index();
    let fps = f64::from(stream.avg_frame_rate());
    let time_base = f64::from(stream.time_base());
    // SAFETY: the parameters and their extradata live as long as `input`.
    let avcc = unsafe {
        let parameters = stream.parameters();
        let raw = *parameters.as_ptr();
        std::slice::from_raw_parts(raw.extradata, raw.extradata_size as usize).to_vec()
    };
    assert_eq!(avcc[0], 1, "avcC extradata");
    let length_size = usize::from(avcc[4] & 3) + 1;
    let sps_len = usize::from(u16::from_be_bytes([avcc[6], avcc[7]]));
    let sps = avcc[8..8 + sps_len].to_vec();
    let at = 8 + sps_len + 1;
    let pps_len = usize::from(u16::from_be_bytes([avcc[at], avcc[at + 1]]));
    let pps = avcc[at + 2..at + 2 + pps_len].to_vec();
    let mut frames = Vec::new();
    for (stream, packet) in input.packets() {
        if stream.index() != index {
            continue;
        }
        let mut data = packet.data().unwrap();
        let mut nals = Vec::new();
        while data.len() > length_size {
            let len = data[..length_size].iter().fold(0usize, |n, &b| n << 8 | usize::from(b));
            nals.push(data[length_size..length_size + len].to_vec());
            data = &data[length_size + len..];
        }
        frames.push((packet.pts().unwrap() as f64 * time_base, nals));
    }
    Clip { sps, pps, frames, fps }
}

/// What a served camera does on each connection.
#[derive(Clone, Copy)]
pub(crate) enum Behaviour {
    /// Streams until the client leaves.
    Steady,
    /// Closes the connection after this many frames.
    DropAfter(usize),
    /// Sends nothing more after this many frames, keeping the connection open.
    FallSilentAfter(usize),
}

/// An RTSP server on 127.0.0.1 serving `rtsp://127.0.0.1:PORT/<name>`.
pub(crate) struct RtspServer {
    port: u16,
    connections: Arc<Vec<(String, AtomicUsize)>>,
    stop: Arc<AtomicBool>,
    /// (camera, when) each time a camera fell silent.
    silences: Arc<std::sync::Mutex<Vec<(String, Instant)>>>,
}

impl RtspServer {
    /// Serves each (name, clip, behaviour) on its own path.
    fn start(cameras: Vec<(String, Clip, Behaviour)>) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let port = listener.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let connections: Arc<Vec<(String, AtomicUsize)>> = Arc::new(
            cameras.iter().map(|(name, ..)| (name.clone(), AtomicUsize::new(0))).collect(),
        );
        let cameras: Arc<Vec<(String, Clip, Behaviour)>> = Arc::new(cameras);
        let silences = Arc::new(std::sync::Mutex::new(Vec::new()));
        let (accept_stop, accept_connections) = (stop.clone(), connections.clone());
        let accept_silences = silences.clone();
        std::thread::spawn(move || {
            while !accept_stop.load(Ordering::Relaxed) {
                match listener.accept() {
                    Ok((socket, _)) => {
                        let (cameras, connections, stop) =
                            (cameras.clone(), accept_connections.clone(), accept_stop.clone());
                        let silences = accept_silences.clone();
                        std::thread::spawn(move || {
                            serve(socket, &cameras, &connections, &stop, &silences);
                        });
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(10)),
                }
            }
        });
        Self { port, connections, stop, silences }
    }

    /// When `name` first fell silent, if it has.
    pub(crate) fn silent_since(&self, name: &str) -> Option<Instant> {
        let silences = self.silences.lock().unwrap();
        silences.iter().find(|(n, _)| n == name).map(|(_, at)| *at)
    }

    fn url(&self, name: &str) -> String {
        format!("rtsp://127.0.0.1:{}/{name}", self.port)
    }

    /// Sessions that reached PLAY on `name`.
    fn plays(&self, name: &str) -> usize {
        let (_, count) = self.connections.iter().find(|(n, _)| n == name).unwrap();
        count.load(Ordering::Relaxed)
    }
}

impl Drop for RtspServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// One RTSP request: method, URL, CSeq.
fn read_request(reader: &mut BufReader<TcpStream>) -> Option<(String, String, String)> {
    let mut first = String::new();
    loop {
        first.clear();
        if reader.read_line(&mut first).ok()? == 0 {
            return None;
        }
        if !first.trim().is_empty() {
            break;
        }
    }
    let mut parts = first.split_whitespace();
    let (method, url) = (parts.next()?.to_string(), parts.next()?.to_string());
    let mut cseq = String::from("0");
    let mut content_length = 0;
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line).ok()? == 0 {
            return None;
        }
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((key, value)) = line.split_once(':') {
            match key.trim().to_ascii_lowercase().as_str() {
                "cseq" => cseq = value.trim().to_string(),
                "content-length" => content_length = value.trim().parse().unwrap_or(0),
                _ => {}
            }
        }
    }
    let mut body = vec![0; content_length];
    reader.read_exact(&mut body).ok()?;
    Some((method, url, cseq))
}

fn base64(bytes: &[u8]) -> String {
    const TABLE: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let n = chunk.iter().enumerate().fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(char::from(TABLE[(n >> (18 - 6 * i) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Serves one client connection: the RTSP handshake, then RTP in real time.
fn serve(
    socket: TcpStream,
    cameras: &[(String, Clip, Behaviour)],
    connections: &[(String, AtomicUsize)],
    stop: &AtomicBool,
    silences: &std::sync::Mutex<Vec<(String, Instant)>>,
) {
    let mut reader = BufReader::new(socket.try_clone().unwrap());
    let mut writer = socket;
    let mut camera = None;
    while let Some((method, url, cseq)) = read_request(&mut reader) {
        let name = url.rsplit('/').find(|part| !part.is_empty() && *part != "track1");
        let found = name.and_then(|name| cameras.iter().position(|(n, ..)| n == name));
        camera = camera.or(found);
        let Some(index) = camera else {
            let _ = write!(writer, "RTSP/1.0 404 Not Found\r\nCSeq: {cseq}\r\n\r\n");
            return;
        };
        let (name, clip, _) = &cameras[index];
        let reply = match method.as_str() {
            "OPTIONS" => "Public: OPTIONS, DESCRIBE, SETUP, PLAY, TEARDOWN\r\n\r\n".to_string(),
            "DESCRIBE" => {
                let sdp = format!(
                    "v=0\r\no=- 0 0 IN IP4 127.0.0.1\r\ns={name}\r\nc=IN IP4 0.0.0.0\r\nt=0 0\r\n\
                     m=video 0 RTP/AVP 96\r\na=rtpmap:96 H264/90000\r\n\
                     a=fmtp:96 packetization-mode=1;sprop-parameter-sets={},{}\r\n\
                     a=framerate:{}\r\na=control:track1\r\n",
                    base64(&clip.sps),
                    base64(&clip.pps),
                    clip.fps
                );
                format!(
                    "Content-Base: {}/\r\nContent-Type: application/sdp\r\nContent-Length: {}\r\n\r\n{sdp}",
                    url.trim_end_matches('/'),
                    sdp.len()
                )
            }
            "SETUP" => {
                "Transport: RTP/AVP/TCP;unicast;interleaved=0-1\r\nSession: 4242\r\n\r\n".into()
            }
            "PLAY" => "Session: 4242\r\nRange: npt=0.000-\r\n\r\n".into(),
            _ => "\r\n".into(),
        };
        if write!(writer, "RTSP/1.0 200 OK\r\nCSeq: {cseq}\r\n{reply}").is_err() {
            return;
        }
        if method == "PLAY" {
            connections[index].1.fetch_add(1, Ordering::Relaxed);
            // The client's later requests and RTCP reports are read and
            // ignored, until it hangs up.
            let gone = Arc::new(AtomicBool::new(false));
            let reader_gone = gone.clone();
            std::thread::spawn(move || {
                let mut sink = [0u8; 4096];
                while matches!(reader.read(&mut sink), Ok(n) if n > 0) {}
                reader_gone.store(true, Ordering::Relaxed);
            });
            let fell_silent = || silences.lock().unwrap().push((name.clone(), Instant::now()));
            stream_rtp(&mut writer, clip, cameras[index].2, stop, &gone, &fell_silent);
            return;
        }
    }
}

/// RTP packets of the clip, looping, paced at its frame rate, interleaved
/// on channel 0.
fn stream_rtp(
    socket: &mut TcpStream,
    clip: &Clip,
    behaviour: Behaviour,
    stop: &AtomicBool,
    client_gone: &AtomicBool,
    fell_silent: &dyn Fn(),
) {
    const MAX_PAYLOAD: usize = 1400;
    let started = Instant::now();
    let mut sequence: u16 = 0;
    let mut send = |socket: &mut TcpStream, timestamp: u32, marker: bool, payload: &[u8]| {
        let mut packet = Vec::with_capacity(16 + payload.len());
        packet.extend_from_slice(&[b'$', 0]);
        packet.extend_from_slice(&((12 + payload.len()) as u16).to_be_bytes());
        packet.extend_from_slice(&[0x80, 96 | if marker { 0x80 } else { 0 }]);
        packet.extend_from_slice(&sequence.to_be_bytes());
        packet.extend_from_slice(&timestamp.to_be_bytes());
        packet.extend_from_slice(&0x6e61_6469u32.to_be_bytes());
        packet.extend_from_slice(payload);
        sequence = sequence.wrapping_add(1);
        socket.write_all(&packet)
    };
    for k in 0.. {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        match behaviour {
            Behaviour::DropAfter(n) if k >= n => {
                let _ = socket.shutdown(Shutdown::Both);
                return;
            }
            Behaviour::FallSilentAfter(n) if k >= n => {
                fell_silent();
                // Silent, connection held open, until the client leaves.
                while !stop.load(Ordering::Relaxed) && !client_gone.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                return;
            }
            _ => {}
        }
        let due = started + Duration::from_secs_f64(k as f64 / clip.fps);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        // RTP carries presentation time (frames go out in decode order);
        // each loop of the clip continues the clock.
        let (pts_s, nals) = &clip.frames[k % clip.frames.len()];
        let loop_s = (k / clip.frames.len()) as f64 * clip.frames.len() as f64 / clip.fps;
        let timestamp = ((loop_s + pts_s) * 90_000.0).round() as u32;
        for (i, nal) in nals.iter().enumerate() {
            let last = i + 1 == nals.len();
            let sent = if nal.len() <= MAX_PAYLOAD {
                send(socket, timestamp, last, nal)
            } else {
                // FU-A fragments: indicator (NRI, type 28), header (S/E, type).
                let (indicator, kind) = (nal[0] & 0x60 | 28, nal[0] & 0x1f);
                let chunks: Vec<&[u8]> = nal[1..].chunks(MAX_PAYLOAD).collect();
                let mut result = Ok(());
                for (j, chunk) in chunks.iter().enumerate() {
                    let start = if j == 0 { 0x80 } else { 0 };
                    let end = if j + 1 == chunks.len() { 0x40 } else { 0 };
                    let mut payload = vec![indicator, start | end | kind];
                    payload.extend_from_slice(chunk);
                    result = send(socket, timestamp, last && end != 0, &payload);
                    if result.is_err() {
                        break;
                    }
                }
                result
            };
            if sent.is_err() {
                return;
            }
        }
    }
}

/// The example scene with both cameras served over RTSP; (folder, rig, server).
pub(crate) fn example_over_rtsp(
    name: &str,
    behaviours: [Behaviour; 2],
) -> (std::path::PathBuf, RtspServer) {
    let dir = temp_dir(name);
    copy_dir(&example_dir(), &dir);
    let cameras = ["cam0", "cam1"]
        .into_iter()
        .zip(behaviours)
        .map(|(cam, behaviour)| {
            (cam.to_string(), load_clip(&dir.join(format!("{cam}.mp4"))), behaviour)
        })
        .collect();
    let server = RtspServer::start(cameras);
    let mut rig = std::fs::read_to_string(dir.join("rig.json")).unwrap();
    for cam in ["cam0", "cam1"] {
        rig = rig.replace(&format!("\"{cam}.mp4\""), &format!("\"{}\"", server.url(cam)));
    }
    std::fs::write(dir.join("rig.json"), rig).unwrap();
    (dir, server)
}

/// Starts `nadir run` on the folder's rig, waits until `ready` (log so far,
/// whole pose lines), then Ctrl-C; waits
/// at most `deadline` for it to end. Returns (exit code, stderr, poses).
fn run_then_interrupt(
    dir: &Path,
    extra: &[&str],
    ready: impl Fn(&str, &[serde_json::Value]) -> bool,
    deadline: Duration,
) -> (Option<i32>, String, Vec<serde_json::Value>) {
    let poses = dir.join("poses.jsonl");
    let rig = dir.join("rig.json");
    let mut args = vec!["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    let mut child = nadir_command(&args)
        .env("RUST_LOG", "info")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let log = Arc::new(std::sync::Mutex::new(String::new()));
    let collected = {
        let log = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let mut log = log.lock().unwrap();
                log.push_str(&line);
                log.push('\n');
            }
        })
    };
    // Driven by what the run has done, not by the clock: a loaded machine
    // only makes the wait longer (bounded, generously, against a hang).
    let read_lines = || -> Vec<serde_json::Value> {
        let text = std::fs::read_to_string(&poses).unwrap_or_default();
        // The last line may still be being written: only whole ones count.
        text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
    };
    let waiting = Instant::now();
    while !ready(&log.lock().unwrap(), &read_lines()) {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("nadir run ended ({status}) before it was ready:\n{}", log.lock().unwrap());
        }
        if waiting.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("not ready in 120 s:\n{}", log.lock().unwrap());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let interrupted = Instant::now();
    assert!(std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if interrupted.elapsed() > deadline {
            let _ = child.kill();
            panic!("nadir run did not end within {deadline:?} of Ctrl-C");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    collected.join().unwrap();
    let stderr = log.lock().unwrap().clone();
    let text = std::fs::read_to_string(&poses).unwrap_or_default();
    // Every line is whole: the stop drained and flushed.
    let lines = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    (status.code(), stderr, lines)
}

fn seen_by(lines: &[serde_json::Value], robot: &str, camera: &str) -> usize {
    lines
        .iter()
        .filter(|l| {
            l["id"] == robot && l["cameras"].as_array().unwrap().iter().any(|c| c == camera)
        })
        .count()
}

#[test]
fn rtsp_cameras_are_tracked_and_a_dropped_connection_is_reconnected() {
    // cam1 hangs up after 12 frames (0.8 s) on every connection.
    let (dir, server) =
        example_over_rtsp("rtsp-drop", [Behaviour::Steady, Behaviour::DropAfter(30)]);
    // Ready once cam1 was connected again and both robots have lines
    // enough (at real time that is some 4 s).
    let ready = |_: &str, lines: &[serde_json::Value]| {
        server.plays("cam1") >= 2
            && seen_by(lines, "amr-01", "cam0") >= 30
            && seen_by(lines, "amr-02", "cam1") >= 15
    };
    let (code, stderr, lines) = run_then_interrupt(&dir, &[], ready, Duration::from_secs(10));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("interrupted (SIGINT)"), "{stderr}");
    assert!(stderr.contains("reconnecting"), "{stderr}");
    assert_eq!(server.plays("cam0"), 1, "{stderr}");
    assert!(server.plays("cam1") >= 2, "{} plays: {stderr}", server.plays("cam1"));
    // 4 s at 15 fps: tens of frame sets, both robots, each through its camera.
    assert!(seen_by(&lines, "amr-01", "cam0") >= 30, "{stderr}");
    assert!(seen_by(&lines, "amr-02", "cam1") >= 15, "{stderr}");
    let times: Vec<f64> = lines.iter().map(|l| l["t"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_silent_rtsp_camera_times_out_and_reconnects_while_the_others_go_on() {
    // cam1 falls silent after 25 frames (1.7 s, some 0.8 s after the
    // connection's probe), holding its connection open; a read timeout of
    // 0.7 s must find it out and connect again.
    let (dir, server) =
        example_over_rtsp("rtsp-silent", [Behaviour::Steady, Behaviour::FallSilentAfter(25)]);
    let extra = ["--network-timeout-ms", "700"];
    let ready = |log: &str, lines: &[serde_json::Value]| {
        server.plays("cam1") >= 2
            && log.contains("timed out")
            && lines.iter().filter(|l| l["id"] == "amr-01").count() >= 30
    };
    let (code, stderr, lines) = run_then_interrupt(&dir, &extra, ready, Duration::from_secs(10));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(server.plays("cam1") >= 2, "{} plays: {stderr}", server.plays("cam1"));
    assert!(stderr.contains("stalled"), "{stderr}");
    assert!(stderr.contains("timed out"), "{stderr}");
    assert!(
        seen_by(&lines, "amr-02", "cam1") >= 5,
        "cam1 streamed before it fell silent: {stderr}"
    );
    // cam0 was not held up: had it waited for cam1's time-out (0.7 s) and
    // reconnection (0.25 s back-off, then the 0.8 s to a first frame),
    // amr-01's lines would have a gap of 1.7 s or more. The bound leaves a
    // loaded machine's scheduling room above the 0.5 s stall bound.
    let times: Vec<f64> =
        lines.iter().filter(|l| l["id"] == "amr-01").map(|l| l["t"].as_f64().unwrap()).collect();
    assert!(times.len() >= 30, "{stderr}");
    let worst = times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(worst < 1.2, "longest gap {worst} s: {times:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_ends_a_run_whose_camera_is_silent_without_waiting_out_the_timeout() {
    // The read timeout is a minute; the stop must break off cam0's read
    // and cam1's opening (it falls silent while its stream is probed).
    let (dir, _server) = example_over_rtsp(
        "rtsp-stop",
        [Behaviour::FallSilentAfter(20), Behaviour::FallSilentAfter(3)],
    );
    let extra = ["--network-timeout-ms", "60000"];
    // Ready once amr-01 has lines: cam0 then streams (or has fallen silent)
    // and cam1 is still being probed, silent.
    let ready = |_: &str, lines: &[serde_json::Value]| lines.iter().any(|l| l["id"] == "amr-01");
    let (code, stderr, lines) = run_then_interrupt(&dir, &extra, ready, Duration::from_secs(10));
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("interrupted (SIGINT)"), "{stderr}");
    assert!(lines.iter().any(|l| l["id"] == "amr-01"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
