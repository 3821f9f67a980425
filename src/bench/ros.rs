//! `bench ros`: the live node against a camera and a LIDAR as a robot's drivers send them. A
//! publisher in this process plays a synthetic 640x480 recording over DDS in real time (camera
//! 30 Hz, LIDAR 15 Hz, stamps going on across repeats), the node completes what it can with the
//! shipped indoor model, and a subscriber to its depth and CameraInfo (what RViz's depth display
//! reads) times each frame from the image's publication to the depth's arrival.

use depthfuse::infer::predictor::PredictorSource;
use depthfuse::node::dds::{self, Cdr};
use depthfuse::node::stats::{Latency, NodeSummary};
use depthfuse::node::{NodeOptions, OutputTopics, default_threads, run};
use depthfuse::precision::Precision;
use depthfuse_core::robot::bag::{RawMessage, read_topic, synthetic_topics, write_synthetic};
use depthfuse_core::robot::ros::MsgType;
use depthfuse_core::synth::{SceneKind, SynthConfig};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tch::Device;

/// Seconds of the recording, played again and again.
const RECORDING_S: f64 = 2.0;
/// Seconds measured, after the warm-up.
const MEASURE_S: f64 = 15.0;
/// Seconds of discovery and the network's first calls, not measured.
const WARMUP_S: f64 = 3.0;

/// One row: what the node did and what the subscriber saw.
struct Row {
    summary: NodeSummary,
    end_to_end: Latency,
    received_per_s: f64,
}

/// The messages of the recording in log-time order (camera, its CameraInfo, the LIDAR).
fn recording(dir: &Path) -> anyhow::Result<(Vec<RawMessage>, Vec<RawMessage>)> {
    let path = dir.join("ros_room.mcap");
    let cfg = SynthConfig::new(SceneKind::Indoor, 640, 480, 3);
    write_synthetic(&cfg, RECORDING_S, 15.0, &path)?;
    let mut sensors = Vec::new();
    for topic in [
        synthetic_topics::IMAGE,
        synthetic_topics::CAMERA_INFO,
        synthetic_topics::SCAN,
    ] {
        sensors.extend(read_topic(&path, topic)?);
    }
    sensors.sort_by_key(|m| m.log_time);
    Ok((sensors, read_topic(&path, synthetic_topics::TF_STATIC)?))
}

/// The message with its header's seconds moved on by `secs` (every sensor message starts with
/// its header: the stamp's seconds are the 4 bytes after the CDR encapsulation header).
fn restamped(m: &RawMessage, secs: i32) -> Vec<u8> {
    let mut data = m.data.clone();
    let sec = i32::from_le_bytes([data[4], data[5], data[6], data[7]]) + secs;
    data[4..8].copy_from_slice(&sec.to_le_bytes());
    data
}

fn stamp_key(data: &[u8]) -> Option<(i32, u32)> {
    let mut r = depthfuse_core::robot::ros::CdrReader::new(data).ok()?;
    let h = r.header().ok()?;
    Some((h.stamp.sec, h.stamp.nanosec))
}

