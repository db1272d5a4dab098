#!/usr/bin/env python3
"""Build a small Cornell-like scene in Blender from nothing, export it with
Blender's own glTF exporter and render Cycles references of it, for the
end-to-end comparison tests/cycles.rs.

    python3 -m venv /work/venv-bpy && /work/venv-bpy/bin/pip install bpy   # Blender 5.0
    /work/venv-bpy/bin/python bench/blender/cycles_reference.py [--spp 4096] [--seeds 4]
        [--out tests/data/blender] [--variant lamps|checker] [--no-render]
        [--distribution GGX|MULTI_GGX] [--frames 1,2,3]

The committed references: `--spp 2048 --seeds 4` (lamps),
`--variant checker --spp 1024 --seeds 4` (checker), about 20 and 10 minutes
on 2 busy cores, and `--variant principled --spp 1024 --seeds 8 --frames 1`
(principled: the room lit by the point lamp alone, nothing in it but a box
at Principled's defaults), and `--variant metal --distribution MULTI_GGX
--spp 2048 --seeds 16 --frames 1` (metal: the same room with one rough gold
sphere, roughness 0.5, Blender's default Multiscatter GGX); the principled
variant once more with `--distribution MULTI_GGX --render-dir
tests/data/blender/principled_multiscatter`.

Writes into --out: `<variant>.glb` (the export) and, for each Blender frame
f of FRAMES, `<variant>/frame_000f.exr` (the mean of --seeds independent
Cycles renders of --spp samples each, half float) and
`<variant>/frame_000f.stderr.exr` (the per-pixel standard error of that
mean from the spread over the seeds). The test never runs Blender: it reads
these files.

The scene (Blender's Z-up coordinates; the exporter turns them into glTF's
+Y up): a 2 m room open towards the camera, white floor / back wall /
ceiling, red left and green right walls (Principled with Specular IOR Level
0: pure Lambertian in both renderers); a Lambertian box too (at
Principled's defaults, a GGX layer over diffuse, sweep renders it 12-17%
darker than Cycles under grazing light: a model difference, docs/blender.md,
which the comparison would otherwise trip on; the `principled` variant
is that case, matched since `--layering cycles`); a rough gold
sphere (metallic 1, roughness 0.3); a smooth solid glass sphere
(transmission 1, IOR 1.5, a closed ico-sphere) that moves between the
frames; a camera that moves too. Light: a point lamp, a spot lamp and a
square emissive panel set into the ceiling (the ceiling has a hole there,
so the panel's back face, which Cycles and the exported doubleSided
material both make emit, lights nothing).

Every Cycles setting that would otherwise make it compute something other
than sweep's estimator is set here (docs/blender.md, "Matching Cycles"):

- lamps: radius (`shadow_soft_size`) 0 and *Soft Falloff* off, so they are
  the delta lights glTF's KHR_lights_punctual describes and sweep renders;
  spot *Blend* 0 (a hard cone edge: Cycles' smoothstep blend and glTF's
  squared linear ramp differ inside the band, docs/blender.md);
- no world light (black background), no denoiser, no clamping
  (`sample_clamp_direct/indirect` 0), *Filter Glossy* 0, light threshold 0,
  no adaptive sampling, caustics on, 64 bounces of every kind;
- box pixel filter of width 1 px: sweep draws each camera sample uniformly
  over its pixel's area and adds it to that pixel alone;
- flat-shaded meshes (geometric = shading normal), so Cycles' shadow-
  terminator offset and smooth-normal reflection fix-ups play no part
  (both also set to 0 per object for good measure);
- colour management 'Standard', no look, exposure 0; EXRs are linear
  scene-referred Rec.709, as sweep's frames are;
- the GGX distribution of every Principled BSDF (--distribution): GGX,
  single scattering, which is what sweep implements (no multiple-scattering
  energy compensation). Blender's default is MULTI_GGX; with it the gold
  sphere is brighter (measured figure in docs/blender.md).

The exporter does not write the distribution, so the .glb is the same either
way.
"""

import argparse
import math
import os
import sys

import bpy
import numpy as np

