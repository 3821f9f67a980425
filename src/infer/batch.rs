//! Batch completion (`depthfuse complete --input` / `--list` / `--sequence` / `--bag`): every
//! frame of a dataset, of a list of RGB + sparse PNG pairs, of a recorded sequence of camera
//! frames and laser scans, or of a ROS 2 bag, completed into a folder or (from a bag) into a
//! bag. A frame that cannot be read or completed is skipped and reported; the others go on.
//!
//! One frame (`complete --rgb --sparse`) is [`complete_one`].
//!
//! A batch runs as a pipeline of three threads: one reads and decodes frames (and projects scans)
//! ahead, one runs the network on batches, one encodes and writes the outputs.

use crate::error::{Error, Result};
use crate::infer::predictor::{Loaded, Predictor, PredictorSource};
use crate::infer::scale::ScaleRule;
use crate::infer::{Completion, FrameRef};
use crate::precision::Precision;
use crate::ui::progress_bar;
use depthfuse_core::data::Split;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::image::Intrinsics;
use depthfuse_core::image::write_atomic;
use depthfuse_core::rng::Rng;
use depthfuse_core::robot::bag::{BagFrames, BagItem, BagOptions, BagWriter, RawMessage};
use depthfuse_core::robot::ros::{self, CameraInfo, Header, MsgType};
use depthfuse_core::robot::sequence::{self, Sequence};
use depthfuse_core::robot::{Occlusion, project_scan};
use depthfuse_core::viz::{Colormap, colorize, depth_range};
use depthfuse_core::{DepthMap, Rgb};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::Device;

/// What `complete` writes besides the depth: the standard deviation, and a threshold on it.
#[derive(Clone, Debug, Default)]
pub struct UncertaintyOutputs {
    /// `--uncertainty OUT.png`: the standard deviation (PNG16, value/256 m).
    pub std: Option<PathBuf>,
    /// `--max-std M`: depth 0 wherever the standard deviation exceeds M metres.
    pub max_std: Option<f64>,
}

/// Checks `--max-std` and that `predictor` can give a standard deviation when it or the standard
/// deviation itself (`std`) is asked for.
fn check_uncertainty(std: bool, max_std: Option<f64>, predictor: &Predictor) -> Result<()> {
    if let Some(m) = max_std
        && !(m.is_finite() && m > 0.0)
    {
        return Err(Error::Invalid(format!(
            "--max-std {m}: must be a finite number of metres > 0"
        )));
    }
    let has = matches!(predictor, Predictor::Network(c) if c.has_uncertainty());
    if (std || max_std.is_some()) && !has {
        return Err(Error::Invalid(format!(
            "--uncertainty / --max-std: {} has no uncertainty head",
            predictor.name()
        )));
    }
    Ok(())
}

impl UncertaintyOutputs {
    /// Checks the threshold and that the model can give a standard deviation.
    ///
    /// # Errors
    /// A threshold that is not finite and > 0, or outputs asked of a model without uncertainty.
    pub fn check(&self, predictor: &Predictor) -> Result<()> {
        check_uncertainty(self.std.is_some(), self.max_std, predictor)
    }

    /// The depth to write: thresholded under `--max-std`.
    pub fn depth(&self, c: &crate::infer::Completion) -> DepthMap {
        match self.max_std.and_then(|m| c.trusted(m)) {
            Some(d) => d,
            None => c.depth.clone(),
        }
    }
}

/// The colourised copy of a PNG output: `NAME_color.png` beside `NAME.png`.
pub fn color_path(png: &Path) -> PathBuf {
    let stem = png
        .file_stem()
        .map_or_else(|| "out".into(), |s| s.to_string_lossy().into_owned());
    png.with_file_name(format!("{stem}_color.png"))
}

