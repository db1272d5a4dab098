//! Whether a triangle mesh is closed (watertight), the test that decides
//! if glass without `KHR_materials_volume` is read as a solid
//! ([`crate::glass`]).
//!
//! Exporters split vertices wherever a normal or UV seam runs (Blender's
//! glTF exporter writes a cube as 24 vertices, four per face), so the
//! index buffer alone says nothing about connectivity: vertices are first
//! welded where their positions are bit-for-bit equal (−0 and +0 are one
//! position). A seam's copies are copies of the same floats, so exact
//! equality is what the exporter guarantees; a tolerance would also weld
//! vertices that are merely close, which is a modelling gap, not a seam.
//!
//! The mesh is **closed** when, after welding, every edge is shared by
//! exactly two triangles: a 2-manifold surface without boundary, which
//! bounds a volume. Orientation is reported separately and is *not* part
//! of the test: Cycles, like sweep's dielectric (entering = the side the
//! geometric normal faces), renders a closed glass mesh as a solid whatever
//! its winding, so a flipped face renders the same wrong way in both; the
//! loader reports `consistently_oriented` so the artist can find it.

use std::collections::HashMap;

use sweep_math::Vec3;

/// What [`classify`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Watertight {
    /// Every welded edge is shared by exactly two triangles.
    pub closed: bool,
    /// Closed, and each edge is traversed once in each direction by its two
    /// triangles (the winding is consistent, so one side is "outside").
    pub consistently_oriented: bool,
}

/// Bits of a position with −0 folded into +0, the weld key.
fn key(p: Vec3) -> [u32; 3] {
    [p.x, p.y, p.z].map(|c| if c == 0.0 { 0u32 } else { c.to_bits() })
}

/// Classify the mesh `triangles` over `positions` (indices in range; the
/// loader has already dropped out-of-range and zero-area triangles).
pub fn classify(positions: &[Vec3], triangles: &[[u32; 3]]) -> Watertight {
    let mut weld: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
    let ids: Vec<u32> = positions
        .iter()
        .map(|&p| {
            let n = weld.len() as u32;
            *weld.entry(key(p)).or_insert(n)
        })
        .collect();
    // Undirected edge (lo, hi) → (uses as lo→hi, uses as hi→lo).
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::with_capacity(triangles.len() * 3 / 2 + 1);
    for t in triangles {
        let v = t.map(|i| ids[i as usize]);
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            if a == b {
                // Two corners at one position: a zero-area triangle (the
                // loader drops those; a caller that does not gets "open").
                return Watertight { closed: false, consistently_oriented: false };
            }
            let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    let closed = !triangles.is_empty() && edges.values().all(|&(f, r)| f + r == 2);
    let consistently_oriented = closed && edges.values().all(|&(f, r)| f == 1 && r == 1);
    Watertight { closed, consistently_oriented }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube as an exporter writes it: 24 vertices (each face its
    /// own four, for flat normals), two triangles per face, outward winding.
    fn split_cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let m = crate::shapes::cuboid("cube", Vec3::ZERO, Vec3::ONE, 0);
        (m.positions, m.triangles)
    }

    #[test]
    fn a_cube_with_split_vertices_is_closed_after_welding() {
        let (pos, tris) = split_cube();
        assert_eq!(pos.len(), 24);
        let w = classify(&pos, &tris);
        assert!(w.closed && w.consistently_oriented, "{w:?}");
        // Without welding (every face's vertices distinct in position) the
        // same index buffer is six open quads: nudge one face off the cube.
        let mut moved = pos.clone();
        for p in &mut moved[..4] {
            p.x -= 0.5;
        }
        assert!(!classify(&moved, &tris).closed);
    }

    #[test]
    fn a_missing_face_or_a_doubled_one_is_not_closed() {
        let (pos, tris) = split_cube();
        assert!(!classify(&pos, &tris[2..]).closed, "one face missing");
        assert!(!classify(&pos, &tris[..1]).closed, "one triangle");
        let mut doubled = tris.clone();
        doubled.extend_from_slice(&tris[..2]);
        assert!(!classify(&pos, &doubled).closed, "a face twice: its edges have four triangles");
        assert!(!classify(&pos, &[]).closed, "no triangles");
    }

    #[test]
    fn a_uv_sphere_is_closed_and_oriented() {
        let m = crate::shapes::uv_sphere("ball", Vec3::ZERO, 1.0, 12, 6, 0);
        let w = classify(&m.positions, &m.triangles);
        assert!(w.closed && w.consistently_oriented, "{w:?}");
    }

    #[test]
    fn a_flipped_face_is_closed_but_not_consistently_oriented() {
        let (pos, mut tris) = split_cube();
        for t in &mut tris[..2] {
            t.swap(1, 2);
        }
        let w = classify(&pos, &tris);
        assert!(w.closed && !w.consistently_oriented, "{w:?}");
    }

    #[test]
    fn negative_and_positive_zero_weld() {
        let (mut pos, tris) = split_cube();
        for p in pos.iter_mut().take(12) {
            if p.y == 0.0 {
                p.y = -0.0;
            }
        }
        assert!(classify(&pos, &tris).closed);
    }
}
