//! The perspective camera (conventions.md, "Animation": a glTF perspective
//! camera on a node, looking down its −Z).

use ::gltf::json;
use ::gltf::json::validation::Checked;
use sweep_math::{AnimatedTransform, NodeMotion};

use super::{Loader, label};
use crate::error::SceneError;
use crate::model::Camera;

impl Loader<'_> {
    pub(super) fn visit_camera(
        &mut self,
        n: usize,
        c: usize,
        chain: &[NodeMotion],
        camera: &mut Option<Camera>,
        orthographic: &mut Vec<String>,
    ) -> Result<(), SceneError> {
        let root = self.root;
        let cam = root.cameras.get(c).ok_or_else(|| self.malformed(format!("camera {c} does not exist")))?;
        let clabel = format!("{} on {}", label("camera", c, cam.name.as_deref()), self.node_label(n));
        let perspective = match (&cam.type_, &cam.perspective) {
            (Checked::Valid(json::camera::Type::Perspective), Some(p)) => p,
            (Checked::Valid(json::camera::Type::Orthographic), _) => {
                orthographic.push(self.node_label(n));
                return Ok(());
            }
            _ => return Err(self.malformed(format!("{clabel}: camera type and projection object do not match"))),
        };
        if camera.is_some() {
            return Ok(());
        }
        let yfov = perspective.yfov;
        if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
            return Err(SceneError::Camera {
                path: self.path.to_path_buf(),
                camera: clabel,
                problem: format!("yfov {yfov} is not in (0, π) radians"),
            });
        }
        let name = cam
            .name
            .clone()
            .or_else(|| root.nodes[n].name.clone())
            .unwrap_or_else(|| format!("camera{c}"));
        self.aspect_ratio = match perspective.aspect_ratio {
            Some(a) if a.is_finite() && a > 0.0 => Some(a),
            Some(a) => {
                self.warn(format!("{clabel}: aspectRatio {a} is not a positive number: ignored"));
                None
            }
            None => None,
        };
        *camera = Some(Camera { name, yfov, transform: AnimatedTransform::new(chain.to_vec()) });
        Ok(())
    }
}