/// `depthfuse complete`: one frame of any size. Returns a one-line description.
#[allow(clippy::too_many_arguments)]
pub fn complete_one(
    source: &PredictorSource,
    rgb_path: &Path,
    sparse_path: &Path,
    intrinsics: Option<&Path>,
    out: &Path,
    color: Option<&Path>,
    device: Device,
    precision: Precision,
    scale: ScaleRule,
    extra: &UncertaintyOutputs,
) -> Result<String> {
    let rgb = Rgb::read_png(rgb_path)?;
    let sparse = DepthMap::read_png16(sparse_path)?;
    check(&rgb, &sparse).map_err(|why| {
        Error::Invalid(format!(
            "{} (with {}): {why}",
            sparse_path.display(),
            rgb_path.display()
        ))
    })?;
    let points = sparse.count_valid();
    let intrinsics = intrinsics
        .map(depthfuse_core::data::read_intrinsics_txt)
        .transpose()?;
    let mut loaded = source.load(device, precision, scale, Some(&sparse))?;
    if let Loaded::Network(c) = &mut loaded {
        // The uncertainty head runs only when its output is asked for.
        c.computes_std = extra.std.is_some() || extra.max_std.is_some();
    }
    let predictor = loaded.predictor();
    extra.check(&predictor)?;
    let completion = predictor.predict_frame(&FrameRef {
        rgb: &rgb,
        sparse: &sparse,
        intrinsics: intrinsics.as_ref(),
    })?;
    let dense = extra.depth(&completion);
    dense.write_png16(out)?;
    if let Some(path) = &extra.std {
        completion.write_std(path, color.is_some().then(|| color_path(path)).as_deref())?;
    }
    if let Some(c) = color {
        let (lo, hi) = depth_range(&[&dense]);
        depthfuse_core::image::write_png_rgb8(
            c,
            dense.width(),
            dense.height(),
            &colorize(&dense, lo, hi, Colormap::Turbo),
        )?;
    }
    Ok(format!(
        "{}: {}x{} from {points} points -> {}",
        predictor.name(),
        rgb.width(),
        rgb.height(),
        out.display()
    ))
}

/// Where the frames come from.
pub enum Frames {
    /// A dataset spec (`DIR` or `DIR:nyu|kitti|folder`), one split, sparse input by a sparsifier.
    Dataset {
        /// The spec.
        spec: String,
        /// Which split.
        split: Split,
        /// The sparse input (`dataset` = the frames' own LIDAR channel).
        sparsifier: Sparsifier,
    },
    /// A text file of `RGB.png SPARSE.png` lines (paths relative to the file's folder; blank
    /// lines and lines starting with `#` are ignored). Output names are the RGB files' stems.
    List(PathBuf),
    /// A sequence folder ([`depthfuse_core::robot::sequence`]): each image with the scan
    /// nearest in time, within `max_dt` seconds, projected; images without one are skipped.
    Sequence {
        /// The folder.
        dir: PathBuf,
        /// The largest image-to-scan time difference, seconds.
        max_dt: f64,
    },
    /// A ROS 2 bag in MCAP ([`depthfuse_core::robot::bag`]): each image with the scan nearest
    /// in time, projected through the bag's CameraInfo and transforms.
    Bag {
        /// The bag.
        path: PathBuf,
        /// Topics, tolerance, occlusion test.
        options: BagOptions,
    },
}

/// The topics `complete --bag` writes (beside a copy of the camera's image and calibration and
/// the bag's `/tf_static`, so a viewer shows the depth over the camera).
pub mod bag_topics {
    /// The completed depth, `sensor_msgs/msg/Image` `32FC1` in metres (0 = none).
    pub const DEPTH: &str = "/depthfuse/depth";
    /// The projected scan, `32FC1`.
    pub const SPARSE: &str = "/depthfuse/sparse";
    /// The standard deviation of the depth, `32FC1` (a model with uncertainty).
    pub const STD: &str = "/depthfuse/depth_std";
    /// The camera's calibration beside the depth.
    pub const CAMERA_INFO: &str = "/depthfuse/camera_info";
}

/// One frame to complete, or why it could not be read.
struct Input {
    id: String,
    frame: std::result::Result<Frame, String>,
    /// From a bag: what its outputs are stamped with, and the messages copied beside them.
    bag: Option<Box<BagMeta>>,
}

/// A bag frame's header, calibration and image message.
struct BagMeta {
    header: Header,
    camera_info: CameraInfo,
    image: RawMessage,
}

/// What the reader yields, in order.
enum Item {
    /// A frame.
    Frame(Input),
    /// A message to copy into the output bag as it is (`/tf_static`).
    Copy(RawMessage),
    /// The input ended early (a damaged bag): what was read before is completed.
    Damaged(String),
}

