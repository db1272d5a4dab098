//! Procedural meshes in object space: what tests and the demo-scene program
//! build scenes from.
//!
//! Every shape is wound counter-clockwise seen from the side its geometric
//! normal faces (conventions.md, "Materials": that is the lit side of an
//! emitter) and carries per-vertex shading normals that agree with it.

use crate::model::Mesh;
use sweep_math::Vec3;

/// A parallelogram `corner`, `corner + edge_u`, `corner + edge_u + edge_v`,
/// `corner + edge_v` as two triangles, counter-clockwise seen from the side
/// `edge_u × edge_v` points to (the lit side when the material emits).
/// Shading normals are the unit `edge_u × edge_v`.
///
/// Panics if the edges are parallel or zero (that would be a zero-area quad:
/// misuse, not data).
pub fn quad(name: &str, corner: Vec3, edge_u: Vec3, edge_v: Vec3, material: u32) -> Mesh {
    let n = edge_u.cross(edge_v);
    assert!(
        n.length_squared() > 0.0 && n.is_finite(),
        "shapes::quad({name}): edges {edge_u} and {edge_v} span no area"
    );
    let n = n.normalize();
    Mesh {
        name: name.into(),
        positions: vec![corner, corner + edge_u, corner + edge_u + edge_v, corner + edge_v],
        normals: Some(vec![n; 4]),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        material,
        // glTF's uv: (0, 0) at `corner`, u along edge_u, v along edge_v.
        uvs: vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]],
        tangents: None,
    }
}

/// An axis-aligned box between `min` and `max`: 6 faces, 12 triangles, 24
/// vertices (each face has its own flat outward normal).
///
/// Panics unless `min < max` on every axis.
pub fn cuboid(name: &str, min: Vec3, max: Vec3, material: u32) -> Mesh {
    assert!(min.cmplt(max).all() && (max - min).is_finite(), "shapes::cuboid({name}): need min < max, got {min} .. {max}");
    let d = max - min;
    let (dx, dy, dz) = (Vec3::X * d.x, Vec3::Y * d.y, Vec3::Z * d.z);
    // (corner, edge_u, edge_v) with edge_u × edge_v pointing out of the box.
    let faces = [
        (min, dz, dy),                              // −X
        (Vec3::new(max.x, min.y, min.z), dy, dz),   // +X
        (min, dx, dz),                              // −Y
        (Vec3::new(min.x, max.y, min.z), dz, dx),   // +Y
        (min, dy, dx),                              // −Z
        (Vec3::new(min.x, min.y, max.z), dx, dy),   // +Z
    ];
    let mut mesh = Mesh { name: name.into(), normals: Some(Vec::new()), material, ..Mesh::default() };
    for (c, u, v) in faces {
        append(&mut mesh, &quad(name, c, u, v, material));
    }
    mesh
}

