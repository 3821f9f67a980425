//! The live ROS 2 node against an independent DDS implementation: Eclipse Cyclone DDS's Python
//! binding (tests/support/dds_peer.py, in the venv `make setup` builds) plays a recording as a
//! robot would send it, injects bad messages, and records what `depthfuse ros` publishes. The
//! depth must equal `complete --bag` on the same frames; the stamps, frames and encodings must be
//! the camera's; bad messages must be skipped and counted, and the node must end cleanly on
//! SIGINT. Speed is measured by `depthfuse bench ros`, not here.

use depthfuse::core::robot::bag::{read_topic, synthetic_topics, write_synthetic};
use depthfuse::core::robot::ros::{self, TfTree};
use depthfuse::core::synth::{SceneKind, SynthConfig};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const W: usize = 320;
const H: usize = 240;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A DDS domain of this test run's own, so parallel runs do not hear each other.
fn domain(offset: u32) -> String {
    (100 + (std::process::id() * 7 + offset) % 120).to_string()
}

/// A synthetic recording (camera at 30 Hz, LIDAR at 15 Hz, /tf_static) and the laser's pose in
/// the camera's optical frame from its tf, written as the YAML that `--transform` reads.
fn recording(dir: &Path, seconds: f64) -> (PathBuf, PathBuf) {
    let cfg = SynthConfig::new(SceneKind::Indoor, W, H, 11);
    let bag = dir.join("rec.mcap");
    write_synthetic(&cfg, seconds, 15.0, &bag).unwrap();
    let mut tf = TfTree::default();
    for m in read_topic(&bag, synthetic_topics::TF_STATIC).unwrap() {
        ros::decode_tf_message(&m.data)
            .unwrap()
            .iter()
            .for_each(|t| tf.add(t));
    }
    let t = tf
        .lookup(
            synthetic_topics::OPTICAL_FRAME,
            synthetic_topics::LASER_FRAME,
        )
        .expect("the synthetic bag's mounts connect the laser to the camera");
    let yaml = dir.join("laser_to_camera.yaml");
    let [x, y, z] = t.translation;
    let [qx, qy, qz, qw] = t.rotation;
    std::fs::write(
        &yaml,
        format!("translation: [{x}, {y}, {z}]\nrotation: [{qx}, {qy}, {qz}, {qw}]\n"),
    )
    .unwrap();
    (bag, yaml)
}

/// Starts `depthfuse ros ARGS` in `domain`, on every interface or (`localhost`) on the
/// loopback one only.
fn node(dir: &Path, domain: &str, localhost: bool, args: &[&str]) -> Child {
    let range = if localhost { "LOCALHOST" } else { "SUBNET" };
    Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .arg("ros")
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", range)
        .env_remove("ROS_LOCALHOST_ONLY")
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// Runs the Cyclone DDS peer to the end; returns its output folder.
fn peer(dir: &Path, domain: &str, bag: &Path, args: &[&str]) -> PathBuf {
    let python = root().join(".venv/bin/python");
    let out = dir.join("peer");
    let run = Command::new(&python)
        .arg(root().join("tests/support/dds_peer.py"))
        .arg("--bag")
        .arg(bag)
        .arg("--out")
        .arg(&out)
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (run `make setup`)", python.display()));
    eprintln!(
        "--- peer stdout\n{}--- peer stderr\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        run.status.success(),
        "dds_peer.py failed (cyclonedds comes from `make setup`)"
    );
    out
}

/// Sends `signal` (SIGINT or SIGTERM) and waits for the node to end; returns its stdout and
/// stderr and how long it took.
fn interrupt(mut child: Child, signal: i32) -> (String, String, Duration) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, signal);
    }
    let asked = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if asked.elapsed() > Duration::from_secs(30) {
            child.kill().ok();
            panic!("the node did not end within 30 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = asked.elapsed();
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    );
    eprintln!("--- node stdout\n{stdout}--- node stderr\n{stderr}");
    assert!(status.success(), "the node failed: {status}");
    assert!(!stderr.contains("panicked"), "a panic");
    (stdout, stderr, took)
}

