//! ROS 2 bags end to end, against an independent MCAP / ROS 2 implementation: bags written by
//! Foxglove's Python `mcap-ros2-support` (scripts/bag_tool.py, in the venv `make setup` builds)
//! are read by `depthfuse complete --bag`, and its output bag is read back by the same library.

use depthfuse::core::synth::{SceneKind, SynthConfig, try_render};
use depthfuse::core::{DepthMap, Intrinsics, Rgb};
use depthfuse::infer::{Completer, FrameRef};
use std::path::Path;
use std::process::{Command, Output};

const SEED: u64 = 4;
const FRAMES: usize = 4;
const W: usize = 160;
const H: usize = 120;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn show(what: &str, out: &Output) {
    eprintln!(
        "$ {what}\n--- stdout\n{}--- stderr\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn depthfuse(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_depthfuse"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("binary runs");
    show(&format!("depthfuse {}", args.join(" ")), &out);
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("panicked"),
        "a panic instead of an error"
    );
    out
}

/// Runs scripts/bag_tool.py with the venv's Python (its `mcap` libraries come from `make setup`).
fn bag_tool(dir: &Path, args: &[&str]) {
    let python = root().join(".venv/bin/python");
    let out = Command::new(&python)
        .arg(root().join("scripts/bag_tool.py"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e} (run `make setup`)", python.display()));
    show(&format!("bag_tool.py {}", args.join(" ")), &out);
    assert!(
        out.status.success(),
        "bag_tool.py failed (run `make setup` for its libraries)"
    );
}

/// A synthetic sequence (the simulator's frames and scans) in `dir/seq`.
fn sequence(dir: &Path) -> SynthConfig {
    let size = format!("{H}x{W}");
    let n = FRAMES.to_string();
    let seed = SEED.to_string();
    let out = depthfuse(
        dir,
        &[
            "synth",
            "--kind",
            "indoor",
            "--count",
            &n,
            "--seed",
            &seed,
            "--size",
            &size,
            "--sequence",
            "--out",
            "seq",
        ],
    );
    assert!(out.status.success());
    SynthConfig {
        width: W,
        height: H,
        ..SynthConfig::new(SceneKind::Indoor, W, H, SEED)
    }
}

/// The frames' stamps (the sequence's image names), in order.
fn stamps(dir: &Path) -> Vec<String> {
    let mut s: Vec<String> = std::fs::read_dir(dir.join("seq/images"))
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    s.sort();
    s
}

/// `1000.033` as the bag's `SEC.NANOSEC` id.
fn bag_id(stamp: &str) -> String {
    let ns = (stamp.parse::<f64>().unwrap() * 1e9).round() as u64;
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Share of `a`'s points with a point of `b` within 1 px and 1 cm.
fn matched(a: &DepthMap, b: &DepthMap) -> (usize, usize) {
    let (mut hit, mut total) = (0, 0);
    for y in 0..a.height() {
        for x in 0..a.width() {
            let z = a.get(x, y);
            if z == 0.0 {
                continue;
            }
            total += 1;
            let near = (y.saturating_sub(1)..=(y + 1).min(a.height() - 1)).any(|yy| {
                (x.saturating_sub(1)..=(x + 1).min(a.width() - 1)).any(|xx| {
                    let v = b.get(xx, yy);
                    v > 0.0 && (v - z).abs() <= 0.01
                })
            });
            hit += usize::from(near);
        }
    }
    (hit, total)
}

/// The simulator's own sparse depth of frame `i` from the returns the sequence's scan holds:
/// its LIDAR cast on the frame as `synth --sequence` casts it, projected with the simulator's
/// dense-depth occlusion test.
fn simulators_sparse(cfg: &SynthConfig, i: usize) -> DepthMap {
    use depthfuse::core::lidar::{self, DepthMapCaster, Tolerance};
    let s = try_render(cfg, i).unwrap();
    let caster = DepthMapCaster::new(&s.depth, &s.intrinsics).unwrap();
    let points = lidar::scan(
        &cfg.lidar,
        &caster,
        &mut depthfuse::core::Rng::fork(cfg.seed, i as u64),
    );
    lidar::project(
        &points,
        &s.intrinsics,
        W,
        H,
        Some(&s.depth),
        Tolerance::for_spec(&cfg.lidar),
    )
    .unwrap()
}

#[test]
fn a_bag_from_an_independent_writer_projects_onto_the_simulators_own_points() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sequence(d);
    for (bag, flags) in [
        ("raw.mcap", vec![]),
        ("png.mcap", vec!["--compressed", "--lz4"]),
    ] {
        let mut args = vec!["write", "seq", bag];
        args.extend(flags);
        bag_tool(d, &args);
        let out_dir = format!("dense_{}", bag.trim_end_matches(".mcap"));
        let out = depthfuse(
            d,
            &[
                "complete",
                "--bag",
                bag,
                "--out",
                &out_dir,
                "--checkpoint",
                "indoor",
            ],
        );
        assert!(out.status.success());
        let (mut hit, mut total, mut back, mut sim_total) = (0, 0, 0, 0);
        for (i, stamp) in stamps(d).iter().enumerate() {
            let id = bag_id(stamp);
            let ours =
                DepthMap::read_png16(&d.join(&out_dir).join(format!("{id}_sparse.png"))).unwrap();
            let sim = simulators_sparse(&cfg, i);
            let (h, t) = matched(&ours, &sim);
            let (b, s) = matched(&sim, &ours);
            (hit, total, back, sim_total) = (hit + h, total + t, back + b, sim_total + s);
            let dense = DepthMap::read_png16(&d.join(&out_dir).join(format!("{id}.png"))).unwrap();
            assert_eq!((dense.width(), dense.height()), (W, H));
            assert_eq!(
                dense.count_valid(),
                W * H,
                "{bag} {id}: every pixel completed"
            );
        }
        eprintln!(
            "{bag}: {back} of the simulator's {sim_total} points found, {hit} of our {total} on the simulator's"
        );
        assert!(sim_total > 100, "{bag}: {sim_total} simulator points");
        // The bar: the simulator's points, each found within 1 px and 1 cm.
        assert!(
            back as f64 >= 0.99 * sim_total as f64,
            "{bag}: {back} of the simulator's {sim_total} points projected"
        );
        // The other way a little lower: the simulator's dense-depth occlusion test drops a few
        // returns the scan-only test (3x3 window) keeps (98% at this size and seed).
        assert!(
            hit as f64 >= 0.97 * total as f64,
            "{bag}: {hit} of {total} projected points on the simulator's"
        );
    }
}

#[test]
fn the_output_bag_reads_back_in_the_independent_library_and_holds_what_complete_gives() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    sequence(d);
    bag_tool(d, &["write", "seq", "in.mcap"]);
    let out = depthfuse(
        d,
        &[
            "complete",
            "--bag",
            "in.mcap",
            "--out",
            "out.mcap",
            "--checkpoint",
            "indoor",
            "--precision",
            "fp32",
            "--uncertainty",
        ],
    );
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("frames/s"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("out.json")).unwrap()).unwrap();
    assert_eq!(
        summary["completed"].as_u64(),
        Some(FRAMES as u64),
        "{summary}"
    );
    bag_tool(d, &["read", "out.mcap", "dump"]);
    let index: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(d.join("dump/index.json")).unwrap()).unwrap();
    let read_f32 = |file: &str| -> Vec<f32> {
        std::fs::read(d.join("dump").join(file))
            .unwrap()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect()
    };
    let completer = Completer::open("indoor", depthfuse::tch::Device::Cpu)
        .unwrap()
        .with_std(true);
    let yaml = std::fs::read_to_string(d.join("seq/camera_info.yaml")).unwrap();
    assert!(yaml.contains("image_width: 160"));
    for stamp in stamps(d) {
        let id = bag_id(&stamp);
        let (sec, ns) = id.split_once('.').unwrap();
        let want_stamp =
            serde_json::json!([sec.parse::<u64>().unwrap(), ns.parse::<u64>().unwrap()]);
        let on = |topic: &str| {
            index
                .iter()
                .find(|m| m["topic"] == topic && m["stamp"] == want_stamp)
                .unwrap_or_else(|| panic!("no {topic} at {id}"))
        };
        for topic in [
            "/depthfuse/depth",
            "/depthfuse/sparse",
            "/depthfuse/depth_std",
        ] {
            let m = on(topic);
            assert_eq!(m["schema"], "sensor_msgs/msg/Image");
            assert_eq!(m["encoding"], "32FC1", "{topic}");
            assert_eq!(m["frame_id"], "camera_optical", "{topic}");
            assert_eq!(
                (
                    m["width"].as_u64(),
                    m["height"].as_u64(),
                    m["step"].as_u64()
                ),
                (Some(160), Some(120), Some(640))
            );
        }
        let info = on("/depthfuse/camera_info");
        assert_eq!(info["frame_id"], "camera_optical");
        assert_eq!(info["width"].as_u64(), Some(160));
        assert!(index.iter().any(|m| m["topic"] == "/depthfuse/depth"
            && m["log_time"].as_u64()
                == Some(sec.parse::<u64>().unwrap() * 1_000_000_000 + ns.parse::<u64>().unwrap())));
        // The bag's depth is what the library's `complete` gives on the same frame.
        let depth = read_f32(on("/depthfuse/depth")["file"].as_str().unwrap());
        let sparse = DepthMap::new(
            W,
            H,
            read_f32(on("/depthfuse/sparse")["file"].as_str().unwrap()),
        )
        .unwrap();
        let k = info["k"].as_array().unwrap();
        let f = |i: usize| k[i].as_f64().unwrap() as f32;
        let intrinsics = Intrinsics {
            fx: f(0),
            fy: f(4),
            cx: f(2),
            cy: f(5),
        };
        let rgb = Rgb::read_png(&d.join("seq/images").join(format!("{stamp}.png"))).unwrap();
        let c = completer
            .complete(&[FrameRef {
                rgb: &rgb,
                sparse: &sparse,
                intrinsics: Some(&intrinsics),
            }])
            .unwrap()
            .remove(0);
        let worst = c
            .depth
            .data()
            .iter()
            .zip(&depth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-3,
            "{id}: the bag's depth differs from complete's by {worst} m"
        );
        let std = read_f32(on("/depthfuse/depth_std")["file"].as_str().unwrap());
        let cs = c.std.expect("indoor has an uncertainty head");
        let worst = cs
            .data()
            .iter()
            .zip(&std)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-3, "{id}: std differs by {worst} m");
    }
    // The camera image and calibration were copied, so a viewer shows the depth over them.
    let copied: Vec<&str> = index.iter().filter_map(|m| m["topic"].as_str()).collect();
    assert!(
        copied.iter().all(|t| t.starts_with("/depthfuse/")),
        "the reader dumps only /depthfuse/"
    );
    let bytes = std::fs::read(d.join("out.mcap")).unwrap();
    let has = |t: &str| bytes.windows(t.len()).any(|w| w == t.as_bytes());
    assert!(
        has("/camera/image_raw") && has("/tf_static"),
        "camera and tf copied"
    );
}

