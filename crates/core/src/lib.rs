#![warn(missing_docs)]
//! L3, the rendering core: everything an integrator queries and returns,
//! and the one small interface every integrator implements. It knows no
//! integrator: `sweep-integrators` sits above it, the worker and the
//! coordinator talk to [`Integrator`] only.
//!
//! * [`settings`]: what a render depends on besides the scene;
//! * [`timeline`]: the one owner of frame ↔ time and of shutter sampling;
//! * [`camera`]: image point → ray at a time, and back;
//! * [`world`]: scene + acceleration + lights + camera, and its per-window views;
//! * [`path`]: light paths as the Markov chains see them;
//! * [`task`]: task keys, task results and their merge;
//! * [`sparse`]: a frame's deposits where they landed (window frames of a task result);
//! * [`integrator`]: prepare once per job, run a task, describe its statistics.

pub mod camera;
pub mod frame_cache;
pub mod integrator;
pub mod packed;
pub mod path;
pub mod settings;
pub mod sparse;
pub mod task;
pub mod timeline;
pub mod world;

pub use camera::CameraModel;
pub use integrator::{Integrator, PrepareError, PreparedSummary};
pub use settings::{AlphaMode, DirectMode, IntegratorKind, KernelSpace, PmcerSettings, RadiiUnit, RenderSettings, SamplerKind};
pub use sparse::SparseFrame;
pub use task::{Counters, FrameShare, TaskKey, TaskResult, TaskStats};
pub use timeline::Timeline;
pub use world::World;