FPS = 24
FRAMES = [1, 2, 3]
RES = 64


def principled(name, base, metallic=0.0, roughness=0.5, ior=1.5, specular=0.5, transmission=0.0, emission=None, strength=0.0):
    m = bpy.data.materials.new(name)
    if m.node_tree is None:  # Blender < 5.0; 5.0 always has one (and deprecates use_nodes)
        m.use_nodes = True
    n = m.node_tree.nodes["Principled BSDF"]
    n.inputs["Base Color"].default_value = (*base, 1.0)
    n.inputs["Metallic"].default_value = metallic
    n.inputs["Roughness"].default_value = roughness
    n.inputs["IOR"].default_value = ior
    n.inputs["Specular IOR Level"].default_value = specular
    n.inputs["Transmission Weight"].default_value = transmission
    if emission is not None:
        n.inputs["Emission Color"].default_value = (*emission, 1.0)
        n.inputs["Emission Strength"].default_value = strength
    return m


def checker_material():
    """The floor of the `checker` variant: an 8×8 checker image (0.7 and
    0.2 grey, 64 px, nearest filtering: 'Closest' interpolation) through
    an Image Texture node into Base Color, Specular IOR Level 0."""
    m = principled("checker", (1.0, 1.0, 1.0), roughness=1.0, specular=0.0)
    n = 64
    img = bpy.data.images.new("checker", n, n, alpha=False)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    on = ((i // 8 + j // 8) % 2 == 0)[:, :, None]
    # sRGB-encoded texels (Blender's default colour space for 8-bit images).
    px = np.where(on, 0.854, 0.485) * np.ones((n, n, 4))  # sRGB of linear 0.7 and 0.2
    px[:, :, 3] = 1.0
    img.pixels = px.ravel().astype(np.float32)
    img.pack()
    tex = m.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    m.node_tree.links.new(tex.outputs["Color"], m.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    return m


def mesh_object(name, verts, faces, material):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.data.materials.append(material)
    return ob


def quad(name, corner, u, v, material):
    """A rectangle corner, corner+u, corner+u+v, corner+v; its front face
    (counter-clockwise) faces u × v."""
    c, u, v = np.array(corner, float), np.array(u, float), np.array(v, float)
    verts = [tuple(c), tuple(c + u), tuple(c + u + v), tuple(c + v)]
    return mesh_object(name, verts, [(0, 1, 2, 3)], material)


def build(variant):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = FPS
    scene.frame_start, scene.frame_end = FRAMES[0], FRAMES[-1]

    white = principled("white", (0.7, 0.7, 0.7), roughness=1.0, specular=0.0)
    red = principled("red", (0.7, 0.08, 0.06), roughness=1.0, specular=0.0)
    green = principled("green", (0.1, 0.55, 0.12), roughness=1.0, specular=0.0)
    # Specular IOR Level 0: Lambertian, except in the `principled` variant,
    # where the box is at Principled's defaults (roughness 0.5, IOR 1.5,
    # Specular IOR Level 0.5: a GGX layer over diffuse) and the point lamp
    # lights its front faces at 70-80 degrees: the case of sweep's `--layering`
    # (docs/blender.md, "Matching Cycles").
    box = principled("box", (0.6, 0.6, 0.55), specular=0.5 if variant == "principled" else 0.0)
    only_point = variant in ("principled", "metal")
    gold = principled("gold", (1.0, 0.766, 0.336), metallic=1.0, roughness=0.3)
    glass = principled("glass", (1.0, 1.0, 1.0), roughness=0.0, ior=1.5, transmission=1.0)
    panel = principled("panel", (0.0, 0.0, 0.0), roughness=1.0, specular=0.0, emission=(1.0, 0.9, 0.75), strength=4.0)

    # Room: x, y in [-1, 1], z in [0, 2]; open at y = -1 (the camera side).
    floor = quad("floor", (-1, -1, 0), (2, 0, 0), (0, 2, 0), checker_material() if variant == "checker" else white)  # faces +Z
    if variant == "checker":
        uv = floor.data.uv_layers.new(name="UVMap")
        for loop, (u, v) in zip(uv.data, [(0, 0), (1, 0), (1, 1), (0, 1)]):
            loop.uv = (u, v)
    quad("back", (-1, 1, 0), (2, 0, 0), (0, 0, 2), white)  # faces -Y
    quad("left", (-1, -1, 0), (0, 2, 0), (0, 0, 2), red)  # faces +X
    quad("right", (1, 1, 0), (0, -2, 0), (0, 0, 2), green)  # faces -X
    # Ceiling with a square hole [-h, h]² for the panel; faces -Z.
    h = 0.25
    cv = [(-1, -1, 2), (1, -1, 2), (1, 1, 2), (-1, 1, 2), (-h, -h, 2), (h, -h, 2), (h, h, 2), (-h, h, 2)]
    cf = [(0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)]
    mesh_object("ceiling", cv, cf, white)
    if not only_point:
        quad("panel", (-h, -h, 2), (0, 2 * h, 0), (2 * h, 0, 0), panel)  # faces -Z

    if variant == "metal":
        # One large rough gold sphere (roughness 0.5) in the room lit by the
        # point lamp: Cycles' Multiscatter GGX against sweep's --multiscatter
        # (render with --distribution MULTI_GGX).
        gold5 = principled("gold", (1.0, 0.766, 0.336), metallic=1.0, roughness=0.5)
        bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=0.5, location=(0.1, 0.2, 0.5))
        ob = bpy.context.active_object
        ob.name = "gold"
        ob.data.materials.append(gold5)
    else:
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=(-0.42, 0.3, 0.35))
        ob = bpy.context.active_object
        ob.name = "box"
        ob.scale = (0.5, 0.5, 0.7)
        ob.rotation_euler = (0, 0, math.radians(25))
        ob.data.materials.append(box)

    if not only_point:
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=0.3, location=(0.45, 0.4, 0.3))
        ob = bpy.context.active_object
        ob.name = "gold"
        ob.data.materials.append(gold)

        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=0.22, location=(0.0, -0.3, 0.22))
        ob = bpy.context.active_object
        ob.name = "glass"
        ob.data.materials.append(glass)
        for f, x in zip(FRAMES, [-0.15, 0.0, 0.15]):
            ob.location.x = x
            ob.keyframe_insert("location", frame=f)

    for ob in scene.objects:
        if ob.type == "MESH":
            ob.data.shade_flat()
            ob.data.update()

    pt = bpy.data.lights.new("point", "POINT")
    pt.energy = 30.0
    pt.color = (1.0, 1.0, 1.0)
    pt.shadow_soft_size = 0.0
    pt.use_soft_falloff = False
    ob = bpy.data.objects.new("point", pt)
    ob.location = (-0.45, -0.25, 1.35)
    scene.collection.objects.link(ob)

    if not only_point:
        sp = bpy.data.lights.new("spot", "SPOT")
        sp.energy = 150.0
        sp.color = (1.0, 0.95, 0.85)
        sp.shadow_soft_size = 0.0
        sp.use_soft_falloff = False
        sp.spot_size = math.radians(40.0)
        sp.spot_blend = 0.0
        ob = bpy.data.objects.new("spot", sp)
        ob.location = (0.8, -0.7, 1.8)
        scene.collection.objects.link(ob)
        aim(ob, (0.4, 0.35, 0.25))

    cam = bpy.data.cameras.new("camera")
    cam.lens_unit = "FOV"
    cam.angle = math.radians(42.0)
    cam.sensor_fit = "AUTO"
    ob = bpy.data.objects.new("camera", cam)
    scene.collection.objects.link(ob)
    scene.camera = ob
    for f, x in zip(FRAMES, [-0.12, 0.0, 0.12]):
        ob.location = (x, -3.6, 1.0)
        aim(ob, (0.0, 0.0, 0.85))
        ob.keyframe_insert("location", frame=f)
        ob.keyframe_insert("rotation_euler", frame=f)

    world = bpy.data.worlds.new("black")
    if world.node_tree is None:
        world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0, 0, 0, 1)
    bg.inputs["Strength"].default_value = 0.0
    scene.world = world
    return scene


