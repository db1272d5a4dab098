//! Mesh nodes and their primitives: triangles in object space, with the
//! skips and repairs the module docs list.

use ::gltf::json;
use ::gltf::json::validation::Checked;
use glam::Vec3;
use sweep_math::{AnimatedTransform, NodeMotion};

use super::{Loader, plural};
use crate::error::SceneError;
use crate::model::{Instance, Mesh};
use crate::watertight;

impl Loader<'_> {
    pub(super) fn visit_mesh(&mut self, n: usize, m: usize, chain: &[NodeMotion]) -> Result<(), SceneError> {
        let root = self.root;
        let node = &root.nodes[n];
        let mesh = root.meshes.get(m).ok_or_else(|| self.malformed(format!("mesh {m} does not exist")))?;
        let has_targets = mesh.primitives.iter().any(|p| p.targets.as_ref().is_some_and(|t| !t.is_empty()));
        let weights = node.weights.as_ref().or(mesh.weights.as_ref());
        if has_targets && weights.is_some_and(|w| w.iter().any(|&x| x != 0.0)) && self.morph_warned.insert(m) {
            let msg = format!(
                "{}: morph targets ignored (not supported): the base shape is drawn",
                self.mesh_label(m)
            );
            self.warn(msg);
        }
        let several = mesh.primitives.len() > 1;
        let node_name = node.name.clone().unwrap_or_else(|| format!("node{n}"));
        for p in 0..mesh.primitives.len() {
            let index = match self.primitive_map.get(&(m, p)) {
                Some(x) => *x,
                None => {
                    let x = self.primitive(m, p)?;
                    self.primitive_map.insert((m, p), x);
                    x
                }
            };
            if let Some(mesh_index) = index {
                let name = if several { format!("{node_name}/{p}") } else { node_name.clone() };
                self.instances.push(Instance { name, mesh: mesh_index, transform: AnimatedTransform::new(chain.to_vec()) });
            }
        }
        Ok(())
    }

    // ------------------------------------------------------------- geometry

    /// Convert one primitive; `None` when it is skipped (with one warning).
    fn primitive(&mut self, m: usize, p: usize) -> Result<Option<u32>, SceneError> {
        use json::mesh::{Mode, Semantic};
        let root = self.root;
        let mesh = &root.meshes[m];
        let prim = &mesh.primitives[p];
        let plabel = format!("{} primitive {p}", self.mesh_label(m));

        let mode = match prim.mode {
            Checked::Valid(mode) => mode,
            Checked::Invalid => return Err(self.malformed(format!("{plabel}: unknown mode"))),
        };
        if mode != Mode::Triangles {
            let name = match mode {
                Mode::Points => "POINTS",
                Mode::Lines => "LINES",
                Mode::LineLoop => "LINE_LOOP",
                Mode::LineStrip => "LINE_STRIP",
                Mode::TriangleStrip => "TRIANGLE_STRIP",
                Mode::TriangleFan => "TRIANGLE_FAN",
                Mode::Triangles => "TRIANGLES",
            };
            return Ok(self.skip(format!("{plabel}: mode {name} is not supported (only TRIANGLES): skipped")));
        }

        let Some(pos_acc) = prim.attributes.get(&Checked::Valid(Semantic::Positions)) else {
            return Ok(self.skip(format!("{plabel}: has no POSITION attribute: skipped")));
        };
        let flat = self.read_f32(pos_acc.value(), &format!("POSITION of {plabel}"), json::accessor::Type::Vec3)?;
        let mut positions: Vec<Vec3> = flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let vcount = positions.len();
        if u32::try_from(vcount).is_err() {
            return Ok(self.skip(format!("{plabel}: more than 2³² vertices: skipped")));
        }
        let mut notes: Vec<String> = Vec::new();
        let mut normals: Option<Vec<Vec3>> = match prim.attributes.get(&Checked::Valid(Semantic::Normals)) {
            Some(acc) => {
                let flat = self.read_f32(acc.value(), &format!("NORMAL of {plabel}"), json::accessor::Type::Vec3)?;
                Some(flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect())
            }
            None => None,
        };
        // TEXCOORD_0, _1, … as long as they are consecutive (glTF 2.0
        // §3.7.2.1: sets are numbered from 0 without gaps).
        let mut uvs: Vec<Vec<[f32; 2]>> = Vec::new();
        while let Some(acc) = prim.attributes.get(&Checked::Valid(Semantic::TexCoords(uvs.len() as u32))) {
            let usage = format!("TEXCOORD_{} of {plabel}", uvs.len());
            let flat = self.read_f32(acc.value(), &usage, json::accessor::Type::Vec2)?;
            uvs.push(flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect());
        }
        let tangents_in: Option<Vec<[f32; 4]>> = match prim.attributes.get(&Checked::Valid(Semantic::Tangents)) {
            Some(acc) => {
                let flat = self.read_f32(acc.value(), &format!("TANGENT of {plabel}"), json::accessor::Type::Vec4)?;
                Some(flat.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
            }
            None => None,
        };
        let mut tangents_in = tangents_in.filter(|t| t.len() == vcount);
        for (n, set) in uvs.iter_mut().enumerate() {
            if set.len() != vcount {
                notes.push(format!("ignored TEXCOORD_{n} ({} coordinates for {vcount} vertices)", set.len()));
                set.clear();
                set.resize(vcount, [0.0, 0.0]);
            } else if set.iter().any(|c| !(c[0].is_finite() && c[1].is_finite())) {
                notes.push(format!("non-finite TEXCOORD_{n} values read as (0, 0)"));
                for c in set.iter_mut() {
                    if !(c[0].is_finite() && c[1].is_finite()) {
                        *c = [0.0, 0.0];
                    }
                }
            }
        }
        let indices: Vec<u32> = match prim.indices {
            Some(acc) => self.read_indices(acc.value(), &format!("indices of {plabel}"))?,
            None => (0..vcount as u32).collect(),
        };

        let (mut oor, mut nonfinite, mut degenerate) = (0usize, 0usize, 0usize);
        let finite: Vec<bool> = positions.iter().map(|v| v.is_finite()).collect();
        let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(indices.len() / 3);
        for t in indices.chunks_exact(3) {
            let tri = [t[0], t[1], t[2]];
            if tri.iter().any(|&i| i as usize >= vcount) {
                oor += 1;
                continue;
            }
            if tri.iter().any(|&i| !finite[i as usize]) {
                nonfinite += 1;
                continue;
            }
            let [a, b, c] = tri.map(|i| positions[i as usize]);
            let cross = (b - a).cross(c - a);
            let area2 = cross.length_squared();
            if !(area2 > 0.0 && area2.is_finite()) {
                degenerate += 1;
                continue;
            }
            triangles.push(tri);
        }
        let mut dropped = Vec::new();
        if nonfinite > 0 {
            dropped.push(format!("{} with non-finite vertices", plural(nonfinite, "triangle")));
        }
        if degenerate > 0 {
            dropped.push(format!("{} with zero area", plural(degenerate, "triangle")));
        }
        if oor > 0 {
            dropped.push(format!("{} with out-of-range indices", plural(oor, "triangle")));
        }
        if !dropped.is_empty() {
            notes.push(format!("dropped {}", dropped.join(", ")));
        }
        let trailing = indices.len() % 3;
        if trailing > 0 {
            notes.push(format!("ignored {} that do not make a triangle", plural(trailing, "trailing index")));
        }

        // Remove non-finite vertices so no NaN survives anywhere in the mesh.
        if finite.iter().any(|f| !f) {
            let mut remap = vec![u32::MAX; vcount];
            let mut kept_pos = Vec::new();
            let mut kept_nrm = normals.as_ref().filter(|v| v.len() == vcount).map(|_| Vec::new());
            let mut kept_uv: Vec<Vec<[f32; 2]>> = vec![Vec::new(); uvs.len()];
            let mut kept_tan = tangents_in.as_ref().map(|_| Vec::new());
            for tri in &mut triangles {
                for i in tri.iter_mut() {
                    let old = *i as usize;
                    if remap[old] == u32::MAX {
                        remap[old] = kept_pos.len() as u32;
                        kept_pos.push(positions[old]);
                        for (k, set) in kept_uv.iter_mut().zip(&uvs) {
                            k.push(set[old]);
                        }
                        if let (Some(k), Some(tv)) = (kept_tan.as_mut(), tangents_in.as_ref()) {
                            k.push(tv[old]);
                        }
                        if let (Some(k), Some(nv)) = (kept_nrm.as_mut(), normals.as_ref()) {
                            k.push(nv[old]);
                        }
                    }
                    *i = remap[old];
                }
            }
            positions = kept_pos;
            uvs = kept_uv;
            tangents_in = kept_tan;
            if normals.is_some() {
                normals = kept_nrm.or(normals);
            }
        }

        if let Some(nv) = normals.take() {
            if nv.len() != positions.len() {
                notes.push(format!(
                    "ignored NORMAL ({} normals for {} vertices)",
                    nv.len(),
                    positions.len()
                ));
            } else {
                let mut used = vec![false; nv.len()];
                for t in &triangles {
                    for &i in t {
                        used[i as usize] = true;
                    }
                }
                let bad = nv
                    .iter()
                    .zip(&used)
                    .filter(|(v, u)| **u && !(v.is_finite() && v.length_squared() > 0.0 && v.length_squared().is_finite()))
                    .count();
                if bad > 0 {
                    notes.push(format!("ignored NORMAL ({} non-finite or zero)", plural(bad, "normal")));
                } else {
                    normals = Some(nv.into_iter().map(|v| v.normalize_or(Vec3::Z)).collect());
                }
            }
        }

        if triangles.is_empty() {
            notes.push("no triangles left: skipped".into());
            return Ok(self.skip(format!("{plabel}: {}", notes.join("; "))));
        }
        if !notes.is_empty() {
            self.warn(format!("{plabel}: {}", notes.join("; ")));
        }

        let mesh_name = mesh.name.clone().unwrap_or_else(|| format!("mesh{m}"));
        let name = if mesh.primitives.len() > 1 { format!("{mesh_name}/{p}") } else { mesh_name };
        let material = self.material(prim.material.map(|i| i.value()), &name, || watertight::classify(&positions, &triangles))?;
        let mut mesh = Mesh { name, positions, normals, triangles, material, uvs, tangents: None };
        if let Some(t) = self.textures.of(material) {
            let refs = [t.base_color, t.metallic_roughness, t.emissive, t.normal.map(|n| n.0)];
            let mut missing: Vec<u32> = refs.iter().flatten().map(|r| r.tex_coord).filter(|&n| n as usize >= mesh.uvs.len()).collect();
            missing.dedup();
            for n in missing {
                self.warn(format!("{plabel}: its material reads TEXCOORD_{n}, which it lacks: the texel at uv (0, 0) is used"));
            }
        }
        if let Some((t, _)) = self.textures.of(material).and_then(|t| t.normal) {
            let (tangents, note) = crate::tangents::corner_tangents(&mesh, t.tex_coord, tangents_in.as_deref());
            if let Some(note) = note {
                self.warn(format!("{plabel}: {note}"));
            }
            mesh.tangents = tangents;
        }
        self.meshes.push(mesh);
        Ok(Some((self.meshes.len() - 1) as u32))
    }

    fn skip(&mut self, msg: String) -> Option<u32> {
        self.skipped.push(msg.clone());
        self.warn(msg);
        None
    }
}
