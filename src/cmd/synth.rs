//! `depthfuse synth`: a synthetic dataset in the folder format, its statistics (`--stats`), a
//! robot's recording (`--sequence`) or a ROS 2 bag (`--bag`).

use clap::Args;
use depthfuse::error::Result;
use depthfuse::ui::progress_bar;
use depthfuse_core::DepthMap;
use depthfuse_core::Size;
use depthfuse_core::synth::Lighting;
use depthfuse_core::synth::textures::TextureMode;
use depthfuse_core::synth::{SceneKind, SynthConfig, parse_count_range, parse_range};
use depthfuse_core::viz::{Colormap, Tile, depth_range, overlay_points, write_panel};
use std::path::{Path, PathBuf};

/// Flags of `depthfuse synth`.
#[derive(Args)]
pub struct SynthArgs {
    /// Scene family.
    #[arg(long)]
    kind: SceneKind,
    /// Number of frames (train + val).
    #[arg(long)]
    count: usize,
    /// Seed: the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Image size HxW (default 240x320 indoor, 192x640 outdoor).
    #[arg(long)]
    size: Option<Size>,
    /// Planar LIDAR spec, the part after `lidar:` (default: the scene kind's preset); see docs/lidar.md.
    #[arg(long)]
    lidar: Option<depthfuse_core::lidar::LidarSpec>,
    /// Fraction of scenes held out for val.
    #[arg(long, default_value_t = 0.2)]
    val_fraction: f32,
    /// Rooms: the camera's height above the floor, metres, LOW..HIGH (default 0.6..1.8).
    #[arg(long, value_parser = |v: &str| parse_range(v, "camera-height"))]
    camera_height: Option<(f32, f32)>,
    /// Rooms: the camera's pitch, degrees looking down, LOW..HIGH (default -10..25).
    #[arg(long, value_parser = |v: &str| parse_range(v, "camera-pitch"), allow_hyphen_values = true)]
    camera_pitch: Option<(f32, f32)>,
    /// Rooms: each side of the main room, metres, LOW..HIGH (default 3..7.5).
    #[arg(long, value_parser = |v: &str| parse_range(v, "room-side"))]
    room_side: Option<(f32, f32)>,
    /// Rooms: the pieces of furniture and clutter tried, LOW..HIGH (default 5..24; each is kept
    /// only where it fits).
    #[arg(long, value_parser = |v: &str| parse_count_range(v, "furniture"))]
    furniture: Option<(usize, usize)>,
    /// Surface textures: procedural, photo (photographs and patterns from the bank `make
    /// setup` installs) or mixed.
    #[arg(long, default_value = "procedural", value_parser = |v: &str| TextureMode::parse(v))]
    textures: TextureMode,
    /// Rooms: preset (one white lamp) or varied (tinted lamps, 1-3 of them, a wider ambient range).
    #[arg(long, default_value = "preset", value_parser = |v: &str| Lighting::parse(v))]
    lighting: Lighting,
    /// Also write a picture of a few frames (rgb | depth | LIDAR points) to this PNG.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Measure the --count frames instead of writing them: depth histogram, edges, LIDAR returns,
    /// classical baselines; prints a table and writes OUT/stats.json and OUT/stats.md.
    #[arg(long)]
    stats: bool,
    /// Write a robot's recording instead of a dataset: OUT/images/STAMP.png at 30 Hz, each with
    /// its planar scan 13 ms later in OUT/scans.jsonl, OUT/camera_info.yaml and
    /// OUT/laser_to_camera.yaml (the input of `complete --sequence` and `project`).
    #[arg(long, conflicts_with = "stats")]
    sequence: bool,
    /// Write a ROS 2 bag (MCAP) to OUT instead: a camera panning in one scene, --count frames
    /// at 30 Hz on /camera/image_raw with /camera/camera_info, the planar LIDAR on /scan at
    /// --lidar-hz on its own clock, the mounts on /tf_static, the true depth on /synth/depth;
    /// and the LIDAR's mount beside it as OUT.laser_to_camera.yaml (for `ros --transform`).
    #[arg(long, conflicts_with_all = ["stats", "sequence"])]
    bag: bool,
    /// With --bag: the LIDAR's rate, Hz.
    #[arg(long, default_value_t = 15.0, requires = "bag")]
    lidar_hz: f64,
}