/// Frames from a source, streamed, with their count when known.
struct Stream<'a> {
    total: Option<u64>,
    items: Box<dyn Iterator<Item = Item> + Send + 'a>,
}

/// A frame read for completion: image, sparse depth, the camera's intrinsics when known.
type Frame = (Rgb, DepthMap, Option<Intrinsics>);

/// What a batch completion did; written as `OUT/complete.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BatchSummary {
    /// The predictor.
    pub model: String,
    /// Frames written.
    pub completed: usize,
    /// Frames skipped, with the reason.
    pub skipped: Vec<(String, String)>,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Completed frames per second.
    pub frames_per_s: f64,
    /// Where the input was damaged or ended early (a truncated bag), when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_error: Option<String>,
}

/// A frame source read by index: the ids and a reader.
type Indexed<'a> = (Vec<String>, Box<dyn Fn(usize) -> Input + Send + 'a>);

impl Frames {
    /// The frames, streamed.
    fn open(&self) -> Result<Stream<'_>> {
        if let Frames::Bag { path, options } = self {
            let frames = BagFrames::open(path, options.clone())?;
            let total = frames.image_count;
            let items = frames.map(|item| match item {
                Ok(BagItem::Frame(f)) => {
                    let k = f.camera_info.camera().map(|c| c.intrinsics).ok();
                    Item::Frame(Input {
                        id: f.id,
                        frame: Ok((f.rgb, f.sparse, k)),
                        bag: Some(Box::new(BagMeta {
                            header: f.header,
                            camera_info: f.camera_info,
                            image: f.image,
                        })),
                    })
                }
                Ok(BagItem::Skipped { id, why }) => Item::Frame(Input {
                    id,
                    frame: Err(why),
                    bag: None,
                }),
                Ok(BagItem::Static(m)) => Item::Copy(m),
                Err(e) => Item::Damaged(e.to_string()),
            });
            return Ok(Stream {
                total,
                items: Box::new(items),
            });
        }
        let (ids, read) = self.open_indexed()?;
        if ids.is_empty() {
            return Err(Error::Invalid("no frames to complete".into()));
        }
        Ok(Stream {
            total: Some(ids.len() as u64),
            items: Box::new((0..ids.len()).map(move |i| Item::Frame(read(i)))),
        })
    }

    /// The frame ids and a reader for frame `i` (every source but a bag).
    fn open_indexed(&self) -> Result<Indexed<'_>> {
        match self {
            Frames::Bag { .. } => unreachable!("a bag is streamed"),
            Frames::Dataset {
                spec,
                split,
                sparsifier,
            } => {
                let ds = depthfuse_core::open::open(spec, *split)?;
                if matches!(sparsifier, Sparsifier::Dataset) && !ds.has_sparse() {
                    return Err(Error::Invalid(format!(
                        "sparsifier `dataset`: {} has no sparse channel; give --sparsifier, e.g. uniform:200",
                        ds.describe()
                    )));
                }
                let ids = (0..ds.len()).map(|i| format!("{i:06}")).collect();
                let sparsifier = sparsifier.clone();
                Ok((
                    ids,
                    Box::new(move |i| {
                        let frame = ds.get(i).and_then(|s| {
                            // Fixed sampling per frame (seed 0), as `eval`.
                            let sparse = sparsifier.apply(&s, &mut Rng::fork(0, i as u64))?;
                            // Ids like `scene/frame` name one flat output file.
                            Ok((s.id.replace(['/', '\\'], "_"), s.rgb, sparse, s.intrinsics))
                        });
                        match frame {
                            Ok((id, rgb, sparse, k)) => Input {
                                id,
                                frame: Ok((rgb, sparse, Some(k))),
                                bag: None,
                            },
                            Err(e) => Input {
                                id: format!("{i:06}"),
                                frame: Err(e.to_string()),
                                bag: None,
                            },
                        }
                    }),
                ))
            }
            Frames::Sequence { dir, max_dt } => {
                let seq = Sequence::open(dir)?;
                let ids: Vec<String> = seq
                    .images
                    .iter()
                    .map(|(_, p)| {
                        p.file_stem()
                            .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
                    })
                    .collect();
                let max_dt = *max_dt;
                Ok((
                    ids.clone(),
                    Box::new(move |i| {
                        let (stamp, path) = &seq.images[i];
                        let frame = (|| {
                            let (j, dt) = seq.nearest_scan(*stamp);
                            if dt > max_dt {
                                return Err(format!(
                                    "no scan within {:.0} ms (the nearest is {:.0} ms away)",
                                    max_dt * 1e3,
                                    dt * 1e3
                                ));
                            }
                            let rgb = Rgb::read_png(path).map_err(|e| e.to_string())?;
                            let cam = &seq.camera;
                            if (rgb.width(), rgb.height()) != (cam.width, cam.height) {
                                return Err(format!(
                                    "{}: the image is {}x{} but {} says {}x{}",
                                    path.display(),
                                    rgb.width(),
                                    rgb.height(),
                                    sequence::CAMERA_INFO,
                                    cam.width,
                                    cam.height
                                ));
                            }
                            let (sparse, _) = project_scan(
                                &seq.scans[j],
                                cam,
                                &seq.laser_to_camera,
                                Occlusion::default(),
                            )
                            .map_err(|e| e.to_string())?;
                            Ok((rgb, sparse, Some(cam.intrinsics)))
                        })();
                        Input {
                            id: ids[i].clone(),
                            frame,
                            bag: None,
                        }
                    }),
                ))
            }
            Frames::List(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| depthfuse_core::Error::io(path, e))?;
                let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
                let mut pairs = Vec::new();
                for (n, line) in text.lines().enumerate() {
                    let line = line.trim();
                    if line.is_empty() || line.starts_with('#') {
                        continue;
                    }
                    match line.split_whitespace().collect::<Vec<_>>()[..] {
                        [rgb, sparse] => pairs.push((base.join(rgb), base.join(sparse))),
                        _ => {
                            return Err(Error::Invalid(format!(
                                "{} line {}: expected `RGB.png SPARSE.png`, got `{line}`",
                                path.display(),
                                n + 1
                            )));
                        }
                    }
                }
                let ids = pairs
                    .iter()
                    .map(|(rgb, _)| {
                        rgb.file_stem()
                            .map_or_else(|| "frame".into(), |s| s.to_string_lossy().into_owned())
                    })
                    .collect::<Vec<String>>();
                if let Some(dup) = first_duplicate(&ids) {
                    return Err(Error::Invalid(format!(
                        "{}: two RGB files named `{dup}`: outputs are named after them",
                        path.display()
                    )));
                }
                let ids2 = ids.clone();
                Ok((
                    ids,
                    Box::new(move |i| {
                        let (rgb, sparse) = &pairs[i];
                        let frame = Rgb::read_png(rgb)
                            .and_then(|r| Ok((r, DepthMap::read_png16(sparse)?, None)))
                            .map_err(|e| e.to_string());
                        Input {
                            id: ids2[i].clone(),
                            frame,
                            bag: None,
                        }
                    }),
                ))
            }
        }
    }
}

