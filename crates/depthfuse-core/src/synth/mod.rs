//! The synthetic scene generator: random indoor rooms and outdoor streets rendered by an analytic
//! ray caster into RGB, dense depth and the planar LIDAR's sparse depth, written in the depthfuse
//! folder format. See `docs/synth.md`.
//!
//! Every frame is a pure function of (seed, index): frame `index` belongs to scene
//! `index / FRAMES_PER_SCENE`, whose layout comes from the scene's own random stream and whose
//! split (train or val) comes from a hash of (seed, scene), so no val scene appears in train; the
//! camera pose, sensor noise and LIDAR noise come from the frame's own stream.
//!
//! One file per subject: what to generate (`config`), the camera search and the rendering of
//! frames and data sets (`render`), the rooms and streets (`generate`), the ray caster
//! ([`scene`]), endless training data ([`dataset`]), the statistics of rendered sets
//! ([`stats`]), the bank of photographs surfaces can wear ([`textures`]) and a depth
//! camera's holes in the ground truth ([`holes`]).

mod config;
pub mod dataset;
mod generate;
pub mod holes;
mod render;
pub mod scene;
pub mod stats;
pub mod textures;

pub use config::{
    CameraRange, FRAMES_PER_SCENE, Lighting, RoomRange, SceneKind, SynthConfig, parse_count_range,
    parse_range,
};
pub use render::{
    MAX_SURFACE_SHARE, MIN_RETURN_SHARE, bench, render, render_frame, try_render, write_dataset,
};
pub use scene::{Camera, Frame, Light, Material, Pattern, Scene, SceneCaster, Shape, View};

#[cfg(test)]
mod tests;