fn jsonl(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn stamp_of(v: &Value) -> (i64, u64) {
    (
        v["stamp_sec"].as_i64().unwrap(),
        v["stamp_nanosec"].as_u64().unwrap(),
    )
}

/// `complete --bag`'s depth per image stamp.
fn reference(dir: &Path, bag: &Path) -> HashMap<(i64, u64), Vec<f32>> {
    let out = dir.join("ref.mcap");
    let run = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .args([
            "complete",
            "--checkpoint",
            "indoor",
            "--precision",
            "fp32",
            "--bag",
        ])
        .arg(bag)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "complete --bag: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    read_topic(&out, "/depthfuse/depth")
        .unwrap()
        .iter()
        .map(|m| {
            let img = ros::decode_image(&m.data).unwrap();
            let key = (
                i64::from(img.header.stamp.sec),
                u64::from(img.header.stamp.nanosec),
            );
            (key, img.to_depth().unwrap().data().to_vec())
        })
        .collect()
}

fn f32s(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

#[test]
fn on_loopback_the_node_publishes_what_complete_bag_computes_and_survives_bad_messages() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (bag, transform) = recording(dir, 1.5);
    let reference = reference(dir, &bag);
    assert!(
        reference.len() >= 40,
        "{} reference frames",
        reference.len()
    );

    let domain = domain(0);
    // On loopback: best effort there loses nothing in practice, and a lost scan would change
    // a pair (the other test runs on every interface).
    let child = node(
        dir,
        &domain,
        true,
        &[
            "--checkpoint",
            "indoor",
            "--precision",
            "fp32",
            "--image-topic",
            "/camera/image_raw",
            "--camera-info-topic",
            "/camera/camera_info",
            "--scan-topic",
            "/scan",
            "--transform",
            transform.to_str().unwrap(),
            "--summary",
            "summary.json",
        ],
    );
    // Half speed (15 Hz), twice (time jumps back between the two), with bad messages.
    let out = peer(
        dir,
        &domain,
        &bag,
        &[
            "--speed",
            "0.5",
            "--repeat",
            "2",
            "--inject-bad",
            "--localhost",
        ],
    );
    let (stdout, stderr, took) = interrupt(child, libc::SIGINT);
    assert!(stdout.contains("ros: stopped after"), "{stdout}");
    assert!(stderr.contains("(this host only)"), "{stderr}");
    // Idle by now, it ends as soon as it looks (every 50 ms); 2 s leaves room for a loaded host.
    assert!(
        took < Duration::from_secs(2),
        "{} ms after SIGINT",
        took.as_millis()
    );

    let played = jsonl(&out.join("played.jsonl"));
    let received = jsonl(&out.join("received.jsonl"));
    let injected: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("injected.json")).unwrap()).unwrap();
    let bad_stamps: Vec<(i64, u64)> = injected.iter().map(stamp_of).collect();
    let images_played = played.iter().filter(|p| p["kind"] == "image").count() as u64;

    // What the node counted: the images in, frames completed, and each kind of bad message
    // skipped with its reason.
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let counts = &summary["counts"];
    // Best effort may lose a datagram on a loaded host; on one host it rarely does.
    let images_in = counts["images"].as_u64().unwrap();
    assert!(
        images_in <= images_played && images_in * 20 >= images_played * 19,
        "{summary}"
    );
    let skipped = |kind: &str| counts["skipped"][kind].as_u64().unwrap_or(0);
    assert!(
        skipped("image") >= 2,
        "unknown encoding and short data: {summary}"
    );
    assert!(
        skipped("camera_info") >= 1,
        "a CameraInfo of another size: {summary}"
    );
    assert!(skipped("scan") >= 1, "a scan without returns: {summary}");
    let first = &summary["first_skip"];
    assert!(
        first["image"]
            .as_str()
            .unwrap()
            .contains("/camera/image_raw"),
        "{summary}"
    );
    assert!(
        first["camera_info"]
            .as_str()
            .unwrap()
            .contains("CameraInfo"),
        "{summary}"
    );
    assert!(stderr.contains("skipped"), "skips are logged");
    let completed = counts["completed"].as_u64().unwrap();
    // In the ROS 2 graph: the node announced itself on ros_discovery_info (as `ros2 node list`
    // reads it) with its three readers (camera, CameraInfo, scan; tf not, as --transform
    // stands in) and four writers.
    let peer_summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let nodes = peer_summary["ros_nodes"].as_array().unwrap();
    let node = nodes
        .iter()
        .find(|n| n["name"] == "depthfuse")
        .unwrap_or_else(|| panic!("no node depthfuse on ros_discovery_info: {nodes:?}"));
    assert_eq!(node["namespace"], "/");
    assert_eq!(
        (node["readers"].as_u64(), node["writers"].as_u64()),
        (Some(3), Some(4))
    );
    assert!(completed >= 10, "{summary}");

    // Every published depth: the camera's stamp and frame, 32FC1 at its size, never a bad
    // message's frame, and the depth of `complete --bag` on the same frame to 1 mm.
    let depth: Vec<&Value> = received
        .iter()
        .filter(|r| r["topic"] == "/depthfuse/depth")
        .collect();
    assert_eq!(
        depth.len() as u64,
        completed,
        "every completed frame arrives"
    );
    for r in &depth {
        let stamp = stamp_of(r);
        assert!(
            !bad_stamps.contains(&stamp),
            "a bad message's frame was published"
        );
        assert_eq!(r["frame_id"], synthetic_topics::OPTICAL_FRAME);
        assert_eq!(r["encoding"], "32FC1");
        assert_eq!(
            (r["width"].as_u64(), r["height"].as_u64()),
            (Some(W as u64), Some(H as u64))
        );
        let want = reference
            .get(&stamp)
            .unwrap_or_else(|| panic!("{stamp:?}: not a frame of the recording"));
        let got = f32s(&out.join(r["file"].as_str().unwrap()));
        assert_eq!(got.len(), W * H);
        let worst = got
            .iter()
            .zip(want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-3,
            "{stamp:?}: the node's depth is {worst} m from complete --bag's"
        );
    }
    // Both plays were completed: time went back and the node went on, so some frame was
    // published twice.
    let mut seen = std::collections::HashSet::new();
    let twice = depth.iter().filter(|r| !seen.insert(stamp_of(r))).count();
    assert!(twice >= 5, "{twice} frames published in both plays");
    // The standard deviation, the projected scan and the CameraInfo ride with each depth (the
    // first frames may go out before the node has matched the subscribers of the first two).
    for topic in [
        "/depthfuse/depth_std",
        "/depthfuse/sparse",
        "/depthfuse/camera_info",
    ] {
        let n = received.iter().filter(|r| r["topic"] == topic).count() as u64;
        assert!(
            n <= completed && n + 3 >= completed,
            "{topic}: {n} of {completed}"
        );
    }
    let info = received
        .iter()
        .find(|r| r["topic"] == "/depthfuse/camera_info")
        .unwrap();
    assert_eq!(
        (info["width"].as_u64(), info["height"].as_u64()),
        (Some(W as u64), Some(H as u64))
    );
}