fn first_duplicate(ids: &[String]) -> Option<&str> {
    let mut seen = std::collections::HashSet::new();
    ids.iter()
        .find(|id| !seen.insert(id.as_str()))
        .map(String::as_str)
}

/// Checks one input frame (one and batch `complete` alike): sizes that match, and at least one
/// depth point.
fn check(rgb: &Rgb, sparse: &DepthMap) -> std::result::Result<(), String> {
    if sparse.size() != rgb.size() {
        return Err(format!(
            "the sparse depth is {} but the image is {} (HxW): they must match",
            sparse.size(),
            rgb.size()
        ));
    }
    if sparse.count_valid() == 0 {
        return Err("no valid depth point (all zero)".into());
    }
    Ok(())
}

/// Where outputs go: a folder of PNGs, or (from a bag) a bag.
enum Sink {
    Folder {
        dir: PathBuf,
        color: bool,
        /// Write `ID_sparse.png` (the input was projected here: kept for checking).
        sparse: bool,
    },
    Bag(Box<BagWriter>),
}

/// A completed frame on its way to the sink.
struct Done {
    id: String,
    completion: Completion,
    sparse: DepthMap,
    bag: Option<Box<BagMeta>>,
}

impl Sink {
    fn write(&mut self, d: &Done, std: bool, max_std: Option<f64>) -> Result<()> {
        match self {
            Sink::Folder { dir, color, sparse } => {
                write_outputs(dir, &d.id, &d.completion, *color, std, max_std)?;
                if *sparse {
                    d.sparse
                        .write_png16(&dir.join(format!("{}_sparse.png", d.id)))?;
                }
                Ok(())
            }
            Sink::Bag(bag) => {
                let Some(meta) = &d.bag else {
                    return Err(Error::Invalid(format!(
                        "frame {}: only frames of a bag can be written to a bag",
                        d.id
                    )));
                };
                let ns = meta.header.stamp.nanos();
                let depth = UncertaintyOutputs { std: None, max_std }.depth(&d.completion);
                bag.copy(&meta.image)?;
                let mut info = meta.camera_info.clone();
                info.header = meta.header.clone();
                let info = ros::encode_camera_info(&info);
                bag.write(bag_topics::CAMERA_INFO, MsgType::CameraInfo, ns, &info)?;
                let image = |m: &DepthMap| {
                    ros::encode_image(&ros::Image::from_depth(meta.header.clone(), m))
                };
                bag.write(bag_topics::DEPTH, MsgType::Image, ns, &image(&depth))?;
                bag.write(bag_topics::SPARSE, MsgType::Image, ns, &image(&d.sparse))?;
                if let Some(s) = d.completion.std.as_ref().filter(|_| std) {
                    bag.write(bag_topics::STD, MsgType::Image, ns, &image(s))?;
                }
                Ok(())
            }
        }
    }