/// Plays the recording into `domain` until `stop`, noting when each image went out; and
/// records when each depth came back.
fn one_run(
    domain: u16,
    sensors: &[RawMessage],
    tf_static: &[RawMessage],
    device: Device,
    precision: Precision,
) -> anyhow::Result<Row> {
    let dp = dds::participant(domain, dds::DiscoveryRange::Localhost)?;
    let sensor_qos = dds::sensor_qos();
    let mut writers = HashMap::new();
    for (topic, kind) in [
        (synthetic_topics::IMAGE, MsgType::Image),
        (synthetic_topics::CAMERA_INFO, MsgType::CameraInfo),
        (synthetic_topics::SCAN, MsgType::LaserScan),
    ] {
        writers.insert(topic, dds::writer(&dp, topic, kind, &sensor_qos)?);
    }
    let tf_writer = dds::writer(
        &dp,
        synthetic_topics::TF_STATIC,
        MsgType::TfMessage,
        &dds::tf_static_qos(),
    )?;
    for m in tf_static {
        tf_writer.write(Cdr(m.data.clone()), None)?;
    }
    let outputs = OutputTopics::under("/depthfuse");
    let mut depth_reader = dds::reader(&dp, &outputs.depth, MsgType::Image, &dds::output_qos())?;
    let _info_reader = dds::reader(
        &dp,
        &outputs.camera_info,
        MsgType::CameraInfo,
        &dds::output_qos(),
    )?;

    let stop = AtomicBool::new(false);
    // Camera driver and node on one host, as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST runs them:
    // the traffic stays on the loopback interface.
    let options = NodeOptions {
        domain: Some(domain),
        range: Some(dds::DiscoveryRange::Localhost),
        ..Default::default()
    };
    let published: Mutex<HashMap<(i32, u32), Instant>> = Mutex::new(HashMap::new());
    let mut arrivals: Vec<((i32, u32), Instant)> = Vec::new();
    let started = Instant::now();
    let measure_from = started + Duration::from_secs_f64(WARMUP_S);
    let end = measure_from + Duration::from_secs_f64(MEASURE_S);
    let summary = std::thread::scope(|scope| -> anyhow::Result<NodeSummary> {
        let node = scope.spawn(|| {
            run(
                &PredictorSource::Checkpoint("indoor".into()),
                &options,
                device,
                precision,
                depthfuse::infer::scale::ScaleRule::Auto,
                &stop,
            )
        });
        scope.spawn(|| {
            // Real time: each message at its offset in the recording, repeat after repeat.
            let t0 = sensors[0].log_time;
            let mut repeat = 0;
            'play: loop {
                for m in sensors {
                    let due = started
                        + Duration::from_secs_f64(
                            repeat as f64 * RECORDING_S + (m.log_time - t0) as f64 * 1e-9,
                        );
                    while Instant::now() < due {
                        if stop.load(Ordering::Relaxed) {
                            break 'play;
                        }
                        std::thread::sleep(Duration::from_micros(500));
                    }
                    let data = restamped(m, (repeat as f64 * RECORDING_S) as i32);
                    if m.topic == synthetic_topics::IMAGE
                        && let Some(k) = stamp_key(&data)
                    {
                        published
                            .lock()
                            .expect("published")
                            .insert(k, Instant::now());
                    }
                    let _ = writers[m.topic.as_str()].write(Cdr(data), None);
                }
                repeat += 1;
            }
        });
        while Instant::now() < end {
            match depth_reader.take_next_sample() {
                Ok(Some(s)) => {
                    if let Some(k) = stamp_key(&s.into_value().0) {
                        arrivals.push((k, Instant::now()));
                    }
                }
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        stop.store(true, Ordering::Relaxed);
        node.join()
            .map_err(|_| anyhow::anyhow!("the node panicked"))?
            .map_err(Into::into)
    })?;
    let published = published.into_inner().expect("published");
    let measured: Vec<f64> = arrivals
        .iter()
        .filter(|(_, at)| *at >= measure_from)
        .filter_map(|(k, at)| published.get(k).map(|p| (*at - *p).as_secs_f64() * 1e3))
        .collect();
    Ok(Row {
        received_per_s: measured.len() as f64 / MEASURE_S,
        end_to_end: Latency::of(&measured),
        summary,
    })
}

/// Prints the `bench ros` table: one row per precision.
pub fn table(device: Device, precisions: &[Precision], dir: &Path) -> anyhow::Result<()> {
    let (sensors, tf_static) = recording(dir)?;
    println!(
        "\n## ROS 2 node live, 640x480 camera at 30 Hz + LIDAR at 15 Hz over DDS on this host (loopback), shipped indoor, {} network thread(s), {MEASURE_S:.0} s after {WARMUP_S:.0} s of warm-up",
        default_threads()
    );
    println!(
        "| precision | depth received/s | dropped/s (whole run) | arrival to publish p50 / p95 ms | image sent to depth received p50 / p95 ms | network ms p50 |"
    );
    println!("|---|---|---|---|---|---|");
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    for (i, &p) in precisions.iter().enumerate() {
        // A domain of this run's own: no other node hears the benchmark.
        let domain = 150 + (std::process::id() as u16 + i as u16) % 80;
        let row = one_run(domain, &sensors, &tf_static, device, p)?;
        let s = &row.summary;
        println!(
            "| {p} | {:.1} | {:.1} | {} / {} | {} / {} | {} |",
            row.received_per_s,
            s.counts.dropped as f64 / s.seconds.max(1e-9),
            ms(s.latency.p50_ms),
            ms(s.latency.p95_ms),
            ms(row.end_to_end.p50_ms),
            ms(row.end_to_end.p95_ms),
            ms(s.compute.p50_ms),
        );
    }
    Ok(())
}
