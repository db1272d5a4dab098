#!/usr/bin/env python3
"""sweep `pt` against Mitsuba 3's `path`, error at equal time, in one run.

For each (scene, frame) it renders the same frame with both renderers as
whole processes (sweep: `coordinator render --integrator pt`; Mitsuba: this
script in a child process, from scene load to EXR written), times them
(wall-clock and CPU seconds of the child), and scores each image by its
relMSE against a long reference (mean over pixels and channels of
(I − R)² / (R² + 0.01), sweep-metrics' definition). It prints

    efficiency = 1 / (relMSE × seconds)   and the ratio sweep / Mitsuba,

per wall-clock second and per CPU-second of the whole processes, and per
second of rendering alone (sweep's render.json `seconds`: world, BVH, the
task, writing; Mitsuba's `mi.render` + `dr.eval`, which leaves out its
Python start and scene load but includes the kernel compilation on a
first render). The efficiency ratio is what a
user sees: at equal time, the renderer with the higher efficiency has the
lower error.

The reference of a frame is the mean of a long sweep render and a long
Mitsuba render with equal sample counts (other seeds than the timed runs'):
neither renderer is scored against itself alone, and a systematic difference
d between the two costs each the same (d/2)². The script prints that
difference (`ref bias`: relative difference of the two long renders'
image means, with its z from their pixel spread) and the reference's own
noise (relMSE(long sweep, long Mitsuba)/4 bounds the relMSE of their mean:
it adds about that much to both renderers' scores, pulling the ratio towards
1 when not small against them). References are cached under --ref-dir,
keyed by scene, frame, size, spp and depth, so before/after comparisons
share one reference.

    python3 -m venv venv && venv/bin/pip install mitsuba numpy
    apt-get install libllvm19      # llvm_ad_rgb; Debian 12's LLVM 14/15 fail
    cargo build --release -p sweep-coordinator
    venv/bin/python bench/pt_vs_mitsuba.py --sweep target/release/coordinator \\
        [--scenes cornell-caustics:30,cornell:0] [--resolution 256x256] [--spp 256] \\
        [--ref-spp 2048] [--repeat 2] [--threads 2] [--max-depth 64] [--ref-dir /tmp/ptvm-ref]

Settings mapping (see bench/mitsuba_cornell.py): Mitsuba max_depth =
sweep's + 1 (it counts segments, sweep counts intersections), both with
their default roulette (Mitsuba rr_depth 5; sweep's default rr_depth),
NEE + BSDF sampling with MIS in both, box pixel filter, sweep's default
sampler (padded Sobol; a build or wrapper may pass `--sampler lhs`) and
Mitsuba's `--mitsuba-sampler` (default `independent`, its own default;
`ldsampler` is its (0,2)-sequence sampler, the like-for-like partner of
sweep's padded Sobol). The `llvm_ad_rgb` variant is Mitsuba's fast CPU
path (vectorised JIT): its whole-process time includes the kernel
compilation, as sweep's includes its BVH build.

This is a benchmark (minutes of rendering), not a test: it is not run by
`cargo test`.
"""

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

RELMSE_EPS = 1e-2


def llvm_env():
    env = dict(os.environ)
    for cand in ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", "/usr/lib/llvm-19/lib/libLLVM.so.1", "/usr/lib/llvm-19/lib/libLLVM-19.so"):
        if os.path.exists(cand) and "DRJIT_LIBLLVM_PATH" not in env:
            env["DRJIT_LIBLLVM_PATH"] = cand
    return env


def scene_path(name):
    return os.path.join(ROOT, "scenes", name, f"{name}.gltf")


def scene_fps(path):
    with open(path) as f:
        g = json.load(f)
    return float((g.get("extras") or {}).get("fps", 30.0))


# ------------------------------------------------------------ child: Mitsuba


def mitsuba_child(a):
    """Render one frame with Mitsuba and write it (runs in a child process)."""
    import drjit as dr
    import mitsuba as mi

    import gltf_to_ply
    import mitsuba_cornell

    dr.set_thread_count(a.threads)
    mi.set_variant(a.variant)
    w, h = (int(v) for v in a.resolution.lower().split("x"))
    export_dir = tempfile.mkdtemp(prefix="ptvm-ply-")
    manifest = gltf_to_ply.export(a.scene, export_dir, a.time)
    d = mitsuba_cornell.scene_dict(mi, export_dir, manifest, w, h, a.max_depth, rr_depth=5)
    d["sensor"]["sampler"] = {"type": a.mitsuba_sampler}
    scene = mi.load_dict(d)
    t = time.perf_counter()
    img = mi.render(scene, spp=a.spp, seed=a.seed)
    dr.eval(img)
    dr.sync_thread()
    render_s = time.perf_counter() - t
    mi.util.write_bitmap(a.out, img)
    shutil.rmtree(export_dir, ignore_errors=True)
    print(json.dumps({"render_seconds": render_s}))


# ------------------------------------------------------------- parent side