def aim(ob, target):
    d = np.array(target, float) - np.array(ob.location, float)
    from mathutils import Vector

    ob.rotation_euler = Vector(d).to_track_quat("-Z", "Y").to_euler()


def cycles_settings(scene, distribution):
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.blur_glossy = 0.0
    c.light_sampling_threshold = 0.0
    c.caustics_reflective = True
    c.caustics_refractive = True
    for k in ["max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces", "transparent_max_bounces", "volume_bounces"]:
        setattr(c, k, 64)
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    c.use_animated_seed = False
    scene.render.resolution_x = RES
    scene.render.resolution_y = RES
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    im = scene.render.image_settings
    im.file_format = "OPEN_EXR"
    im.color_depth = "32"
    im.exr_codec = "NONE"
    im.color_mode = "RGB"
    for ob in scene.objects:
        if ob.type == "MESH":
            ob.cycles.shadow_terminator_offset = 0.0
            ob.cycles.shadow_terminator_geometry_offset = 0.0
    for m in bpy.data.materials:
        n = m.node_tree.nodes.get("Principled BSDF")
        if n is not None:
            n.distribution = distribution


def export(path, texcoords):
    bpy.ops.export_scene.gltf(
        filepath=path,
        export_format="GLB",
        export_lights=True,
        export_cameras=True,
        export_yup=True,
        export_animations=True,
        export_texcoords=texcoords,
        export_apply=True,
    )


