//! Animation channels and the motion of each node (its rest TRS plus the
//! tracks that animate it; conventions.md, "Animation").

use ::gltf::json;
use ::gltf::json::validation::Checked;
use glam::{Affine3A, Mat4, Quat, Vec3};
use sweep_math::anim::TrackError;
use sweep_math::{Interpolation, NodeMotion, Track, Trs};

use super::{Loader, label, plural};
use crate::error::SceneError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) enum Prop {
    Translation,
    Rotation,
    Scale,
}

impl Prop {
    fn name(self) -> &'static str {
        match self {
            Prop::Translation => "translation",
            Prop::Rotation => "rotation",
            Prop::Scale => "scale",
        }
    }
}

/// One animation channel, by index.
#[derive(Clone, Copy, Debug)]
pub(super) struct ChannelRef {
    pub(super) animation: usize,
    pub(super) channel: usize,
    pub(super) sampler: usize,
}

impl Loader<'_> {
    /// Index every animation channel by (node, property); a later channel on
    /// the same pair replaces an earlier one.
    pub(super) fn collect_channels(&mut self) -> Result<(), SceneError> {
        let root = self.root;
        let mut weights = 0usize;
        let mut unknown = 0usize;
        for (a, anim) in root.animations.iter().enumerate() {
            for (c, ch) in anim.channels.iter().enumerate() {
                let node = ch.target.node.value();
                if node >= root.nodes.len() {
                    return Err(self.malformed(format!(
                        "animations[{a}].channels[{c}].target.node: node {node} does not exist"
                    )));
                }
                let sampler = ch.sampler.value();
                if sampler >= anim.samplers.len() {
                    return Err(self.malformed(format!(
                        "animations[{a}].channels[{c}].sampler: sampler {sampler} does not exist"
                    )));
                }
                let prop = match ch.target.path {
                    Checked::Valid(json::animation::Property::Translation) => Prop::Translation,
                    Checked::Valid(json::animation::Property::Rotation) => Prop::Rotation,
                    Checked::Valid(json::animation::Property::Scale) => Prop::Scale,
                    Checked::Valid(json::animation::Property::MorphTargetWeights) => {
                        weights += 1;
                        continue;
                    }
                    Checked::Invalid => {
                        unknown += 1;
                        continue;
                    }
                };
                let new = ChannelRef { animation: a, channel: c, sampler };
                if let Some(old) = self.channels.insert((node, prop), new) {
                    let msg = format!(
                        "{} channel {c} replaces {} channel {} on {} {}",
                        label("animation", a, anim.name.as_deref()),
                        label("animation", old.animation, root.animations[old.animation].name.as_deref()),
                        old.channel,
                        self.node_label(node),
                        prop.name()
                    );
                    self.warn(msg);
                }
            }
        }
        if weights > 0 {
            self.warn(format!(
                "{} on morph target weights ignored (morph targets are not supported)",
                plural(weights, "animation channel")
            ));
        }
        if unknown > 0 {
            self.warn(format!("{} with an unknown target property ignored", plural(unknown, "animation channel")));
        }
        Ok(())
    }

    /// Key times, flat output components and interpolation of a channel's sampler.
    fn sampler_data(
        &self,
        cref: ChannelRef,
        want: json::accessor::Type,
        target: &str,
    ) -> Result<(Vec<f32>, Vec<f32>, Interpolation), SceneError> {
        let anim = &self.root.animations[cref.animation];
        let alabel = label("animation", cref.animation, anim.name.as_deref());
        let sampler = anim.samplers.get(cref.sampler).ok_or_else(|| {
            self.malformed(format!("{alabel} channel {}: sampler {} does not exist", cref.channel, cref.sampler))
        })?;
        let interpolation = match sampler.interpolation {
            Checked::Valid(json::animation::Interpolation::Linear) => Interpolation::Linear,
            Checked::Valid(json::animation::Interpolation::Step) => Interpolation::Step,
            Checked::Valid(json::animation::Interpolation::CubicSpline) => Interpolation::CubicSpline,
            Checked::Invalid => {
                return Err(self.malformed(format!("{alabel} sampler {}: unknown interpolation", cref.sampler)));
            }
        };
        let times = self.read_f32(
            sampler.input.value(),
            &format!("key times of {alabel} sampler {} for {target}", cref.sampler),
            json::accessor::Type::Scalar,
        )?;
        let values = self.read_f32(
            sampler.output.value(),
            &format!("key values of {alabel} sampler {} for {target}", cref.sampler),
            want,
        )?;
        Ok((times, values, interpolation))
    }

    fn animation_error(&self, cref: ChannelRef, target: &str, message: String) -> SceneError {
        let anim = &self.root.animations[cref.animation];
        SceneError::Animation {
            path: self.path.to_path_buf(),
            animation: label("animation", cref.animation, anim.name.as_deref()),
            channel: cref.channel,
            target: target.to_string(),
            message,
        }
    }

    fn vec3_track(&mut self, cref: ChannelRef, target: &str) -> Result<Track<Vec3>, SceneError> {
        let (times, flat, interp) = self.sampler_data(cref, json::accessor::Type::Vec3, target)?;
        let per_key = if interp == Interpolation::CubicSpline { 3 } else { 1 };
        let values: Vec<Vec3> = flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(self.animation_error(cref, target, TrackError::NonFinite { index: i / per_key }.to_string()));
        }
        let track = Track::new(times, values, interp).map_err(|e| self.animation_error(cref, target, e.to_string()))?;
        self.note_end(&track.times);
        Ok(track)
    }

    fn quat_track(&mut self, cref: ChannelRef, target: &str) -> Result<Track<Quat>, SceneError> {
        let (times, flat, interp) = self.sampler_data(cref, json::accessor::Type::Vec4, target)?;
        let cubic = interp == Interpolation::CubicSpline;
        let per_key = if cubic { 3 } else { 1 };
        let mut values: Vec<Quat> = flat.chunks_exact(4).map(|c| Quat::from_array([c[0], c[1], c[2], c[3]])).collect();
        for (i, q) in values.iter_mut().enumerate() {
            if !q.is_finite() {
                return Err(self.animation_error(cref, target, TrackError::NonFinite { index: i / per_key }.to_string()));
            }
            let is_value = !cubic || i % 3 == 1;
            if is_value {
                let len = q.length();
                if len.is_finite() && len > 1e-12 {
                    *q /= len;
                } else {
                    return Err(self.animation_error(
                        cref,
                        target,
                        format!("animation key {} is a zero quaternion, not a rotation", i / per_key),
                    ));
                }
            }
        }
        let track = Track::new(times, values, interp).map_err(|e| self.animation_error(cref, target, e.to_string()))?;
        self.note_end(&track.times);
        Ok(track)
    }

    fn note_end(&mut self, times: &[f32]) {
        if let Some(&t) = times.last() {
            self.animation_end = self.animation_end.max(t);
        }
    }

    // ---------------------------------------------------------------- nodes

    /// The node's rest transform plus its animation channels (cached).
    pub(super) fn node_motion(&mut self, n: usize) -> Result<NodeMotion, SceneError> {
        if let Some(Some(m)) = self.motions.get(n) {
            return Ok(m.clone());
        }
        let root = self.root;
        let node = &root.nodes[n];
        let nlabel = self.node_label(n);
        let node_err = |problem: String| SceneError::Node { path: self.path.to_path_buf(), node: nlabel.clone(), problem };

        let tr = self.channels.get(&(n, Prop::Translation)).copied();
        let ro = self.channels.get(&(n, Prop::Rotation)).copied();
        let sc = self.channels.get(&(n, Prop::Scale)).copied();
        let animated = tr.is_some() || ro.is_some() || sc.is_some();

        let mut motion = if let Some(m) = node.matrix {
            if let Some(i) = m.iter().position(|x| !x.is_finite()) {
                return Err(node_err(format!("matrix element {i} is not finite")));
            }
            if m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0 {
                let msg = format!("{nlabel}: matrix has a projective bottom row: treated as affine");
                self.warn(msg);
            }
            let affine = Affine3A::from_mat4(Mat4::from_cols_array(&m));
            let (s, r, t) = affine.to_scale_rotation_translation();
            let decomposed = s.is_finite() && r.is_finite() && t.is_finite();
            if animated && !decomposed {
                return Err(node_err(
                    "is animated, but its matrix cannot be decomposed into translation, rotation and scale".into(),
                ));
            }
            let rest = if decomposed { Trs { translation: t, rotation: r, scale: s } } else { Trs::default() };
            NodeMotion { rest_matrix: affine, rest, translation: None, rotation: None, scale: None }
        } else {
            let t = Vec3::from_array(node.translation.unwrap_or([0.0; 3]));
            let s = Vec3::from_array(node.scale.unwrap_or([1.0; 3]));
            let r = Quat::from_array(node.rotation.as_ref().map_or([0.0, 0.0, 0.0, 1.0], |q| q.0));
            if !t.is_finite() {
                return Err(node_err(format!("translation {:?} is not finite", t.to_array())));
            }
            if !s.is_finite() {
                return Err(node_err(format!("scale {:?} is not finite", s.to_array())));
            }
            if !r.is_finite() {
                return Err(node_err(format!("rotation {:?} is not finite", r.to_array())));
            }
            let len = r.length();
            if len.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
                return Err(node_err("rotation is a zero quaternion, not a rotation".into()));
            }
            NodeMotion::from_trs(Trs { translation: t, rotation: r / len, scale: s })
        };

        if let Some(c) = tr {
            motion.translation = Some(self.vec3_track(c, &format!("{nlabel} translation"))?);
        }
        if let Some(c) = ro {
            motion.rotation = Some(self.quat_track(c, &format!("{nlabel} rotation"))?);
        }
        if let Some(c) = sc {
            motion.scale = Some(self.vec3_track(c, &format!("{nlabel} scale"))?);
        }
        if node.skin.is_some() {
            self.warn(format!("{nlabel}: skin ignored (skinning is not supported): the mesh is drawn in its bind shape"));
        }
        self.motions[n] = Some(motion.clone());
        Ok(motion)
    }
}
