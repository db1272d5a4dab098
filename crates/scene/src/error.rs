//! Errors of the scene layer.
//!
//! Every variant's `Display` is one line that starts with the file path and
//! names the problem and, where there is one, the glTF object at fault
//! (`node 3 ('arm')`, `mesh 0`, `accessor 7 (POSITION of mesh 0 primitive 1)`).
//! Things the loader can approximate or skip are not errors: they become
//! [`crate::Scene::warnings`].

use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SceneError {
    /// The scene file itself is missing or unreadable.
    #[error("{}: could not be read: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Not parseable as glTF: JSON syntax, GLB container framing, glTF schema
    /// or reference validation (`message` is the parser's).
    #[error("{}: malformed glTF: {message}", path.display())]
    Malformed { path: PathBuf, message: String },

    /// `extensionsRequired` names an extension the loader cannot honour.
    #[error("{}: requires extension '{extension}', which is not supported", path.display())]
    UnsupportedExtension { path: PathBuf, extension: String },

    /// A buffer could not be read, decoded, or is shorter than its `byteLength`.
    /// `location` says where it lives: `('scene.bin')`, `(data URI)`, `(GLB BIN chunk)`.
    #[error("{}: buffer {index} {location} {problem}", path.display())]
    Buffer { path: PathBuf, index: usize, location: String, problem: String },

    /// An accessor (or its buffer view) is of the wrong type or lies outside
    /// its buffer. `usage` says what it was read for.
    #[error("{}: accessor {index} ({usage}): {problem}", path.display())]
    Accessor { path: PathBuf, index: usize, usage: String, problem: String },

    /// A node cannot be placed: non-finite translation/rotation/scale/matrix, a
    /// zero rotation quaternion, or a cycle in the hierarchy.
    #[error("{}: {node}: {problem}", path.display())]
    Node { path: PathBuf, node: String, problem: String },

    /// An animation channel is unusable (the message of
    /// [`sweep_math::anim::TrackError`], or a non-finite / zero-quaternion key).
    #[error("{}: {animation} channel {channel} ({target}): {message}", path.display())]
    Animation { path: PathBuf, animation: String, channel: usize, target: String, message: String },

    /// A texture's image cannot be read or decoded (PNG and JPEG are
    /// supported). `location` says where it lives, as for buffers.
    #[error("{}: image {index} {location} {problem}", path.display())]
    Image { path: PathBuf, index: usize, location: String, problem: String },

    /// The chosen perspective camera has an unusable field of view.
    #[error("{}: {camera}: {problem}", path.display())]
    Camera { path: PathBuf, camera: String, problem: String },

    /// The scene has no perspective camera on any node.
    #[error("{}: no perspective camera in {scene} (the renderer needs a glTF perspective camera on a node)", path.display())]
    NoCamera { path: PathBuf, scene: String },

    /// The only camera(s) in the scene are orthographic.
    #[error(
        "{}: the camera on {node} is orthographic, which is not supported, and {scene} has no perspective camera",
        path.display()
    )]
    OrthographicCamera { path: PathBuf, node: String, scene: String },

    /// The file has no scene to render.
    #[error("{}: the file contains no scene", path.display())]
    NoScene { path: PathBuf },

    /// Nothing renderable remains after skipping what could not be used.
    #[error("{}: nothing to render in {scene}: {detail}", path.display())]
    NoGeometry { path: PathBuf, scene: String, detail: String },
}

impl SceneError {
    /// The file the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            SceneError::Read { path, .. }
            | SceneError::Malformed { path, .. }
            | SceneError::UnsupportedExtension { path, .. }
            | SceneError::Buffer { path, .. }
            | SceneError::Accessor { path, .. }
            | SceneError::Node { path, .. }
            | SceneError::Animation { path, .. }
            | SceneError::Image { path, .. }
            | SceneError::Camera { path, .. }
            | SceneError::NoCamera { path, .. }
            | SceneError::OrthographicCamera { path, .. }
            | SceneError::NoScene { path }
            | SceneError::NoGeometry { path, .. } => path,
        }
    }
}