impl SynthArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let Size {
            height: h,
            width: w,
        } = self.size.unwrap_or(default_size(self.kind));
        let mut cfg = SynthConfig {
            width: w,
            height: h,
            val_fraction: self.val_fraction,
            textures: self.textures,
            lighting: self.lighting,
            ..SynthConfig::new(self.kind, 0, 0, self.seed)
        };
        if let Some(spec) = &self.lidar {
            cfg.lidar = spec.clone();
        }
        if let Some(h) = self.camera_height {
            cfg.camera.height = h;
        }
        if let Some(p) = self.camera_pitch {
            cfg.camera.pitch = p;
        }
        if let Some(side) = self.room_side {
            cfg.room.side = side;
        }
        if let Some(pieces) = self.furniture {
            cfg.room.furniture = pieces;
        }
        cfg.validate()?;
        if self.bag {
            let b = depthfuse_core::robot::bag::write_synthetic(
                &cfg,
                self.count as f64 / 30.0,
                self.lidar_hz,
                &self.out,
            )?;
            // The mount also as a file, for `ros --transform` and robots without tf.
            let mount = self.out.with_extension("laser_to_camera.yaml");
            depthfuse_core::robot::sequence::write_laser_to_camera(&cfg, &mount)?;
            println!(
                "wrote a ROS 2 bag of {} frames ({h}x{w}, 30 Hz) and {} scans ({} Hz) to {}, and the LIDAR's mount to {}",
                b.images,
                b.scans,
                self.lidar_hz,
                self.out.display(),
                mount.display()
            );
            return Ok(());
        }
        if self.sequence {
            let n = depthfuse_core::robot::sequence::write_synthetic(&cfg, self.count, &self.out)?;
            println!(
                "wrote a sequence of {n} frames ({h}x{w}) to {}",
                self.out.display()
            );
            return Ok(());
        }
        if self.stats {
            println!("{}", stats(&cfg, self.count, &self.out)?);
            return Ok(());
        }
        let manifest = depthfuse::ui::synthesise(&cfg, self.count, &self.out, true)?;
        if let Some(p) = &self.preview {
            preview(&cfg, 3, p)?;
            println!("preview: {}", p.display());
        }
        println!(
            "wrote {} train + {} val frames ({h}x{w}) to {}",
            manifest.train,
            manifest.val,
            self.out.display()
        );
        if manifest.val == 0 || manifest.train == 0 {
            eprintln!(
                "warning: a split is empty (scenes are assigned whole, {} frames each): raise --count or adjust --val-fraction",
                depthfuse_core::synth::FRAMES_PER_SCENE
            );
        }
        Ok(())
    }
}

/// The default image size per scene kind: NYU-like 4:3, KITTI-like ~3.3:1.
fn default_size(kind: SceneKind) -> Size {
    match kind {
        SceneKind::Indoor => Size::new(240, 320),
        SceneKind::Outdoor => Size::new(192, 640),
    }
}

/// Measures `count` frames of `cfg` ([`depthfuse_core::synth::stats`]) with a progress bar, writes
/// `out/stats.json` and `out/stats.md`, and returns the Markdown table.
fn stats(cfg: &SynthConfig, count: usize, out: &Path) -> Result<String> {
    let bar = progress_bar(true, count as u64, "stats");
    let stats = depthfuse_core::synth::stats::compute(cfg, count, &|| bar.inc(1))?;
    bar.finish_and_clear();
    std::fs::create_dir_all(out).map_err(|e| depthfuse_core::Error::io(out, e))?;
    let table = stats.to_markdown();
    let json = serde_json::to_vec_pretty(&stats).expect("stats serialise");
    depthfuse_core::image::write_atomic(&out.join("stats.json"), &json)?;
    depthfuse_core::image::write_atomic(&out.join("stats.md"), table.as_bytes())?;
    Ok(table)
}

/// Writes a picture of the first `rows` frames of a synthetic set: rgb | colourised depth |
/// LIDAR points over the image (what the README shows).
fn preview(cfg: &SynthConfig, rows: usize, path: &Path) -> Result<()> {
    let mut grid = Vec::new();
    // Frames of different scenes (each scene has FRAMES_PER_SCENE views).
    for k in 0..rows {
        let s =
            depthfuse_core::synth::try_render(cfg, k * depthfuse_core::synth::FRAMES_PER_SCENE)?;
        let (lo, hi) = depth_range(&[&s.depth]);
        let sparse = s
            .sparse
            .clone()
            .unwrap_or_else(|| DepthMap::zeros(s.depth.width(), s.depth.height()));
        let points = sparse.count_valid();
        grid.push(vec![
            Tile::from_rgb(&s.rgb, format!("rgb {}", s.id)),
            Tile::from_depth(
                &s.depth,
                lo,
                hi,
                Colormap::Turbo,
                format!("depth {lo:.1}-{hi:.1} m"),
            ),
            Tile::new(
                s.rgb.width(),
                s.rgb.height(),
                overlay_points(&s.rgb, &sparse, lo, hi, Colormap::Turbo)?,
                format!("LIDAR {points} points"),
            )?,
        ]);
    }
    Ok(write_panel(path, &grid, 4)?)
}
