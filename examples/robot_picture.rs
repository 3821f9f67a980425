//! A picture of what `complete --bag` wrote: for two frames of OUT.mcap, the camera, the scan
//! projected into it, the completed depth and its standard deviation.
//!
//!     depthfuse synth --kind indoor --count 60 --size 480x640 --bag --out rec.mcap
//!     depthfuse complete --bag rec.mcap --out out.mcap --uncertainty
//!     cargo run --release --example robot_picture -- out.mcap docs/img/robot_bag.png

use anyhow::{Context, Result, bail};
use depthfuse::core::robot::bag::read_topic;
use depthfuse::core::robot::ros::{self, MsgType};
use depthfuse::core::viz::{Colormap, Tile, depth_range, overlay_points, write_panel};
use depthfuse::core::{DepthMap, Rgb};
use depthfuse::infer::batch::bag_topics;
use std::path::Path;

fn images(bag: &Path, topic: &str) -> Result<Vec<ros::Image>> {
    read_topic(bag, topic)?
        .iter()
        .map(|m| Ok(ros::decode_image(&m.data)?))
        .collect::<Result<_>>()
        .with_context(|| format!("{}: {topic}", bag.display()))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [bag, out] = &args[..] else {
        bail!("usage: robot_picture OUT.mcap PICTURE.png");
    };
    let bag = Path::new(bag);
    let depth = images(bag, bag_topics::DEPTH)?;
    let sparse = images(bag, bag_topics::SPARSE)?;
    let std = images(bag, bag_topics::STD)?;
    // The camera topic: the one copied Image or CompressedImage topic that is not depthfuse's.
    let camera: Vec<(ros::Header, Rgb)> = ["/camera/image_raw", "/camera/image_raw/compressed"]
        .iter()
        .flat_map(|t| read_topic(bag, t).unwrap_or_default())
        .map(|m| match m.kind {
            MsgType::CompressedImage => {
                let c = ros::decode_compressed_image(&m.data)?;
                Ok((c.header.clone(), c.to_rgb()?))
            }
            _ => {
                let i = ros::decode_image(&m.data)?;
                Ok((i.header.clone(), i.to_rgb()?))
            }
        })
        .collect::<depthfuse::core::Result<_>>()?;
    if depth.is_empty() || camera.is_empty() {
        bail!("{}: no completed frames or no camera images", bag.display());
    }
    let mut rows = Vec::new();
    for i in [0, depth.len() / 2] {
        let stamp = depth[i].header.stamp;
        let at = |v: &[ros::Image]| -> Result<DepthMap> {
            let m = v
                .iter()
                .find(|m| m.header.stamp == stamp)
                .context("a topic misses a frame")?;
            Ok(m.to_depth()?)
        };
        let (d, s) = (at(&depth)?, at(&sparse)?);
        let rgb = &camera
            .iter()
            .find(|(h, _)| h.stamp == stamp)
            .context("no camera image")?
            .1;
        let (lo, hi) = depth_range(&[&d]);
        let t = format!("{:.3} s", stamp.secs());
        let mut row = vec![
            Tile::from_rgb(rgb, format!("camera {t}")),
            Tile::new(
                rgb.width(),
                rgb.height(),
                overlay_points(rgb, &s, lo, hi, Colormap::Turbo)?,
                "scan projected",
            )?,
            Tile::from_depth(&d, lo, hi, Colormap::Turbo, "completed depth (32FC1)"),
        ];
        if !std.is_empty() {
            let sd = at(&std)?;
            row.push(Tile::from_depth(
                &sd,
                0.0,
                depth_range(&[&sd]).1,
                Colormap::Viridis,
                "std (m)",
            ));
        }
        rows.push(row);
    }
    write_panel(Path::new(out), &rows, 4)?;
    println!("wrote {out}");
    Ok(())
}
