//! Bad input to the real `coordinator render` binary (conventions.md,
//! "Commands"): a bad scene, flag or output folder is ONE line on stderr,
//! starting with `error:`, naming the file (or flag) and the problem, exit
//! status 2, and nothing already in the output folder is lost. Things the
//! loader can skip (a non-triangle primitive next to real geometry, a
//! non-finite vertex) are a warning, and the render still succeeds with
//! finite frames.

use serde_json::Value;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Output;
use sweep_math::{Rgb, Vec3};
use sweep_scene::{Material, SceneBuilder};
use sweep_tests::coordinator::{run, stderr_lines};
use sweep_tests::{add, ceiling_light, floor};

const PRECIOUS: &[u8] = b"a frame from an earlier render that must survive";

/// A temporary folder with a valid scene `scene.gltf` (+ `scene.bin`) and an
/// output folder `out/` that already holds `frame_0000.exr`.
struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Case {
        let dir = tempfile::tempdir().unwrap();
        let mut b = SceneBuilder::new();
        let fl = b.material(Material::diffuse("floor", Rgb::splat(0.5)));
        let li = b.material(Material::emitter("light", Rgb::splat(5.0)));
        add(&mut b, floor("floor", 2.0, fl));
        add(&mut b, ceiling_light("light", -0.5, 0.5, -0.5, 0.5, 1.5, li));
        b.camera_look_at(Vec3::new(0.0, 1.0, 3.0), Vec3::ZERO, Vec3::Y, 0.8);
        sweep_scenegen::write_gltf(&b.build(), &dir.path().join("scene.gltf")).unwrap();
        std::fs::create_dir(dir.path().join("out")).unwrap();
        std::fs::write(dir.path().join("out/frame_0000.exr"), PRECIOUS).unwrap();
        Case { dir }
    }
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn scene(&self) -> PathBuf {
        self.path("scene.gltf")
    }
    fn out(&self) -> PathBuf {
        self.path("out")
    }
    fn json(&self) -> Value {
        serde_json::from_slice(&std::fs::read(self.scene()).unwrap()).unwrap()
    }
    fn set_json(&self, v: &Value) {
        std::fs::write(self.scene(), serde_json::to_vec_pretty(v).unwrap()).unwrap();
    }
    /// `coordinator render <scene> --out <out> <extra…>`, small and fast
    /// (8×8, 2 spp, path tracing) unless `extra` says otherwise.
    fn render(&self, scene: &Path, out: &Path, extra: &[&str]) -> Output {
        let mut args: Vec<&OsStr> = vec![OsStr::new("render"), scene.as_os_str(), OsStr::new("--out"), out.as_os_str()];
        for (flag, value) in [("--resolution", "8x8"), ("--spp", "2"), ("--integrator", "pt")] {
            if !extra.contains(&flag) {
                args.extend([OsStr::new(flag), OsStr::new(value)]);
            }
        }
        args.extend(extra.iter().map(OsStr::new));
        run(&args)
    }
    /// The output folder still holds exactly the earlier frame, unchanged
    /// (no half-written or temporary files either).
    #[track_caller]
    fn assert_out_untouched(&self) {
        let names: Vec<String> =
            std::fs::read_dir(self.out()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert_eq!(names, vec!["frame_0000.exr".to_string()], "output folder changed");
        assert_eq!(std::fs::read(self.out().join("frame_0000.exr")).unwrap(), PRECIOUS, "frame_0000.exr was overwritten");
    }
}

