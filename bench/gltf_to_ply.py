#!/usr/bin/env python3
"""Export one instant of a sweep glTF scene to world-space binary PLY meshes
plus a JSON manifest (materials, camera), for renderers that cannot read
glTF (Mitsuba 3). Standard library only.

    python3 bench/gltf_to_ply.py scenes/cornell-caustics/cornell-caustics.gltf OUT_DIR [--time T]

Writes OUT_DIR/<index>_<name>.ply (x y z nx ny nz, triangles) and
OUT_DIR/manifest.json:

    {"camera": {"to_world": 4x4 row-major, "yfov": radians, "aspect": w/h},
     "meshes": [{"file", "name", "triangles", "material": {...}}, ...]}

Material fields follow the glTF (and sweep's loader) reading:
base_color, metallic, transmission, ior, volume (bool), emission
(emissiveFactor x emissiveStrength), double_sided. Node transforms are
evaluated at time T (default 0) from the file's animation channels
(STEP / LINEAR / CUBICSPLINE; rotation LINEAR is slerp), exactly what
sweep's AnimatedTransform does for the same keys.
"""

import argparse
import json
import math
import os
import struct
import sys

COMPONENT = {5120: ("b", 1), 5121: ("B", 1), 5122: ("h", 2), 5123: ("H", 2), 5125: ("I", 4), 5126: ("f", 4)}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_accessor(g, buffers, idx):
    a = g["accessors"][idx]
    fmt, size = COMPONENT[a["componentType"]]
    n = NCOMP[a["type"]]
    bv = g["bufferViews"][a["bufferView"]]
    buf = buffers[bv["buffer"]]
    base = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
    stride = bv.get("byteStride", size * n)
    out = []
    for i in range(a["count"]):
        vals = struct.unpack_from("<" + fmt * n, buf, base + i * stride)
        out.append(vals if n > 1 else vals[0])
    return out


# --- small linear algebra on row-major 4x4 lists -------------------------

def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def trs_matrix(t, r, s):
    x, y, z, w = r
    rot = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m = [[rot[i][j] * s[j] for j in range(3)] + [t[i]] for i in range(3)]
    m.append([0.0, 0.0, 0.0, 1.0])
    return m


def det3(m):
    return (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )


def normal_matrix(m):
    """Inverse transpose of the upper 3x3 (cofactor matrix / det)."""
    d = det3(m)
    c = [[0.0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(3):
            r = [k for k in range(3) if k != i]
            s = [k for k in range(3) if k != j]
            minor = m[r[0]][s[0]] * m[r[1]][s[1]] - m[r[0]][s[1]] * m[r[1]][s[0]]
            c[i][j] = (-1) ** (i + j) * minor / d
    return c


def slerp(q0, q1, s):
    dot = sum(a * b for a, b in zip(q0, q1))
    if dot < 0:
        q1, dot = [-v for v in q1], -dot
    if dot > 0.9995:
        q = [a + s * (b - a) for a, b in zip(q0, q1)]
    else:
        th = math.acos(min(1.0, dot))
        w0, w1 = math.sin((1 - s) * th) / math.sin(th), math.sin(s * th) / math.sin(th)
        q = [w0 * a + w1 * b for a, b in zip(q0, q1)]
    n = math.sqrt(sum(v * v for v in q))
    return [v / n for v in q]


def sample_channel(times, values, interp, path, t):
    """glTF sampler at time t, clamped to the key range."""
    n = len(times)
    cubic = interp == "CUBICSPLINE"
    val = (lambda i: values[3 * i + 1]) if cubic else (lambda i: values[i])
    if n == 1 or t <= times[0]:
        return list(val(0))
    if t >= times[-1]:
        return list(val(n - 1))
    i = max(k for k in range(n) if times[k] <= t)
    t0, t1 = times[i], times[i + 1]
    dt = t1 - t0
    s = min(1.0, max(0.0, (t - t0) / dt))
    if interp == "STEP":
        return list(val(i))
    if interp == "LINEAR":
        if path == "rotation":
            return slerp(list(val(i)), list(val(i + 1)), s)
        return [a + s * (b - a) for a, b in zip(val(i), val(i + 1))]
    # Hermite with tangents scaled by dt (glTF appendix C).
    p0, m0 = val(i), values[3 * i + 2]
    p1, m1 = val(i + 1), values[3 * (i + 1)]
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    v = [h00 * a + h10 * dt * b + h01 * c + h11 * dt * d for a, b, c, d in zip(p0, m0, p1, m1)]
    if path == "rotation":
        nrm = math.sqrt(sum(x * x for x in v))
        v = [x / nrm for x in v]
    return v


def node_locals(g, buffers, t):
    """Local matrix of every node at time t."""
    anim = {}
    for a in g.get("animations", []):
        for ch in a["channels"]:
            smp = a["samplers"][ch["sampler"]]
            times = read_accessor(g, buffers, smp["input"])
            values = read_accessor(g, buffers, smp["output"])
            tgt = ch["target"]
            anim[(tgt["node"], tgt["path"])] = sample_channel(
                times, values, smp.get("interpolation", "LINEAR"), tgt["path"], t
            )
    out = []
    for i, n in enumerate(g["nodes"]):
        if "matrix" in n and not any((i, p) in anim for p in ("translation", "rotation", "scale")):
            m = n["matrix"]  # column-major
            out.append([[m[c * 4 + r] for c in range(4)] for r in range(4)])
            continue
        tr = anim.get((i, "translation"), n.get("translation", [0.0, 0.0, 0.0]))
        ro = anim.get((i, "rotation"), n.get("rotation", [0.0, 0.0, 0.0, 1.0]))
        sc = anim.get((i, "scale"), n.get("scale", [1.0, 1.0, 1.0]))
        out.append(trs_matrix(tr, ro, sc))
    return out


def material_of(g, idx):
    if idx is None:
        return {"name": "default", "base_color": [0.8, 0.8, 0.8], "metallic": 0.0, "roughness": 1.0, "transmission": 0.0,
                "ior": 1.5, "specular": [1.0, 1.0, 1.0], "volume": False, "emission": [0.0, 0.0, 0.0], "double_sided": False}
    m = g["materials"][idx]
    pbr = m.get("pbrMetallicRoughness", {})
    ext = m.get("extensions", {})
    strength = ext.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
    return {
        "name": m.get("name", f"material {idx}"),
        "base_color": pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])[:3],
        "metallic": pbr.get("metallicFactor", 1.0),
        "roughness": pbr.get("roughnessFactor", 1.0),
        "transmission": ext.get("KHR_materials_transmission", {}).get("transmissionFactor", 0.0),
        "ior": ext.get("KHR_materials_ior", {}).get("ior", 1.5),
        # KHR_materials_specular's factor × colour (default 1): the weight of
        # the dielectric layer, which scenegen writes as a mirror's
        # reflectance on an ior-0 dielectric over black (sweep_scene's
        # exact_kind).
        "specular": [ext.get("KHR_materials_specular", {}).get("specularFactor", 1.0) * c
                     for c in ext.get("KHR_materials_specular", {}).get("specularColorFactor", [1.0, 1.0, 1.0])],
        "volume": "KHR_materials_volume" in ext,
        "emission": [c * strength for c in m.get("emissiveFactor", [0.0, 0.0, 0.0])],
        "double_sided": m.get("doubleSided", False),
    }