def read_exr(path):
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.array(img.pixels[:], dtype=np.float64).reshape(h, w, 4)[:, :, :3]
    bpy.data.images.remove(img)
    return px  # rows bottom-up, as Blender stores them


def write_exr(path, px, scene):
    h, w, _ = px.shape
    img = bpy.data.images.new("out", w, h, alpha=False, float_buffer=True)
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[:, :, :3] = px
    img.pixels = rgba.ravel()
    im = scene.render.image_settings
    im.color_depth = "16"
    im.exr_codec = "ZIP"
    img.save_render(path, scene=scene)
    im.color_depth = "32"
    im.exr_codec = "NONE"
    bpy.data.images.remove(img)


def render(scene, out_dir, spp, seeds, frames):
    import tempfile

    os.makedirs(out_dir, exist_ok=True)
    scene.cycles.samples = spp
    tmp = tempfile.mkdtemp()
    for f in frames:
        scene.frame_set(f)
        runs = []
        for s in range(seeds):
            scene.cycles.seed = 1000 + s
            p = os.path.join(tmp, f"f{f}_s{s}.exr")
            scene.render.filepath = p
            bpy.ops.render.render(write_still=True)
            runs.append(read_exr(p))
            print(f"frame {f} seed {s}: mean {runs[-1].mean():.5f}", flush=True)
        a = np.stack(runs)
        mean = a.mean(axis=0)
        se = a.std(axis=0, ddof=1) / math.sqrt(seeds)
        write_exr(os.path.join(out_dir, f"frame_{f:04d}.exr"), mean, scene)
        write_exr(os.path.join(out_dir, f"frame_{f:04d}.stderr.exr"), se, scene)
        np.save(os.path.join(tmp, f"runs_{f}.npy"), a)
    print("per-seed renders kept in", tmp)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "../../tests/data/blender"))
    ap.add_argument("--variant", default="lamps", choices=["lamps", "checker", "principled", "metal"])
    ap.add_argument("--spp", type=int, default=4096)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--distribution", default="GGX", choices=["GGX", "MULTI_GGX"])
    ap.add_argument("--frames", default=",".join(map(str, FRAMES)), help="Blender frames to render, comma-separated")
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--render-dir", default=None, help="where the EXRs go (default: OUT/VARIANT)")
    args = ap.parse_args(sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:])
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    scene = build(args.variant)
    cycles_settings(scene, args.distribution)
    export(os.path.join(out, f"{args.variant}.glb"), args.variant == "checker")
    if not args.no_render:
        render(scene, args.render_dir or os.path.join(out, args.variant), args.spp, args.seeds, [int(f) for f in args.frames.split(",")])


if __name__ == "__main__":
    main()