#[test]
fn bad_bags_fail_with_one_line_naming_the_file_and_topic_and_keep_completed_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    sequence(d);
    // Small chunks, so a cut bag still holds whole chunks before the cut.
    bag_tool(d, &["write", "seq", "good.mcap", "--chunk-size", "20000"]);
    let err = |out: &Output| String::from_utf8_lossy(&out.stderr).into_owned();
    let complete = |bag: &str, out: &str, extra: &[&str]| {
        let mut args = vec![
            "complete",
            "--bag",
            bag,
            "--out",
            out,
            "--checkpoint",
            "indoor",
        ];
        args.extend_from_slice(extra);
        depthfuse(d, &args)
    };
    // Truncated: the frames before the cut are completed, then the error, exit 1.
    let bytes = std::fs::read(d.join("good.mcap")).unwrap();
    std::fs::write(d.join("cut.mcap"), &bytes[..bytes.len() * 3 / 4]).unwrap();
    let out = complete("cut.mcap", "cut", &["--image-topic", "/camera/image_raw"]);
    assert!(!out.status.success());
    let e = err(&out);
    assert!(e.contains("cut.mcap") && e.contains("ends early"), "{e}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("cut/complete.json")).unwrap()).unwrap();
    let done = summary["completed"].as_u64().unwrap();
    assert!(done >= 1 && done < FRAMES as u64, "{summary}");
    assert!(
        summary["input_error"]
            .as_str()
            .unwrap()
            .contains("ends early")
    );
    // Not a bag at all.
    std::fs::write(d.join("junk.mcap"), b"SQLite format 3\0....").unwrap();
    let e = err(&complete("junk.mcap", "j", &[]));
    assert!(e.contains("junk.mcap") && e.contains("not an MCAP"), "{e}");
    // A topic of the wrong type.
    let e = err(&complete("good.mcap", "w", &["--image-topic", "/scan"]));
    assert!(
        e.contains("good.mcap") && e.contains("/scan") && e.contains("sensor_msgs/msg/LaserScan"),
        "{e}"
    );
    // No transform, every range inf, a CameraInfo of another width: every frame skipped, why.
    for (flag, want) in [
        (
            "--no-tf",
            "no transform from the laser's frame `laser` to the camera's `camera_optical`",
        ),
        ("--inf-scans", "/scan: laser scan at"),
        ("--info-width", "says 200x120"),
    ] {
        let bag = format!("bad{flag}.mcap");
        let mut args = vec!["write", "seq", &bag, flag];
        if flag == "--info-width" {
            args.push("200");
        }
        bag_tool(d, &args);
        let out = complete(&bag, &format!("out{flag}"), &[]);
        assert!(!out.status.success());
        let e = err(&out);
        assert!(e.contains(want), "{flag}: {e}");
        let last = e.lines().last().unwrap();
        assert!(
            last.starts_with("error: none of the") && last.contains(want),
            "{flag}: {last}"
        );
    }
    // Into a bag: nothing completed, so no bag and no temporary file is left.
    assert!(
        !complete("bad--no-tf.mcap", "none.mcap", &[])
            .status
            .success()
    );
    let left: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("none"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
