#!/usr/bin/env python3
"""Render frame 0 of a sweep demo scene with Mitsuba 3's `path` integrator
and print samples per second, for docs/benchmarks.md.

    pip install mitsuba            # 3.9.1 was used; a venv is fine
    python3 bench/mitsuba_cornell.py [--scene scenes/cornell-caustics/cornell-caustics.gltf]
        [--variant scalar_rgb|llvm_ad_rgb] [--threads 2] [--spp 16] [--resolution 256x256]
        [--max-depth 64] [--repeat 3] [--out mitsuba.exr] [--compare out/frame_0000.exr]

--compare needs numpy as well (`pip install numpy`).

The llvm_ad_rgb variant needs LLVM >= 16 (Debian 12's libLLVM 14/15 fail
with "Cannot select ... fminimum"): `apt-get install libllvm19` and
`export DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1`.

The geometry is sweep's own: bench/gltf_to_ply.py evaluates the glTF's node
transforms at time 0 and writes world-space PLY meshes (positions and the
interpolated shading normals the file carries). Settings are mapped so the
two renderers compute the same estimator as closely as their models allow:

- camera: sweep's pinhole (looks down −Z, +Y up) → Mitsuba `perspective`
  with fov_axis y, the same vertical field of view and to_world·diag(−1,1,−1)
  (Mitsuba looks down +Z with +X to the left);
- materials as sweep's loader reads glTF: transmission ≥ 0.5 → `dielectric`
  (ior, `thindielectric` without KHR_materials_volume), else metallic ≥ 0.5 →
  perfect mirror (`conductor`, material none, reflectance = base colour),
  else a smooth ior-0 dielectric over black → the same mirror with
  reflectance specularFactor × specularColorFactor (scenegen's mirror),
  else Lambertian `diffuse`; sweep's diffuse and mirror reflect on both
  sides, so they are wrapped in `twosided`; emission → one-sided `area`
  emitter on a black diffuse surface;
- integrator `path`: Mitsuba's max_depth counts path segments (1 = emitters
  seen directly) while sweep's counts intersections (1 = direct lighting),
  so Mitsuba gets max_depth + 1; rr_depth 5 in both (roulette from the 5th
  bounce on: the two count it alike, and 5 is both defaults); NEE + BSDF
  sampling with MIS in both;
- film: box pixel filter (sweep splats each sample into its own pixel), an
  `independent` sampler (sweep stratifies spp per pixel by Latin hypercube,
  which costs it a few permutations per pixel, nothing next to tracing).

Timing: wall-clock of `mi.render` (+ `dr.eval`, for the JIT variant), with
Dr.Jit's pool set to --threads. The first render of a process includes
scene-independent warm-up and, for llvm_ad_rgb, kernel compilation; it is
reported separately and the rest are averaged (different seeds). The
process CPU time of the same renders (all threads) is reported too:
samples per CPU-second is what one core delivers, and a neighbour's load on
a shared machine hardly moves it, unlike wall-clock time.
"""

import argparse
import json
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import gltf_to_ply  # noqa: E402


def bsdf_for(mat):
    c = {"type": "rgb", "value": mat["base_color"]}
    if any(v > 0 for v in mat["emission"]):
        return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    if mat["transmission"] >= 0.5:
        kind = "dielectric" if mat["volume"] else "thindielectric"
        d = {"type": kind, "int_ior": float(mat["ior"]), "ext_ior": 1.0}
        if mat["base_color"] != [1.0, 1.0, 1.0]:
            d["specular_transmittance"] = c
        return d
    if mat["metallic"] >= 0.5:
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none", "specular_reflectance": c}}
    if mat["ior"] == 0.0 and mat["base_color"] == [0.0, 0.0, 0.0] and mat.get("roughness", 0.0) == 0.0:
        # An ior-0 dielectric over black: Fresnel 1 at every angle, so a
        # mirror of reflectance specularFactor × specularColorFactor (how
        # scenegen writes a mirror since the glTF material loader; before,
        # mirrors were metallic and this read them as black diffuse).
        r = {"type": "rgb", "value": mat.get("specular", [1.0, 1.0, 1.0])}
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none", "specular_reflectance": r}}
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": c}}