def write_ply(path, positions, normals, tris):
    with open(path, "wb") as f:
        hdr = ["ply", "format binary_little_endian 1.0", f"element vertex {len(positions)}",
               "property float x", "property float y", "property float z"]
        if normals is not None:
            hdr += ["property float nx", "property float ny", "property float nz"]
        hdr += [f"element face {len(tris)}", "property list uchar int vertex_indices", "end_header"]
        f.write(("\n".join(hdr) + "\n").encode("ascii"))
        for i, p in enumerate(positions):
            f.write(struct.pack("<3f", *p))
            if normals is not None:
                f.write(struct.pack("<3f", *normals[i]))
        for t in tris:
            f.write(struct.pack("<B3i", 3, *t))


def export(gltf_path, out_dir, t=0.0):
    with open(gltf_path) as f:
        g = json.load(f)
    base = os.path.dirname(gltf_path)
    buffers = []
    for b in g.get("buffers", []):
        with open(os.path.join(base, b["uri"]), "rb") as f:
            buffers.append(f.read())
    local = node_locals(g, buffers, t)
    identity = [[float(i == j) for j in range(4)] for i in range(4)]
    os.makedirs(out_dir, exist_ok=True)
    manifest = {"source": os.path.abspath(gltf_path), "time": t, "meshes": [], "camera": None}
    scene = g["scenes"][g.get("scene", 0)]

    def visit(ni, parent):
        n = g["nodes"][ni]
        m = matmul(parent, local[ni])
        if "camera" in n and manifest["camera"] is None:
            cam = g["cameras"][n["camera"]]["perspective"]
            manifest["camera"] = {"to_world": m, "yfov": cam["yfov"], "aspect": cam.get("aspectRatio")}
        if "mesh" in n:
            nm = normal_matrix(m)
            flip = det3(m) < 0
            for pi, prim in enumerate(g["meshes"][n["mesh"]]["primitives"]):
                if prim.get("mode", 4) != 4:
                    continue
                pos = read_accessor(g, buffers, prim["attributes"]["POSITION"])
                wp = [[sum(m[r][c] * p[c] for c in range(3)) + m[r][3] for r in range(3)] for p in pos]
                nrm = None
                if "NORMAL" in prim["attributes"]:
                    nrm = []
                    for v in read_accessor(g, buffers, prim["attributes"]["NORMAL"]):
                        w = [sum(nm[r][c] * v[c] for c in range(3)) for r in range(3)]
                        length = math.sqrt(sum(x * x for x in w)) or 1.0
                        nrm.append([x / length for x in w])
                idx = read_accessor(g, buffers, prim["indices"]) if "indices" in prim else list(range(len(pos)))
                tris = [tuple(idx[k:k + 3]) for k in range(0, len(idx) - 2, 3)]
                if flip:  # keep "front = counter-clockwise in object space"
                    tris = [(a, c, b) for a, b, c in tris]
                name = n.get("name", f"node{ni}")
                fname = f"{len(manifest['meshes']):03d}_{name.replace(' ', '_')}_{pi}.ply"
                write_ply(os.path.join(out_dir, fname), wp, nrm, tris)
                manifest["meshes"].append({"file": fname, "name": name, "triangles": len(tris),
                                           "material": material_of(g, prim.get("material"))})
        for c in n.get("children", []):
            visit(c, m)

    for ni in scene["nodes"]:
        visit(ni, identity)
    with open(os.path.join(out_dir, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    return manifest


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("gltf")
    ap.add_argument("out_dir")
    ap.add_argument("--time", type=float, default=0.0)
    a = ap.parse_args()
    m = export(a.gltf, a.out_dir, a.time)
    print(f"{len(m['meshes'])} meshes, {sum(x['triangles'] for x in m['meshes'])} triangles -> {a.out_dir}",
          file=sys.stderr)


if __name__ == "__main__":
    main()