    fn copy(&mut self, m: &RawMessage) -> Result<()> {
        match self {
            Sink::Bag(bag) => Ok(bag.copy(m)?),
            Sink::Folder { .. } => Ok(()),
        }
    }
}

/// How [`complete_many`] runs: what it writes besides the depth, the batch size, where and in
/// what arithmetic the network runs.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// Write a colourised picture beside each output (`ID_color.png`).
    pub color: bool,
    /// Write each frame's standard deviation (`ID_std.png`, or a bag's std topic); the
    /// uncertainty head runs only for it or for `max_std`.
    pub std: bool,
    /// Depth 0 wherever the standard deviation exceeds this many metres.
    pub max_std: Option<f64>,
    /// Frames of one size per network call.
    pub batch: usize,
    /// The network's device.
    pub device: Device,
    /// The network's arithmetic.
    pub precision: Precision,
    /// The scale frames run at.
    pub scale: ScaleRule,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            color: false,
            std: false,
            max_std: None,
            batch: 4,
            device: Device::Cpu,
            precision: Precision::Fp32,
            scale: ScaleRule::Auto,
            progress: false,
        }
    }
}

/// Completes every frame of `frames` with `source` into `out`: a folder (`ID.png`, 16-bit at
/// value/256 m, `ID_color.png` with `color`, `ID_std.png` with `std`, `ID_sparse.png` for
/// projected scans, and `complete.json`), or for a bag an `OUT.mcap` (the topics of
/// [`bag_topics`]; the summary in `OUT.json`). Frames of one size go `batch` at a time through
/// a network. Reading, completing and writing run on three threads. A shipped model is chosen
/// from the first readable frame.
///
/// # Errors
/// No frames, an unreadable list, dataset or bag, no readable frame, or a failed write (which
/// stops the run: a full disk would fail every frame). Frames that fail to read or complete
/// are skipped and listed in the summary; a bag damaged part way is completed up to the
/// damage, which the summary reports.
pub fn complete_many(
    source: &PredictorSource,
    frames: &Frames,
    out: &Path,
    options: &BatchOptions,
) -> Result<BatchSummary> {
    let BatchOptions {
        color,
        std: write_std,
        max_std,
        batch,
        device,
        precision,
        scale,
        progress,
    } = options.clone();
    let started = Instant::now();
    let to_bag = out.extension().is_some_and(|e| e == "mcap");
    if to_bag && !matches!(frames, Frames::Bag { .. }) {
        return Err(Error::Invalid(format!(
            "--out {}: only a bag (--bag) completes into a bag; give a folder",
            out.display()
        )));
    }
    let stream = frames.open()?;
    if !to_bag {
        std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    }
    let summary_path = summary_path(out);
    let mut sink = if to_bag {
        Sink::Bag(Box::new(BagWriter::create(out)?))
    } else {
        Sink::Folder {
            dir: out.to_path_buf(),
            color,
            sparse: matches!(frames, Frames::Sequence { .. } | Frames::Bag { .. }),
        }
    };
    let bar = match stream.total {
        Some(n) => progress_bar(progress, n, "complete"),
        None => crate::ui::spinner(progress, "complete"),
    };
    let batch = batch.max(1);
    let mut skipped = Vec::new();
    let mut input_error = None;
    let mut loaded: Option<Loaded> = None;
    let mut completed = 0;
    // Reader -> here (network) -> writer, each a bounded queue: the reader decodes the next
    // frames while the network runs, the writer encodes the last ones.
    let (read_tx, read_rx) = std::sync::mpsc::sync_channel::<Item>(2 * batch);
    let (write_tx, write_rx) = std::sync::mpsc::sync_channel::<WriteJob>(2 * batch);
    let outcome: Result<()> = std::thread::scope(|scope| {
        let items = stream.items;
        scope.spawn(move || {
            for item in items {
                if read_tx.send(item).is_err() {
                    break;
                }
            }
        });
        let writer = scope.spawn(move || -> Result<Sink> {
            for job in write_rx {
                match job {
                    WriteJob::Frame(d) => sink.write(&d, write_std, max_std)?,
                    WriteJob::Copy(m) => sink.copy(&m)?,
                }
            }
            Ok(sink)
        });
        let mut pending: Vec<Input> = Vec::new();
        let run = || -> Result<()> {
            for item in read_rx {
                let input = match item {
                    Item::Frame(input) => input,
                    Item::Copy(m) => {
                        if write_tx.send(WriteJob::Copy(m)).is_err() {
                            return Ok(());
                        }
                        continue;
                    }
                    Item::Damaged(e) => {
                        input_error = Some(e);
                        continue;
                    }
                };
                let frame = input
                    .frame
                    .as_ref()
                    .map_err(Clone::clone)
                    .and_then(|(r, s, _)| check(r, s));
                if let Err(e) = frame {
                    skipped.push((input.id, e));
                    bar.inc(1);
                    continue;
                }
                if loaded.is_none() {
                    let sparse = &input.frame.as_ref().expect("checked").1;
                    let mut l = source.load(device, precision, scale, Some(sparse))?;
                    check_uncertainty(write_std, max_std, &l.predictor())?;
                    if let Loaded::Network(c) = &mut l {
                        // The uncertainty head runs only when its output is asked for.
                        c.set_std(write_std || max_std.is_some());
                    }
                    bar.println(format!("model: {}", l.predictor().name()));
                    loaded = Some(l);
                }
                let l = loaded.as_ref().expect("loaded above");
                let size = |i: &Input| {
                    i.frame
                        .as_ref()
                        .map(|(r, _, _)| (r.width(), r.height()))
                        .ok()
                };
                if pending.first().is_some_and(|p| size(p) != size(&input)) {
                    // None: the writer stopped on an error, which the join below reports.
                    let Some(n) = flush(&mut pending, l, &mut skipped, &write_tx, &bar) else {
                        return Ok(());
                    };
                    completed += n;
                }
                pending.push(input);
                if pending.len() == batch {
                    let Some(n) = flush(&mut pending, l, &mut skipped, &write_tx, &bar) else {
                        return Ok(());
                    };
                    completed += n;
                }
            }
            if let Some(l) = &loaded {
                completed += flush(&mut pending, l, &mut skipped, &write_tx, &bar).unwrap_or(0);
            }
            Ok(())
        };
        let ran = run();
        drop(write_tx);
        let sink = writer.join().expect("the writer thread does not panic")?;
        ran?;
        // With nothing completed the bag is dropped unfinished, which removes it.
        if let Sink::Bag(bag) = sink
            && completed > 0
        {
            bag.finish()?;
        }
        Ok(())
    });
    bar.finish_and_clear();
    outcome?;
    let Some(loaded) = loaded else {
        let first = skipped
            .first()
            .map(|(id, e)| format!("{id}: {e}"))
            .or(input_error.clone())
            .unwrap_or_else(|| "no frames".into());
        return Err(Error::Invalid(format!(
            "none of the {} frames could be read: {first}",
            skipped.len()
        )));
    };
    let seconds = started.elapsed().as_secs_f64();
    let summary = BatchSummary {
        model: loaded.predictor().name(),
        completed,
        skipped,
        seconds,
        frames_per_s: completed as f64 / seconds.max(1e-9),
        input_error,
    };
    write_atomic(
        &summary_path,
        &serde_json::to_vec_pretty(&summary).expect("summary serialises"),
    )?;
    Ok(summary)
}