def scene_dict(mi, export_dir, manifest, width, height, max_depth, rr_depth=5):
    cam = manifest["camera"]
    m = cam["to_world"]
    # Mitsuba's camera frame: +Z forward, +Y up, +X left = sweep's (−X, +Y, −Z).
    flip = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]
    m = gltf_to_ply.matmul(m, flip)
    import math

    d = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth + 1, "rr_depth": rr_depth},
        "sensor": {
            "type": "perspective",
            "fov_axis": "y",
            "fov": math.degrees(cam["yfov"]),
            "near_clip": 0.01,
            "to_world": mi.ScalarTransform4f(m),
            "film": {
                "type": "hdrfilm",
                "width": width,
                "height": height,
                "pixel_format": "rgb",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": "independent"},
        },
    }
    for i, mesh in enumerate(manifest["meshes"]):
        mat = mesh["material"]
        s = {"type": "ply", "filename": os.path.join(export_dir, mesh["file"]), "bsdf": bsdf_for(mat)}
        if any(v > 0 for v in mat["emission"]):
            s["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": mat["emission"]}}
        d[f"shape_{i:03d}"] = s
    return d


def region_means(arr):
    """Per-channel means over the whole image and its left/right halves
    (numpy array H x W x 3; the halves catch a mirrored camera)."""
    w = arr.shape[1] // 2
    r = lambda a: [round(float(v), 5) for v in a.reshape(-1, a.shape[-1])[:, :3].mean(0)]
    return {"all": r(arr), "left": r(arr[:, :w]), "right": r(arr[:, w:])}


def main():
    ap = argparse.ArgumentParser(description="Mitsuba 3 reference timing of a sweep scene")
    ap.add_argument("--scene", default=os.path.join(HERE, "..", "scenes", "cornell-caustics", "cornell-caustics.gltf"))
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--resolution", default="256x256")
    ap.add_argument("--max-depth", type=int, default=64, help="sweep's --max-depth (Mitsuba gets +1)")
    ap.add_argument("--repeat", type=int, default=3, help="timed renders after the first")
    ap.add_argument("--out", help="write the last render as EXR")
    ap.add_argument("--compare", help="a sweep EXR of the same frame: print both images' means")
    a = ap.parse_args()

    import drjit as dr
    import mitsuba as mi

    dr.set_thread_count(a.threads)
    mi.set_variant(a.variant)
    ref = None
    if a.compare:
        # Read before rendering: reading an EXR after a render with a resized
        # Dr.Jit pool deadlocked here (Mitsuba 3.9.1, Dr.Jit 1.5.0).
        import numpy as np  # only for --compare (pip install numpy)

        ref = np.array(mi.Bitmap(a.compare).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False))
    w, h = (int(v) for v in a.resolution.lower().split("x"))
    export_dir = tempfile.mkdtemp(prefix="sweep-mitsuba-")
    manifest = gltf_to_ply.export(a.scene, export_dir, 0.0)
    t = time.perf_counter()
    scene = mi.load_dict(scene_dict(mi, export_dir, manifest, w, h, a.max_depth))
    load_s = time.perf_counter() - t

    samples = w * h * a.spp
    times, cpu = [], []
    img = None
    for k in range(a.repeat + 1):
        t, c = time.perf_counter(), time.process_time()
        img = mi.render(scene, spp=a.spp, seed=k)
        dr.eval(img)
        dr.sync_thread()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    steady = times[1:] or times
    steady_cpu = cpu[1:] or cpu
    mean_s = sum(steady) / len(steady)
    mean_cpu = sum(steady_cpu) / len(steady_cpu)
    report = {
        "renderer": f"Mitsuba {mi.__version__} ({a.variant}, Dr.Jit {dr.__version__})",
        "scene": os.path.relpath(a.scene),
        "triangles": sum(m["triangles"] for m in manifest["meshes"]),
        "resolution": [w, h],
        "spp": a.spp,
        "max_depth_mitsuba": a.max_depth + 1,
        "threads": dr.thread_count(),
        "load_seconds": round(load_s, 4),
        "first_render_seconds": round(times[0], 4),
        "render_seconds": [round(x, 4) for x in steady],
        "render_cpu_seconds": [round(x, 4) for x in steady_cpu],
        "samples_per_second": samples / mean_s,
        "samples_per_cpu_second": samples / mean_cpu,
        "first_render_samples_per_second": samples / times[0],
    }
    if a.out:
        mi.util.write_bitmap(a.out, img)
    if a.compare:
        report["means_mitsuba"] = region_means(np.array(mi.Bitmap(img)))
        report["means_sweep"] = region_means(ref)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