#[test]
fn without_a_transform_every_frame_is_skipped_with_the_reason_and_bad_environments_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (bag, _) = recording(dir, 0.5);
    let domain = domain(1);
    // The peer plays no /tf_static: the node cannot place the laser and says so per frame. On
    // every interface, as ROS 2 runs by default.
    let child = node(
        dir,
        &domain,
        false,
        &["--model", "nearest", "--summary", "summary.json"],
    );
    peer(
        dir,
        &domain,
        &bag,
        &[
            "--topics",
            "/camera/image_raw,/camera/camera_info,/scan",
            "--linger",
            "1",
        ],
    );
    // SIGTERM, as a launch system or systemd stops it, ends it as SIGINT does.
    let (stdout, stderr, _) = interrupt(child, libc::SIGTERM);
    assert!(stdout.contains("ros: stopped after"), "{stdout}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["counts"]["completed"], 0, "{summary}");
    assert!(
        summary["counts"]["skipped"]["transform"].as_u64().unwrap() >= 10,
        "{summary}"
    );
    assert!(
        stderr.contains("no transform from the laser's frame `laser`"),
        "{stderr}"
    );
    assert!(!stderr.contains("(this host only)"), "{stderr}");

    for (var, value) in [
        ("ROS_DOMAIN_ID", "999"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
            .args(["ros", "--model", "nearest", "--duration", "1"])
            .env(var, value)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{var}={value} was accepted");
        assert!(err.contains(var) && !err.contains("panicked"), "{err}");
    }
    // Bad flags: each refused with one line naming what is wrong, before any DDS traffic.
    for (flags, says) in [
        (&["--transform", "none.yaml"][..], "none.yaml"),
        (&["--image-topic", "camera"][..], "topic `camera`"),
        (&["--duration=-1"][..], "--duration -1"),
        (&["--max-dt", "0"][..], "--max-dt 0"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
            .args(["ros", "--model", "nearest"])
            .args(flags)
            .env("ROS_DOMAIN_ID", &domain)
            .current_dir(dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} was accepted");
        assert!(
            err.contains(says) && !err.contains("panicked"),
            "{flags:?}: {err}"
        );
    }
}