/// A UV sphere: `segments` slices around +Y (at least 3) and `rings` bands
/// from pole to pole (at least 2). Each pole is a single vertex with a
/// triangle fan around it, so no triangle is degenerate; the bands between
/// are split into two triangles per cell. Counter-clockwise seen from outside,
/// per-vertex normals pointing radially out.
///
/// Vertices: `2 + (rings − 1)·segments`; triangles: `2·segments·(rings − 1)`.
/// Panics unless `radius` is positive and finite.
pub fn uv_sphere(name: &str, center: Vec3, radius: f32, segments: u32, rings: u32, material: u32) -> Mesh {
    assert!(radius > 0.0 && radius.is_finite() && center.is_finite(), "shapes::uv_sphere({name}): bad radius {radius} or center {center}");
    let segments = segments.max(3);
    let rings = rings.max(2);
    let mut dirs = Vec::with_capacity((2 + (rings - 1) * segments) as usize);
    dirs.push(Vec3::Y);
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            dirs.push(Vec3::new(st * cp, ct, st * sp));
        }
    }
    dirs.push(-Vec3::Y);
    let north = 0u32;
    let south = dirs.len() as u32 - 1;
    // Vertex of ring i (1-based, north to south) and slice j (wrapping).
    let v = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut triangles = Vec::with_capacity((2 * segments * (rings - 1)) as usize);
    for j in 0..segments {
        // Increasing φ runs "east": east × south points outward.
        triangles.push([north, v(1, j + 1), v(1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, c, d) = (v(i, j), v(i, j + 1), v(i + 1, j + 1), v(i + 1, j));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    for j in 0..segments {
        triangles.push([south, v(rings - 1, j), v(rings - 1, j + 1)]);
    }
    Mesh {
        name: name.into(),
        positions: dirs.iter().map(|&d| center + d * radius).collect(),
        normals: Some(dirs),
        triangles,
        material,
        uvs: Vec::new(),
        tangents: None,
    }
}

/// Append `src`'s vertices and triangles to `dst` (normals and texture
/// coordinates are kept only if both have them).
fn append(dst: &mut Mesh, src: &Mesh) {
    let base = dst.positions.len() as u32;
    if base == 0 {
        dst.uvs = src.uvs.clone();
    } else if dst.uvs.len() == src.uvs.len() {
        for (d, s) in dst.uvs.iter_mut().zip(&src.uvs) {
            d.extend_from_slice(s);
        }
    } else {
        dst.uvs.clear();
    }
    dst.positions.extend_from_slice(&src.positions);
    match (&mut dst.normals, &src.normals) {
        (Some(d), Some(s)) => d.extend_from_slice(s),
        (n, _) => *n = None,
    }
    dst.triangles.extend(src.triangles.iter().map(|t| t.map(|i| i + base)));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(m: &Mesh, t: [u32; 3]) -> (Vec3, Vec3, Vec3) {
        (m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize])
    }
    /// Area-weighted geometric normal (twice the area in length).
    fn gn(m: &Mesh, t: [u32; 3]) -> Vec3 {
        let (a, b, c) = tri(m, t);
        (b - a).cross(c - a)
    }
    fn area(m: &Mesh) -> f32 {
        m.triangles.iter().map(|&t| gn(m, t).length() * 0.5).sum()
    }
    fn check_well_formed(m: &Mesh) {
        let n = m.normals.as_ref().expect("normals");
        assert_eq!(n.len(), m.positions.len());
        for &t in &m.triangles {
            for i in t {
                assert!((i as usize) < m.positions.len());
            }
            let g = gn(m, t);
            assert!(g.length() > 1e-9, "zero-area triangle {t:?} in {}", m.name);
            // Shading normals agree with the winding.
            for i in t {
                assert!(g.normalize().dot(n[i as usize]) > 0.0, "normal against winding in {}", m.name);
                assert!((n[i as usize].length() - 1.0).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn quad_faces_u_cross_v() {
        let (u, v) = (Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 3.0));
        let q = quad("q", Vec3::new(1.0, 2.0, 3.0), u, v, 7);
        check_well_formed(&q);
        assert_eq!(q.triangles.len(), 2);
        assert_eq!(q.material, 7);
        assert!((area(&q) - 6.0).abs() < 1e-5);
        let n = u.cross(v).normalize();
        assert_eq!(n, -Vec3::Y);
        for &t in &q.triangles {
            assert!(gn(&q, t).normalize().dot(n) > 0.999);
        }
    }

    #[test]
    fn cuboid_is_closed_outward_and_has_the_right_area() {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, 2.0), Vec3::new(1.0, 3.0, 2.5));
        let b = cuboid("b", lo, hi, 0);
        check_well_formed(&b);
        assert_eq!(b.triangles.len(), 12);
        let d = hi - lo;
        let expect = 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x);
        assert!((area(&b) - expect).abs() < 1e-4, "{} vs {expect}", area(&b));
        let c = (lo + hi) * 0.5;
        let mut sum = Vec3::ZERO;
        for &t in &b.triangles {
            let (p0, p1, p2) = tri(&b, t);
            let centroid = (p0 + p1 + p2) / 3.0;
            assert!(gn(&b, t).dot(centroid - c) > 0.0, "inward triangle {t:?}");
            sum += gn(&b, t);
        }
        assert!(sum.length() < 1e-4, "a closed surface's normals sum to zero: {sum}");
    }

    #[test]
    fn sphere_is_outward_without_degenerate_poles() {
        let c = Vec3::new(0.5, 1.0, -2.0);
        for (seg, rings) in [(3, 2), (4, 3), (48, 24), (7, 5)] {
            let s = uv_sphere("s", c, 0.3, seg, rings, 1);
            check_well_formed(&s);
            assert_eq!(s.triangles.len() as u32, 2 * seg * (rings - 1));
            assert_eq!(s.positions.len() as u32, 2 + (rings - 1) * seg);
            for &t in &s.triangles {
                let (p0, p1, p2) = tri(&s, t);
                let centroid = (p0 + p1 + p2) / 3.0;
                assert!(gn(&s, t).dot(centroid - c) > 0.0, "inward triangle {t:?} at {seg}x{rings}");
            }
            for p in &s.positions {
                assert!(((*p - c).length() - 0.3).abs() < 1e-5);
            }
            // Every edge is shared by exactly two triangles in opposite
            // directions: closed and consistently oriented.
            let mut edges = std::collections::HashMap::new();
            for &t in &s.triangles {
                for k in 0..3 {
                    *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
                }
            }
            for (&(a, b), &n) in &edges {
                assert_eq!(n, 1, "edge {a}->{b} used twice in the same direction");
                assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}->{b} has no twin");
            }
        }
    }

    #[test]
    fn fine_sphere_area_approaches_four_pi_r_squared() {
        let r = 0.7;
        let s = uv_sphere("s", Vec3::ZERO, r, 256, 128, 0);
        let exact = 4.0 * std::f32::consts::PI * r * r;
        let a = area(&s);
        assert!(a < exact, "an inscribed polyhedron is smaller than its sphere");
        assert!((a - exact).abs() / exact < 2e-3, "area {a} vs {exact}");
        let coarse = area(&uv_sphere("s", Vec3::ZERO, r, 48, 24, 0));
        assert!((coarse - exact).abs() / exact < 2e-2, "48x24 area {coarse} vs {exact}");
    }
}