/// Strip terminal colour codes (the log lines carry them).
fn plain(s: &str) -> String {
    let mut out = String::new();
    let mut it = s.chars().peekable();
    while let Some(c) = it.next() {
        if c == '\u{1b}' {
            for d in it.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Exit status 2 and an `error: …` line containing every one of `needles`,
/// nothing on stdout. Returns all stderr lines (colour codes removed).
///
/// Strictly the contract is "stderr is that one line"; the loader's
/// warnings (if any) are logged before it — see
/// `warnings_are_printed_once_and_never_before_an_error` — so here every
/// other line must be such a warning, and the error must be last.
#[track_caller]
fn assert_bad_input(o: &Output, needles: &[&str]) -> Vec<String> {
    let lines: Vec<String> = stderr_lines(o).iter().map(|l| plain(l)).collect();
    assert_eq!(o.status.code(), Some(2), "exit status {:?}, stderr: {lines:#?}", o.status);
    let errors: Vec<&String> = lines.iter().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "one error line, got {lines:#?}");
    assert_eq!(lines.last(), Some(errors[0]), "the error is the last line: {lines:#?}");
    for other in &lines[..lines.len() - 1] {
        assert!(other.contains(" WARN "), "stderr holds more than the error (and loader warnings): {lines:#?}");
    }
    for n in needles {
        assert!(errors[0].contains(n), "{:?} does not mention {n:?}", errors[0]);
    }
    assert!(o.stdout.is_empty(), "stdout: {}", String::from_utf8_lossy(&o.stdout));
    lines
}

/// Like [`assert_bad_input`] and the error is the ONLY line.
#[track_caller]
fn assert_one_line_error(o: &Output, needles: &[&str]) {
    let lines = assert_bad_input(o, needles);
    assert_eq!(lines.len(), 1, "stderr must be one line, got {lines:#?}");
}

/// The warning lines of a render's stderr that contain `needle`.
fn warnings_with(o: &Output, needle: &str) -> Vec<String> {
    stderr_lines(o).iter().map(|l| plain(l)).filter(|l| l.contains(" WARN ") && l.contains(needle)).collect()
}

#[test]
fn missing_scene_file() {
    let c = Case::new();
    let o = c.render(&c.path("nope.gltf"), &c.out(), &[]);
    assert_one_line_error(&o, &["nope.gltf", "could not be read"]);
    c.assert_out_untouched();
}

#[test]
fn malformed_json() {
    let c = Case::new();
    std::fs::write(c.scene(), b"{ \"asset\": { \"version\": \"2.0\" }, \"nodes\": [ oops ] }").unwrap();
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_one_line_error(&o, &["scene.gltf", "malformed glTF"]);
    c.assert_out_untouched();
}

#[test]
fn missing_bin_file() {
    let c = Case::new();
    std::fs::remove_file(c.path("scene.bin")).unwrap();
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_one_line_error(&o, &["scene.gltf", "scene.bin", "buffer 0"]);
    c.assert_out_untouched();
}

/// A second primitive on the floor mesh: the same data drawn as POINTS.
fn points_next_to_the_floor(c: &Case) {
    let mut v = c.json();
    let mut points = v["meshes"][0]["primitives"][0].clone();
    points["mode"] = 0.into();
    v["meshes"][0]["primitives"].as_array_mut().unwrap().push(points);
    c.set_json(&v);
}

/// Overwrite x of the floor's vertex 1 (used by one of its two triangles)
/// with NaN: that triangle goes, the other stays.
fn nan_vertex_in_the_floor(c: &Case) {
    let v = c.json();
    let acc = v["meshes"][0]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize;
    let view = v["accessors"][acc]["bufferView"].as_u64().unwrap() as usize;
    let off = v["bufferViews"][view]["byteOffset"].as_u64().unwrap_or(0) as usize
        + v["accessors"][acc]["byteOffset"].as_u64().unwrap_or(0) as usize
        + 12;
    let mut bin = std::fs::read(c.path("scene.bin")).unwrap();
    bin[off..off + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(c.path("scene.bin"), &bin).unwrap();
}

/// Set `mode` on the first primitive of mesh `m`.
fn set_mode(v: &mut Value, m: usize, mode: u32) {
    v["meshes"][m]["primitives"][0]["mode"] = mode.into();
}

#[test]
fn only_non_triangle_primitives_is_no_geometry() {
    let c = Case::new();
    let mut v = c.json();
    let n = v["meshes"].as_array().unwrap().len();
    for m in 0..n {
        set_mode(&mut v, m, 1); // LINES
    }
    c.set_json(&v);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_bad_input(&o, &["scene.gltf", "nothing to render", "LINES"]);
    c.assert_out_untouched();
}

#[test]
fn non_triangle_primitive_next_to_geometry_is_skipped_with_a_warning() {
    let c = Case::new();
    points_next_to_the_floor(&c);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let w = warnings_with(&o, "POINTS");
    assert!(!w.is_empty(), "a warning naming the skipped primitive:\n{}", String::from_utf8_lossy(&o.stderr));
    for l in &w {
        assert!(l.contains("scene.gltf") && l.contains("mesh 0") && l.contains("not supported"), "{l}");
    }
    assert_frame_finite(&c.out().join("frame_0000.exr"), true);
}

#[test]
fn non_finite_vertex_is_skipped_with_a_warning_and_the_frame_is_finite() {
    let c = Case::new();
    nan_vertex_in_the_floor(&c);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let w = warnings_with(&o, "non-finite vertices");
    assert!(!w.is_empty(), "a warning about the non-finite vertex:\n{}", String::from_utf8_lossy(&o.stderr));
    for l in &w {
        assert!(l.contains("scene.gltf") && l.contains("mesh 0") && l.contains("dropped 1 triangle"), "{l}");
    }
    assert_frame_finite(&c.out().join("frame_0000.exr"), true);
    // The render replaced the earlier frame (atomically: no temporary files left).
    let names: Vec<String> = std::fs::read_dir(c.out()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    // (`.sweep/` is the job's state folder: journal, snapshots; docs/distributed.md.)
    assert!(names.iter().all(|n| !n.starts_with('.') || n == ".sweep"), "temporary files left: {names:?}");
    assert_ne!(std::fs::read(c.out().join("frame_0000.exr")).unwrap(), PRECIOUS);
}

fn assert_frame_finite(p: &Path, lit: bool) {
    let (w, h, px) = sweep_film::read_exr(p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((w, h), (8, 8));
    assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "{px:?}");
    if lit {
        assert!(px.iter().flatten().any(|v| *v > 0.0), "frame is black");
    }
}

#[test]
fn absurd_resolution() {
    let c = Case::new();
    let o = c.render(&c.scene(), &c.out(), &["--resolution", "100000x100000"]);
    assert_one_line_error(&o, &["--resolution", "100000x100000"]);
    c.assert_out_untouched();
}

#[test]
fn empty_frame_range() {
    let c = Case::new();
    let o = c.render(&c.scene(), &c.out(), &["--frames", "5..2"]);
    assert_one_line_error(&o, &["--frames", "5..2", "empty"]);
    c.assert_out_untouched();
}

#[test]
fn output_folder_under_a_regular_file() {
    // Root can write anywhere, so unwritable means impossible: a folder
    // inside a regular file.
    let c = Case::new();
    let file = c.path("a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let out = file.join("out");
    let o = c.render(&c.scene(), &out, &[]);
    assert_one_line_error(&o, &[out.to_str().unwrap(), "output folder"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"not a folder");
    // --out naming the regular file itself.
    let o = c.render(&c.scene(), &file, &[]);
    assert_one_line_error(&o, &[file.to_str().unwrap(), "not a folder"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"not a folder");
    c.assert_out_untouched();
}

#[test]
fn good_input_renders() {
    // The control: the unmodified scene renders, exit 0, and replaces the
    // earlier frame with a real one.
    let c = Case::new();
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("WARN"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_frame_finite(&c.out().join("frame_0000.exr"), true);
    assert!(c.out().join("render.json").is_file() && c.out().join("frame_0000.png").is_file());
}

#[test]
fn warnings_are_printed_once_and_never_before_an_error() {
    // conventions.md: "skipped with one warning"; a bad scene is "one clear
    // message on stderr".
    let c = Case::new();
    points_next_to_the_floor(&c);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(warnings_with(&o, "POINTS").len(), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let c = Case::new();
    nan_vertex_in_the_floor(&c);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_eq!(warnings_with(&o, "non-finite vertices").len(), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let c = Case::new();
    let mut v = c.json();
    for m in 0..v["meshes"].as_array().unwrap().len() {
        set_mode(&mut v, m, 1);
    }
    c.set_json(&v);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_one_line_error(&o, &["scene.gltf", "nothing to render", "LINES"]);
}

#[test]
fn unparseable_flag_value() {
    // A value the command-line parser itself rejects.
    let c = Case::new();
    let o = c.render(&c.scene(), &c.out(), &["--spp", "lots"]);
    let lines: Vec<String> = stderr_lines(&o).iter().map(|l| plain(l)).collect();
    assert_eq!(o.status.code(), Some(2), "{lines:#?}");
    assert!(lines[0].starts_with("error: ") && lines[0].contains("--spp") && lines[0].contains("lots"), "{lines:#?}");
    c.assert_out_untouched();
}

#[test]
fn negative_fps_parses_and_is_refused() {
    // `--fps -30` used to be taken for a flag ("unexpected argument"); it
    // must reach the settings check and be refused as a value.
    let c = Case::new();
    let o = c.render(&c.scene(), &c.out(), &["--fps", "-30"]);
    assert_one_line_error(&o, &["--fps", "-30", "(0, 10000]"]);
    c.assert_out_untouched();
}

#[test]
fn impossible_sizes_are_refused_before_anything_is_written() {
    // Each used to abort with an out-of-memory backtrace (rc 134) and leave
    // a `.sweep` job folder that locked --out to those settings. Now: exit
    // 2, one line naming the limit and how to raise it, nothing written.
    let c = Case::new();
    let cases: [(&[&str], &[&str]); 4] = [
        (&["--resolution", "16384x16384", "--max-memory", "16G"], &["memory", "16.0 GiB", "--max-memory"]),
        // Every accumulator in memory (by default all but one would wait on disk).
        (
            &["--resolution", "8192x8192", "--frames", "0..60", "--max-memory", "16G", "--accumulator-memory", "100G"],
            &["60 frame accumulators", "--max-memory", "lower --accumulator-memory"],
        ),
        (&["--frames", "0..1000000"], &["--frames", "0..1000000", "100000"]),
        (&["--frames", "0..4294967295"], &["--frames", "100000"]),
    ];
    for (extra, needles) in cases {
        let o = c.render(&c.scene(), &c.out(), extra);
        assert_one_line_error(&o, needles);
        c.assert_out_untouched();
        // Into a folder that does not exist yet: it is not even created.
        let fresh = c.path("fresh");
        let o = c.render(&c.scene(), &fresh, extra);
        assert_eq!(o.status.code(), Some(2));
        assert!(!fresh.exists(), "{extra:?} left {}", fresh.display());
    }
    // A malformed limit is its own error.
    let o = c.render(&c.scene(), &c.out(), &["--max-memory", "lots"]);
    assert_one_line_error(&o, &["--max-memory", "lots"]);
}

#[test]
fn a_buffer_file_far_larger_than_its_byte_length_is_refused_unread() {
    // A 2 GiB sparse .bin behind a few-kB scene: it was read whole (and
    // shipped to every worker). It is refused from its size alone.
    let c = Case::new();
    let f = std::fs::OpenOptions::new().write(true).open(c.path("scene.bin")).unwrap();
    f.set_len(2 << 30).unwrap();
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_one_line_error(&o, &["scene.gltf", "buffer 0", "scene.bin", "byteLength"]);
    c.assert_out_untouched();
}

#[test]
fn frames_past_the_end_of_an_animation_warn_once() {
    let c = Case::new();
    let animated = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-camera/cornell-camera.gltf");
    let out = c.path("animated");
    let o = c.render(&animated, &out, &["--frames", "100000..100002", "--resolution", "4x4", "--spp", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let w = warnings_with(&o, "past its end");
    assert_eq!(w.len(), 1, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(w[0].contains("--frames 100000..100002") && w[0].contains("the animation has"), "{}", w[0]);
    // The control: frames inside the animation, and a static scene, say nothing.
    let o = c.render(&animated, &c.path("inside"), &["--frames", "0..2", "--resolution", "4x4", "--spp", "1"]);
    assert!(warnings_with(&o, "past its end").is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = c.render(&c.scene(), &c.out(), &["--frames", "5..7"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(warnings_with(&o, "past its end").is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn weak_tokens_are_refused_on_a_public_address() {
    // "change-me" (the compose file's old default) on 0.0.0.0 over plain
    // HTTP was accepted without a word. Refused before anything listens.
    let c = Case::new();
    let (scene, out) = (c.scene(), c.out());
    for (token, why) in [("change-me", "placeholder"), ("short-token", "fewer than 16"), ("aaaaaaaaaaaaaaaaaaaaaaaa", "distinct")] {
        let words = ["serve", scene.to_str().unwrap(), "--out", out.to_str().unwrap(), "--listen", "0.0.0.0:0", "--token", token];
        let args: Vec<&OsStr> = words.iter().map(OsStr::new).collect();
        let o = run(&args);
        let lines: Vec<String> = stderr_lines(&o).iter().map(|l| plain(l)).collect();
        assert_eq!(o.status.code(), Some(2), "{lines:#?}");
        let last = lines.last().unwrap();
        assert!(last.starts_with("error: ") && last.contains("too weak") && last.contains(why), "{lines:#?}");
        c.assert_out_untouched();
    }
}

/// Make the scene's emissive material black (the file then has no emitter).
fn darken(c: &Case) -> Value {
    let mut v = c.json();
    for m in v["materials"].as_array_mut().unwrap() {
        if let Some(o) = m.as_object_mut() {
            o.remove("emissiveFactor");
            o.remove("extensions");
        }
    }
    v
}

#[test]
fn scene_with_no_emitter_is_refused_not_rendered_black() {
    // issue 13 item 1: no emissive material on any rendered mesh and no
    // punctual light ⇒ exit 2 naming the file, never a silent black frame.
    let c = Case::new();
    c.set_json(&darken(&c));
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_bad_input(&o, &["scene.gltf", "nothing emits light"]);
    c.assert_out_untouched();
    // A black punctual light is no emitter either.
    let mut v = darken(&c);
    v["extensionsUsed"] = serde_json::json!(["KHR_lights_punctual"]);
    v["extensions"] = serde_json::json!({"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 0.0}]}});
    v["nodes"].as_array_mut().unwrap().push(serde_json::json!({"translation": [0.0, 1.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let n = v["nodes"].as_array().unwrap().len() - 1;
    v["scenes"][0]["nodes"].as_array_mut().unwrap().push(n.into());
    c.set_json(&v);
    let o = c.render(&c.scene(), &c.out(), &[]);
    assert_bad_input(&o, &["scene.gltf", "nothing emits light"]);
    c.assert_out_untouched();
}

#[test]
fn scene_lit_only_by_a_required_punctual_light_renders() {
    // What Blender writes: KHR_lights_punctual used and required. It used
    // to be refused ("not supported"); now the lamp lights the frame.
    let c = Case::new();
    let mut v = darken(&c);
    v["extensionsUsed"] = serde_json::json!(["KHR_lights_punctual"]);
    v["extensionsRequired"] = serde_json::json!(["KHR_lights_punctual"]);
    v["extensions"] = serde_json::json!({"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 2000.0}]}});
    v["nodes"].as_array_mut().unwrap().push(serde_json::json!({"translation": [0.0, 1.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let n = v["nodes"].as_array().unwrap().len() - 1;
    v["scenes"][0]["nodes"].as_array_mut().unwrap().push(n.into());
    c.set_json(&v);
    let o = c.render(&c.scene(), &c.out(), &["--light-units", "literal"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("not supported"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_frame_finite(&c.out().join("frame_0000.exr"), true);
    let rj: Value = serde_json::from_slice(&std::fs::read(c.out().join("render.json")).unwrap()).unwrap();
    assert_eq!(rj["settings"]["light_units"], "literal", "{rj}");
    assert_eq!(rj["scene"]["light_units"]["in_force"], "literal");
    assert_eq!(rj["scene"]["punctual_lights"][0]["type"], "point");
    // A bad value of the flag is bad input.
    let o = c.render(&c.scene(), &c.path("out2"), &["--light-units", "lumens"]);
    assert_one_line_error(&o, &["--light-units", "lumens"]);
}

#[test]
fn glass_without_volume_is_read_per_mesh_and_the_flag_forces_thin() {
    // One glass material, as Blender writes it (no KHR_materials_volume),
    // on a closed cube and on the open floor: render.json says which
    // reading each got; --glass thin forces the glTF-spec reading.
    let c = Case::new();
    let mut b = SceneBuilder::new();
    let glass = b.material(Material {
        name: "Glass".into(),
        kind: sweep_scene::MaterialKind::Glass { ior: 1.45, tint: Rgb::WHITE, thin: true },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let li = b.material(Material::emitter("light", Rgb::splat(5.0)));
    let ground = b.material(Material::diffuse("ground", Rgb::splat(0.5)));
    // A diffuse ground below the glass pane, seen through it.
    add(&mut b, sweep_scene::shapes::quad("ground", Vec3::new(-3.0, -0.5, -3.0), Vec3::Z * 6.0, Vec3::X * 6.0, ground));
    add(&mut b, floor("floor", 2.0, glass));
    add(&mut b, sweep_scene::shapes::cuboid("cube", Vec3::splat(-0.3), Vec3::splat(0.3), glass));
    add(&mut b, ceiling_light("light", -0.5, 0.5, -0.5, 0.5, 1.5, li));
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.0), Vec3::ZERO, Vec3::Y, 0.8);
    sweep_scenegen::write_gltf(&b.build(), &c.scene()).unwrap();
    let mut v = c.json();
    for m in v["materials"].as_array_mut().unwrap() {
        if let Some(e) = m.get_mut("extensions").and_then(Value::as_object_mut) {
            e.remove("KHR_materials_volume");
        }
    }
    c.set_json(&v);
    let scene_of = |out: &Path, key: &str| -> Value {
        let rj: Value = serde_json::from_slice(&std::fs::read(out.join("render.json")).unwrap()).unwrap();
        rj["scene"][key].clone()
    };
    let glass_of = |out: &Path| scene_of(out, "glass");
    let o = c.render(&c.scene(), &c.path("auto"), &["--spp", "8"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let g = glass_of(&c.path("auto"));
    assert_eq!(g["in_force"], "auto", "{g}");
    // The plastic base weighting in force is recorded too (default cycles).
    assert_eq!(scene_of(&c.path("auto"), "layering")["in_force"], "cycles");
    assert_eq!(scene_of(&c.path("auto"), "multiscatter")["in_force"], false);
    let reading = |g: &Value, mesh: &str| -> String {
        let ms = g["materials"].as_array().unwrap();
        let m = ms.iter().find(|m| m["meshes"].as_array().unwrap().iter().any(|x| x == mesh)).unwrap_or_else(|| panic!("{mesh}: {g}"));
        m["reading"].as_str().unwrap().to_string()
    };
    assert_eq!((reading(&g, "cube"), reading(&g, "floor")), ("solid".into(), "thin".into()), "{g}");
    let o = c.render(&c.scene(), &c.path("thin"), &["--spp", "8", "--glass", "thin", "--layering", "reciprocal", "--multiscatter"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let g = glass_of(&c.path("thin"));
    assert_eq!(g["in_force"], "thin", "{g}");
    assert_eq!(scene_of(&c.path("thin"), "layering")["in_force"], "reciprocal");
    assert_eq!(scene_of(&c.path("thin"), "multiscatter")["in_force"], true);
    assert_eq!((reading(&g, "cube"), reading(&g, "floor")), ("thin".into(), "thin".into()), "{g}");
    // The two readings render differently (refraction through the cube).
    assert_frame_finite(&c.path("auto/frame_0000.exr"), true);
    assert_ne!(std::fs::read(c.path("auto/frame_0000.exr")).unwrap(), std::fs::read(c.path("thin/frame_0000.exr")).unwrap());
    let o = c.render(&c.scene(), &c.path("bad"), &["--glass", "solid"]);
    assert_one_line_error(&o, &["--glass", "solid"]);
    let o = c.render(&c.scene(), &c.path("bad2"), &["--layering", "kelemen"]);
    assert_one_line_error(&o, &["--layering", "kelemen"]);
}