/// Where [`complete_many`] writes its summary: `OUT/complete.json`, or `OUT.json` beside an
/// output bag `OUT.mcap`.
pub fn summary_path(out: &Path) -> PathBuf {
    if out.extension().is_some_and(|e| e == "mcap") {
        out.with_extension("json")
    } else {
        out.join("complete.json")
    }
}

/// Work for the writer thread.
enum WriteJob {
    Frame(Box<Done>),
    Copy(RawMessage),
}

/// Completes the pending frames (one size) as one batch and hands them to the writer; frames
/// that fail are listed in `skipped`. Returns how many were completed, or None when the writer
/// has stopped (on an error).
fn flush(
    pending: &mut Vec<Input>,
    loaded: &Loaded,
    skipped: &mut Vec<(String, String)>,
    write_tx: &std::sync::mpsc::SyncSender<WriteJob>,
    bar: &indicatif::ProgressBar,
) -> Option<usize> {
    let inputs: Vec<Input> = std::mem::take(pending);
    let frames: Vec<FrameRef> = inputs
        .iter()
        .filter_map(|i| i.frame.as_ref().ok())
        .map(|(rgb, sparse, k)| FrameRef {
            rgb,
            sparse,
            intrinsics: k.as_ref(),
        })
        .collect();
    let one_by_one = |f: &FrameRef| {
        loaded
            .predictor()
            .predict_frame(f)
            .map_err(|e| e.to_string())
    };
    let results: Vec<std::result::Result<Completion, String>> = match loaded.network() {
        Some(c) if frames.len() > 1 => match c.complete(&frames) {
            Ok(v) => v.into_iter().map(Ok).collect(),
            // Frames of one size but other cameras, or a bad frame among them: one at a time.
            Err(Error::Unbatchable(_)) => frames.iter().map(one_by_one).collect(),
            Err(e) => frames.iter().map(|_| Err(e.to_string())).collect(),
        },
        _ => frames.iter().map(one_by_one).collect(),
    };
    drop(frames);
    let mut done = 0;
    for (input, result) in inputs.into_iter().zip(results) {
        bar.inc(1);
        match (result, input.frame) {
            (Ok(completion), Ok((_, sparse, _))) => {
                let job = WriteJob::Frame(Box::new(Done {
                    id: input.id,
                    completion,
                    sparse,
                    bag: input.bag,
                }));
                write_tx.send(job).ok()?;
                done += 1;
            }
            (Err(e), _) | (_, Err(e)) => skipped.push((input.id, e)),
        }
    }
    Some(done)
}

/// `ID.png` (thresholded under `max_std`), `ID_std.png` with `std`, and with `color` a
/// `_color.png` of each.
fn write_outputs(
    out: &Path,
    id: &str,
    completion: &Completion,
    color: bool,
    std: bool,
    max_std: Option<f64>,
) -> Result<()> {
    let dense = UncertaintyOutputs { std: None, max_std }.depth(completion);
    dense.write_png16(&out.join(format!("{id}.png")))?;
    if color {
        let (lo, hi) = depth_range(&[&dense]);
        depthfuse_core::image::write_png_rgb8(
            &out.join(format!("{id}_color.png")),
            dense.width(),
            dense.height(),
            &colorize(&dense, lo, hi, Colormap::Turbo),
        )?;
    }
    if std && completion.std.is_some() {
        let path = out.join(format!("{id}_std.png"));
        let color_path = color.then(|| color_path(&path));
        completion.write_std(&path, color_path.as_deref())?;
    }
    Ok(())
}