def run_timed(cmd, env=None):
    """Run a child; return (wall s, CPU s of the child, stdout)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p.stdout


def render_sweep(a, scene, frame, spp, seed, out_exr, binary=None):
    out = tempfile.mkdtemp(prefix="ptvm-sweep-")
    w, h = a.resolution.lower().split("x")
    cmd = [binary or a.sweeps[0][1], "render", scene, "--out", out, "--integrator", "pt", "--frames", str(frame), "--spp", str(spp),
           "--resolution", f"{w}x{h}", "--seed", str(seed), "--max-depth", str(a.max_depth)]
    env = dict(os.environ, RAYON_NUM_THREADS=str(a.threads))
    wall, cpu, _ = run_timed(cmd, env)
    with open(os.path.join(out, "render.json")) as f:
        rj = json.load(f)
    shutil.move(os.path.join(out, f"frame_{frame:04d}.exr"), out_exr)
    shutil.rmtree(out, ignore_errors=True)
    return {"wall": wall, "cpu": cpu, "render_seconds": rj["seconds"], "rays": rj["rays"], "samples": rj["samples"],
            "rr_depth": rj["settings"].get("rr_depth")}


def render_mitsuba(a, scene, frame, spp, seed, out_exr, sampler=None):
    t = frame / scene_fps(scene)
    cmd = [sys.executable, os.path.abspath(__file__), "--_mitsuba-child", "--scene", scene, "--time", repr(t),
           "--mitsuba-sampler", sampler or a.mitsuba_sampler,
           "--spp", str(spp), "--seed", str(seed), "--out", out_exr, "--resolution", a.resolution,
           "--threads", str(a.threads), "--variant", a.variant, "--max-depth", str(a.max_depth)]
    wall, cpu, stdout = run_timed(cmd, llvm_env())
    return {"wall": wall, "cpu": cpu, "render_seconds": json.loads(stdout.strip().splitlines()[-1])["render_seconds"]}


def read_exr(path):
    import mitsuba as mi
    import numpy as np

    b = mi.Bitmap(path).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, srgb_gamma=False)
    return np.array(b, dtype=np.float64)[:, :, :3]


def relmse(img, ref):
    import numpy as np

    img = np.where(np.isfinite(img), img, 0.0)
    return float(np.mean((img - ref) ** 2 / (ref * ref + RELMSE_EPS)))


def reference(a, scene, frame):
    """(reference image, its diagnostics): mean of a long sweep and a long Mitsuba render."""
    import numpy as np

    os.makedirs(a.ref_dir, exist_ok=True)
    key = f"{os.path.basename(scene).split('.')[0]}_f{frame}_{a.resolution}_spp{a.ref_spp}_d{a.max_depth}"
    ps, pm = os.path.join(a.ref_dir, key + "_sweep.exr"), os.path.join(a.ref_dir, key + "_mitsuba.exr")
    if not os.path.exists(ps):
        print(f"  reference: sweep {a.ref_spp} spp ...", file=sys.stderr, flush=True)
        render_sweep(a, scene, frame, a.ref_spp, 900_001, ps)
    if not os.path.exists(pm):
        print(f"  reference: Mitsuba {a.ref_spp} spp ...", file=sys.stderr, flush=True)
        # Always `independent`, so that one cached reference serves every
        # --mitsuba-sampler (all are unbiased).
        render_mitsuba(a, scene, frame, a.ref_spp, 900_001, pm, sampler="independent")
    s, m = read_exr(ps), read_exr(pm)
    ref = 0.5 * (s + m)
    # Relative difference of the image means, z from the pixel spread of the difference.
    dpx = (s - m).mean(axis=2).ravel()
    bias = float(dpx.mean() / ref.mean())
    z = float(abs(dpx.mean()) / (dpx.std(ddof=1) / np.sqrt(dpx.size)))
    return ref, {"ref_bias": bias, "ref_bias_z": z, "ref_relmse": relmse(s, m) / 4.0}


def machine():
    model = "?"
    try:
        with open("/proc/cpuinfo") as f:
            model = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweep", help="the coordinator binary (cargo build --release -p sweep-coordinator), or "
                    "LABEL=PATH,LABEL=PATH,... to compare several builds against the same Mitsuba runs "
                    "(the first one renders the reference)")
    ap.add_argument("--scenes", default="cornell-caustics:30,cornell:0", help="name:frame,...")
    ap.add_argument("--resolution", default="256x256")
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--ref-spp", type=int, default=2048, help="per renderer; the reference has twice this")
    ap.add_argument("--repeat", type=int, default=2, help="timed runs per renderer (different seeds)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-depth", type=int, default=64, help="sweep's; Mitsuba gets + 1")
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--mitsuba-sampler", default="independent",
                    help="Mitsuba's sampler for the timed runs: independent (its default), stratified, multijitter, "
                         "orthogonal or ldsampler (its (0,2)-sequence sampler, the counterpart of sweep's --sampler sobol)")
    ap.add_argument("--ref-dir", default=os.path.join(tempfile.gettempdir(), "ptvm-ref"))
    ap.add_argument("--json", help="also write the results here")
    # Child mode (internal).
    ap.add_argument("--_mitsuba-child", dest="child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--scene", help=argparse.SUPPRESS)
    ap.add_argument("--time", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return mitsuba_child(a)
    if not a.sweep:
        ap.error("--sweep is required")
    a.sweeps = []
    for item in a.sweep.split(","):
        label, path = item.split("=", 1) if "=" in item else ("sweep", item)
        a.sweeps.append((label, os.path.abspath(path)))

    load0 = os.getloadavg()
    print(f"machine: {machine()}; load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    print(f"sweep builds: {', '.join(f'{l} = {p}' for l, p in a.sweeps)}")
    print(f"{a.resolution}, {a.spp} spp, max depth {a.max_depth}, {a.threads} threads, reference 2×{a.ref_spp} spp, "
          f"{a.repeat} timed runs each, Mitsuba {a.variant} with the {a.mitsuba_sampler} sampler")
    rows = []
    work = tempfile.mkdtemp(prefix="ptvm-")
    for item in a.scenes.split(","):
        name, frame = item.split(":")
        frame = int(frame)
        scene = scene_path(name)
        ref, diag = reference(a, scene, frame)
        res = {"scene": name, "frame": frame, **diag, "sweeps": {}}
        jobs = [(label, lambda *x, b=path: render_sweep(*x, binary=b)) for label, path in a.sweeps]
        jobs.append(("mitsuba", render_mitsuba))
        for who, fn in jobs:
            runs = []
            for k in range(a.repeat):
                exr = os.path.join(work, f"{who}_{name}_{frame}_{k}.exr")
                r = fn(a, scene, frame, a.spp, 1 + k, exr)
                r["relmse"] = relmse(read_exr(exr), ref)
                runs.append(r)
            n = len(runs)
            e = {
                "wall": sum(r["wall"] for r in runs) / n,
                "cpu": sum(r["cpu"] for r in runs) / n,
                "render_seconds": sum(r["render_seconds"] for r in runs) / n,
                "relmse": sum(r["relmse"] for r in runs) / n,
                "runs": runs,
            }
            e["eff_wall"] = 1.0 / (e["relmse"] * e["wall"])
            e["eff_cpu"] = 1.0 / (e["relmse"] * e["cpu"])
            e["eff_render"] = 1.0 / (e["relmse"] * e["render_seconds"])
            # The reference's own noise adds about ref_relmse to every score;
            # the corrected figure takes it out (it pulls raw ratios towards 1).
            e["eff_wall_corr"] = 1.0 / (max(e["relmse"] - diag["ref_relmse"], 1e-12) * e["wall"])
            if who == "mitsuba":
                res["mitsuba"] = e
            else:
                res["sweeps"][who] = e
        m = res["mitsuba"]
        for label, s in res["sweeps"].items():
            s["ratio_wall"] = s["eff_wall"] / m["eff_wall"]
            s["ratio_cpu"] = s["eff_cpu"] / m["eff_cpu"]
            s["ratio_render"] = s["eff_render"] / m["eff_render"]
            s["ratio_wall_corr"] = s["eff_wall_corr"] / m["eff_wall_corr"]
            s["relmse_ratio"] = s["relmse"] / m["relmse"]
            print(f"{name} frame {frame}: {label} {s['wall']:.2f} s ({s['cpu']:.2f} CPU-s, render {s['render_seconds']:.2f} s) "
                  f"relMSE {s['relmse']:.5f} | Mitsuba {m['wall']:.2f} s ({m['cpu']:.2f} CPU-s, render {m['render_seconds']:.2f} s) "
                  f"relMSE {m['relmse']:.5f} | efficiency ratio {s['ratio_wall']:.3f} (wall), {s['ratio_cpu']:.3f} (CPU), "
                  f"{s['ratio_wall_corr']:.3f} (wall, reference noise removed), {s['ratio_render']:.3f} (render only); relMSE ratio {s['relmse_ratio']:.3f}", flush=True)
        print(f"{name} frame {frame}: reference bias {100 * diag['ref_bias']:+.3f}% (z {diag['ref_bias_z']:.1f}), "
              f"reference relMSE ~{diag['ref_relmse']:.5f}", flush=True)
        rows.append(res)
    load1 = os.getloadavg()
    print(f"load average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print()
    print("| scene (frame) | build | sweep s (CPU-s) | sweep relMSE | Mitsuba s (CPU-s) | Mitsuba relMSE | relMSE ratio "
          "| efficiency ratio (wall) | (CPU) | (wall, ref. noise removed) | (render only) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        m = r["mitsuba"]
        for label, s in r["sweeps"].items():
            print(f"| {r['scene']} ({r['frame']}) | {label} | {s['wall']:.2f} ({s['cpu']:.2f}) | {s['relmse']:.5f} | "
                  f"{m['wall']:.2f} ({m['cpu']:.2f}) | {m['relmse']:.5f} | {s['relmse_ratio']:.3f} | **{s['ratio_wall']:.3f}** | "
                  f"{s['ratio_cpu']:.3f} | {s['ratio_wall_corr']:.3f} | {s['ratio_render']:.3f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"machine": machine(), "load_start": load0, "load_end": load1, "args": vars(a), "rows": rows}, f, indent=1)
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
