//! Shared helpers of the end-to-end tests (`tests/*.rs`):
//!
//! * [`Stats`] and the z-test thresholds every statistical assertion uses:
//!   tolerances come from the *measured* sample variance (per pixel, per
//!   block or across independent iterations), never from a hand-picked
//!   epsilon. A family of `m` comparisons is tested at
//!   [`z_crit`]`(m)` (Bonferroni at a family-wise false-alarm rate of 1e-4,
//!   and never below 4σ); seeds are fixed, so nothing flakes.
//! * [`render_runs`]: render a frame of a [`World`] with the integrator its settings name as
//!   `k` independent iterations (different sample streams), which gives an
//!   unbiased per-pixel variance estimate with `k − 1` degrees of freedom.
//! * [`analytic`]: closed forms (irradiance from a parallel rectangle).
//! * [`coordinator`]: locating (building if needed) and running the real
//!   `coordinator` binary.

use std::sync::Arc;

use sweep_film::FrameBuffer;
use sweep_math::{AnimatedTransform, Rgb, Vec3};
use sweep_core::{RenderSettings, TaskKey, TaskStats, World};
use sweep_scene::{Material, MaterialKind, Scene, SceneBuilder, shapes};

pub use sweep_integrators::pt;

// ------------------------------------------------------------- statistics

/// Sample mean and unbiased sample variance of a set of values.
#[derive(Clone, Copy, Debug)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    /// Unbiased sample variance (n − 1 in the denominator).
    pub var: f64,
}

impl Stats {
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Stats {
        // Welford: stable for large n.
        let (mut n, mut mean, mut m2) = (0usize, 0.0f64, 0.0f64);
        for x in xs {
            n += 1;
            let d = x - mean;
            mean += d / n as f64;
            m2 += d * (x - mean);
        }
        Stats { n, mean, var: if n > 1 { m2 / (n - 1) as f64 } else { f64::NAN } }
    }
    /// Standard error of the mean.
    pub fn se(&self) -> f64 {
        (self.var / self.n as f64).sqrt()
    }
}

/// Complementary error function (one implementation for the project, in sweep-metrics).
pub use sweep_metrics::ensemble::erfc;

/// Two-sided tail probability of a standard normal beyond |z|.
pub fn two_sided_p(z: f64) -> f64 {
    erfc(z.abs() / std::f64::consts::SQRT_2)
}

/// Family-wise false-alarm rate of every statistical test in this crate.
pub const FAMILY_ALPHA: f64 = 1e-4;

/// Critical |z| for `m` simultaneous two-sided comparisons: Bonferroni at
/// [`FAMILY_ALPHA`], and at least 4 (the brief's "4·SE").
pub fn z_crit(m: usize) -> f64 {
    let target = FAMILY_ALPHA / m.max(1) as f64;
    // two_sided_p is decreasing in z: bisect.
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if two_sided_p(mid) > target { lo = mid } else { hi = mid }
    }
    hi.max(4.0)
}

/// Two-sided tail probability P(|T| > t) of Student's t with `dof` (≥ 1)
/// degrees of freedom, by the finite sums of Abramowitz & Stegun 26.7.3–4
/// for A(t|ν) = P(|T| ≤ t), θ = atan(t/√ν):
/// ν odd: (2/π)[θ + sinθ(cosθ + ⅔cos³θ + … + (2·4⋯(ν−3))/(1·3⋯(ν−2))cos^{ν−2}θ)],
/// ν even: sinθ[1 + ½cos²θ + (1·3)/(2·4)cos⁴θ + … + (1·3⋯(ν−3))/(2·4⋯(ν−2))cos^{ν−2}θ].
/// The tail is 1 − A, exact to ~1e-16 absolute (ample for p ≳ 1e-10).
pub fn two_sided_t_p(t: f64, dof: u32) -> f64 {
    let nu = dof.max(1);
    let th = (t.abs() / (nu as f64).sqrt()).atan();
    let (s, c) = th.sin_cos();
    let a = if nu % 2 == 1 {
        // term_k = (2·4⋯(2k))/(1·3⋯(2k+1)) cos^{2k+1}θ for k = 0 … (ν−3)/2.
        let (mut term, mut sum) = (c, 0.0);
        for k in 0..nu.saturating_sub(1) / 2 {
            sum += term;
            term *= c * c * (2 * k + 2) as f64 / (2 * k + 3) as f64;
        }
        2.0 / std::f64::consts::PI * (th + if nu > 1 { s * sum } else { 0.0 })
    } else {
        // term_k = (1·3⋯(2k−1))/(2·4⋯(2k)) cos^{2k}θ for k = 0 … (ν−2)/2.
        let (mut term, mut sum) = (1.0, 0.0);
        for k in 0..nu / 2 {
            sum += term;
            term *= c * c * (2 * k + 1) as f64 / (2 * k + 2) as f64;
        }
        s * sum
    };
    (1.0 - a).clamp(0.0, 1.0)
}

/// Critical |t| for `m` simultaneous two-sided comparisons of statistics
/// distributed as Student's t with `dof` degrees of freedom: Bonferroni at
/// [`FAMILY_ALPHA`] (the t counterpart of [`z_crit`], without its floor; a
/// z-score whose standard error is estimated from k replicas is t with
/// k − 1 dof, and far heavier-tailed than a normal at these levels: for
/// k = 16 and 200 tests about 7 instead of 4.9).
pub fn t_crit(m: usize, dof: u32) -> f64 {
    t_quantile_two_sided(FAMILY_ALPHA / m.max(1) as f64, dof)
}

/// The |t| beyond which Student's t with `dof` degrees of freedom lies with
/// probability `p` (two-sided), by bisection on [`two_sided_t_p`].
pub fn t_quantile_two_sided(p: f64, dof: u32) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1e7f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if two_sided_t_p(mid, dof) > p { lo = mid } else { hi = mid }
    }
    hi
}

/// Rec. 709 luminance of an f64 pixel (what block statistics are taken of).
pub fn lum(p: [f64; 3]) -> f64 {
    0.212_671 * p[0] + 0.715_160 * p[1] + 0.072_169 * p[2]
}

// --------------------------------------------------------------- rendering

/// Settings for a small test render: one frame (0), `spp` samples, max depth 64.
pub fn settings(width: u32, height: u32, spp: u32, seed: u64) -> RenderSettings {
    RenderSettings { width, height, spp, seed, first_frame: 0, end_frame: 1, ..RenderSettings::default() }
}

pub fn world(scene: Scene, settings: RenderSettings) -> World {
    World::new(Arc::new(scene), settings)
}

/// `k` independent renders (iterations 0..k, so different sample streams)
/// of one frame, with the integrator the settings name (`pt::run_task` for
/// `pt`; PMC-ER prepares its preprocess for every run).
pub struct Runs {
    pub width: u32,
    pub height: u32,
    /// One buffer per iteration, each the mean of `spp` samples per pixel.
    pub iters: Vec<FrameBuffer>,
    pub stats: TaskStats,
}

pub fn render_runs(world: &World, frame: u32, k: u32) -> Runs {
    let mut stats = TaskStats::default();
    let iters = (0..k)
        .map(|iteration| {
            let r = sweep_integrators::run_task(world, TaskKey { iteration, frame });
            stats.add(&r.stats);
            r.buffer
        })
        .collect();
    Runs { width: world.settings.width, height: world.settings.height, iters, stats }
}

/// One render of `scene` at frame 0 with `settings`: buffer and stats.
pub fn render_once(scene: Scene, settings: RenderSettings) -> (FrameBuffer, TaskStats) {
    let w = world(scene, settings);
    let r = pt::run_task(&w, TaskKey { iteration: 0, frame: 0 });
    (r.buffer, r.stats)
}

/// Every pixel finite and non-negative, and no sample was dropped as non-finite.
#[track_caller]
pub fn assert_clean(buf: &FrameBuffer, stats: &TaskStats, what: &str) {
    assert_eq!(stats.non_finite, 0, "{what}: {} non-finite samples were dropped", stats.non_finite);
    for (i, p) in buf.px.iter().enumerate() {
        assert!(
            p.iter().all(|v| v.is_finite() && *v >= 0.0),
            "{what}: pixel ({}, {}) = {p:?}",
            i % buf.width as usize,
            i / buf.width as usize
        );
    }
}

impl Runs {
    pub fn n(&self) -> usize {
        self.iters.len()
    }
    #[track_caller]
    pub fn assert_clean(&self, what: &str) {
        for b in &self.iters {
            assert_clean(b, &self.stats, what);
        }
    }
    /// Mean over iterations.
    pub fn mean(&self) -> FrameBuffer {
        let mut m = FrameBuffer::new(self.width, self.height);
        for b in &self.iters {
            m.merge(b);
        }
        m.scaled(1.0 / self.n() as f64)
    }
    /// Per pixel: mean over iterations of `f(pixel)` and the variance of that
    /// mean (sample variance across iterations / k).
    pub fn pixel_mean_var(&self, f: impl Fn([f64; 3]) -> f64) -> Vec<(f64, f64)> {
        let n = self.width as usize * self.height as usize;
        (0..n)
            .map(|i| {
                let s = Stats::of(self.iters.iter().map(|b| f(b.px[i])));
                (s.mean, s.var / s.n as f64)
            })
            .collect()
    }
    /// Means of `f` over `bs`×`bs` pixel blocks with their standard errors
    /// (from the per-pixel variances across iterations: pixels are
    /// independent, so the block's variance is the sum of theirs / n²).
    pub fn blocks(&self, bs: u32, f: impl Fn([f64; 3]) -> f64) -> Vec<Block> {
        let pv = self.pixel_mean_var(f);
        let mut out = Vec::new();
        for by in 0..self.height / bs {
            for bx in 0..self.width / bs {
                let (mut s, mut v, mut n) = (0.0, 0.0, 0.0);
                for y in by * bs..(by + 1) * bs {
                    for x in bx * bs..(bx + 1) * bs {
                        let (m, var) = pv[(y * self.width + x) as usize];
                        s += m;
                        v += var;
                        n += 1.0;
                    }
                }
                out.push(Block { x: bx * bs, y: by * bs, mean: s / n, se: (v / (n * n)).sqrt() });
            }
        }
        out
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Block {
    pub x: u32,
    pub y: u32,
    pub mean: f64,
    pub se: f64,
}

/// Outcome of a family of z-tests.
#[derive(Clone, Debug)]
pub struct ZReport {
    /// Number of blocks compared.
    pub m: usize,
    /// Critical |z| for the blocks ([`z_crit`]`(m)`).
    pub crit: f64,
    pub worst: f64,
    pub worst_at: String,
    /// z of the difference of the two images' means (all blocks pooled),
    /// tested at [`z_crit`]`(1)`: catches a small shift spread over the image.
    pub global: f64,
}

impl ZReport {
    pub fn ok(&self) -> bool {
        self.worst < self.crit && self.global < z_crit(1)
    }
}

/// Compare two renders block by block: z = (a − b)/√(se_a² + se_b²) for
/// each `bs`×`bs` luminance block (the two renders must use independent
/// sample streams, e.g. different seeds). Blocks where both sides are
/// exactly zero with zero variance (nothing visible) are skipped;
/// a zero-variance block that differs counts as an infinite z.
pub fn compare_blocks(a: &Runs, b: &Runs, bs: u32) -> ZReport {
    let (ba, bb) = (a.blocks(bs, lum), b.blocks(bs, lum));
    let mut zs = Vec::new();
    for (x, y) in ba.iter().zip(&bb) {
        let se = (x.se * x.se + y.se * y.se).sqrt();
        let d = (x.mean - y.mean).abs();
        if se == 0.0 {
            zs.push((if d == 0.0 { 0.0 } else { f64::INFINITY }, x, y));
        } else {
            zs.push((d / se, x, y));
        }
    }
    let crit = z_crit(zs.len());
    let (worst, x, y) = zs.iter().copied().fold((0.0, &ba[0], &bb[0]), |acc, z| if z.0 > acc.0 { z } else { acc });
    let n = ba.len() as f64;
    let gd = ba.iter().zip(&bb).map(|(x, y)| x.mean - y.mean).sum::<f64>() / n;
    let gse = ba.iter().zip(&bb).map(|(x, y)| x.se * x.se + y.se * y.se).sum::<f64>().sqrt() / n;
    let global = if gse > 0.0 {
        gd.abs() / gse
    } else if gd == 0.0 {
        0.0
    } else {
        f64::INFINITY
    };
    ZReport {
        global,
        m: zs.len(),
        crit,
        worst,
        worst_at: format!("block at ({}, {}): {} ± {} vs {} ± {}", x.x, x.y, x.mean, x.se, y.mean, y.se),
    }
}

/// Compare a render with per-pixel expected values `expected[i]` (of `f`,
/// already averaged over the pixel's area): the pixels' residuals
/// r = mean − expected are independent, so their average is normal with a
/// standard error measured from the per-pixel variances. Returns
/// (mean residual, its SE, z) over the pixels selected by `keep`.
pub fn residual_z(runs: &Runs, expected: &[f64], f: impl Fn([f64; 3]) -> f64, keep: impl Fn(usize) -> bool) -> (f64, f64, f64) {
    let pv = runs.pixel_mean_var(f);
    let (mut s, mut v, mut n) = (0.0, 0.0, 0.0);
    for (i, (m, var)) in pv.iter().enumerate() {
        if keep(i) {
            s += m - expected[i];
            v += var;
            n += 1.0;
        }
    }
    let (mean, se) = (s / n, (v / (n * n)).sqrt());
    (mean, se, mean.abs() / se)
}

// ------------------------------------------------------------------ scenes

/// A material that is diffuse with `albedo` and emits `emission`.
pub fn emissive_diffuse(name: &str, albedo: f32, emission: f32, double_sided: bool) -> Material {
    Material { name: name.into(), kind: MaterialKind::Diffuse { albedo: Rgb::splat(albedo) }, emission: Rgb::splat(emission), double_sided }
}

pub fn glass(name: &str, ior: f32) -> Material {
    Material {
        name: name.into(),
        kind: MaterialKind::Glass { ior, tint: Rgb::WHITE, thin: false },
        emission: Rgb::BLACK,
        double_sided: false,
    }
}

pub fn mirror(name: &str, r: f32) -> Material {
    Material { name: name.into(), kind: MaterialKind::Mirror { reflectance: Rgb::splat(r) }, emission: Rgb::BLACK, double_sided: false }
}

/// Add a fixed instance of `mesh`.
pub fn add(b: &mut SceneBuilder, mesh: sweep_scene::Mesh) -> u32 {
    let name = mesh.name.clone();
    let m = b.mesh(mesh);
    b.instance(&name, m, AnimatedTransform::identity())
}

/// A one-sided rectangular emitter in the plane y = `h`, facing down (−Y),
/// covering x ∈ [x0, x1], z ∈ [z0, z1].
pub fn ceiling_light(name: &str, x0: f32, x1: f32, z0: f32, z1: f32, h: f32, material: u32) -> sweep_scene::Mesh {
    // X × Z = −Y: the lit side faces down.
    shapes::quad(name, Vec3::new(x0, h, z0), Vec3::X * (x1 - x0), Vec3::Z * (z1 - z0), material)
}

/// A floor in the plane y = 0, facing up, covering [−half, half]² in x, z.
pub fn floor(name: &str, half: f32, material: u32) -> sweep_scene::Mesh {
    // Z × X = +Y.
    shapes::quad(name, Vec3::new(-half, 0.0, -half), Vec3::Z * (2.0 * half), Vec3::X * (2.0 * half), material)
}

/// Expected value of every pixel of `w`'s camera at `time` when the only
/// thing it can see is the plane y = 0 with radiance `l(x, z)` (0 where the
/// plane ends): the radiance averaged over the pixel's area in the image
/// plane (the renderer's pixel samples are uniform there), by a `q`×`q`
/// midpoint rule on the camera's own rays. Rays that do not go down see 0.
pub fn floor_pixel_expectation(w: &World, q: u32, time: f32, l: impl Fn(f64, f64) -> f64 + Sync) -> Vec<f64> {
    use rayon::prelude::*;
    let cam = &w.camera;
    let (wd, ht) = (cam.width, cam.height);
    (0..wd * ht)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % wd, i / wd);
            let mut s = 0.0;
            for j in 0..q {
                for k in 0..q {
                    let r = cam.ray(x as f32 + (k as f32 + 0.5) / q as f32, y as f32 + (j as f32 + 0.5) / q as f32, time);
                    let (o, d) = (r.o.as_dvec3(), r.d.as_dvec3());
                    if d.y < 0.0 {
                        let t = -o.y / d.y;
                        s += l(o.x + t * d.x, o.z + t * d.z);
                    }
                }
            }
            s / (q * q) as f64
        })
        .collect()
}

// ---------------------------------------------------------------- analytic

pub mod analytic {
    use std::f64::consts::PI;

    /// Form factor from a differential area (normal +n) to a parallel
    /// rectangle [0, a] × [0, b] at distance h, with one corner straight
    /// above the point (Howell's catalogue, configuration B-3 /
    /// Siegel & Howell: F = 1/(2π)·[A/√(1+A²)·atan(B/√(1+A²)) + B/√(1+B²)·atan(A/√(1+B²))],
    /// A = a/h, B = b/h). Signed: odd in a and in b, so rectangles not
    /// above the point are sums of corner rectangles.
    pub fn corner_form_factor(a: f64, b: f64, h: f64) -> f64 {
        let (sa, sb) = (a.signum(), b.signum());
        let (a, b) = (a.abs() / h, b.abs() / h);
        let (ra, rb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        sa * sb * (a / ra * (b / ra).atan() + b / rb * (a / rb).atan()) / (2.0 * PI)
    }

    /// Form factor from a differential area at (px, pz) on the plane y = 0
    /// (normal +Y) to the rectangle x ∈ [x0, x1], z ∈ [z0, z1] at height h.
    /// The irradiance from a Lambertian emitter of radiance Le is π·Le·F.
    pub fn rect_form_factor(px: f64, pz: f64, x0: f64, x1: f64, z0: f64, z1: f64, h: f64) -> f64 {
        let g = |x: f64, z: f64| corner_form_factor(x - px, z - pz, h);
        g(x1, z1) - g(x0, z1) - g(x1, z0) + g(x0, z0)
    }

    /// The same by brute-force midpoint quadrature of cosθ·cosθ'/(π r²)
    /// (to check the closed form in the tests themselves).
    #[allow(clippy::too_many_arguments)]
    pub fn rect_form_factor_quadrature(px: f64, pz: f64, x0: f64, x1: f64, z0: f64, z1: f64, h: f64, n: usize) -> f64 {
        let (dx, dz) = ((x1 - x0) / n as f64, (z1 - z0) / n as f64);
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                let x = x0 + (i as f64 + 0.5) * dx - px;
                let z = z0 + (j as f64 + 0.5) * dz - pz;
                let r2 = x * x + z * z + h * h;
                s += h * h / (PI * r2 * r2) * dx * dz;
            }
        }
        s
    }
}

// ------------------------------------------------------------- the binary

/// Running the real `coordinator` binary (of the `sweep-coordinator`
/// package).
///
/// `CARGO_BIN_EXE_coordinator` exists only for sweep-coordinator's own
/// integration tests, and `cargo test -p sweep-tests` never builds that
/// binary (`cargo test --workspace` does, for those tests), so [`exe`]
/// finds it in this test executable's target folder
/// (`<target>/<profile dir>/deps/<test>` → `<target>/<profile dir>/coordinator`)
/// and uses it when it is newer than every source and manifest of the
/// workspace; otherwise it builds it, once per test process, with
/// `cargo build --profile <this executable's profile> -p sweep-tests -p sweep-coordinator --bin coordinator`
/// into the same target folder (cargo has released its lock by the time
/// tests run, and with these packages selected the features are those of
/// `cargo test -p sweep-tests`, so only the binary itself is linked).
/// `SWEEP_COORDINATOR=/path/to/coordinator` skips all this.
pub mod coordinator {
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output};
    use std::sync::OnceLock;

    fn build() -> Result<PathBuf, String> {
        if let Some(p) = std::env::var_os("SWEEP_COORDINATOR") {
            return Ok(PathBuf::from(p));
        }
        if let Some(p) = fresh_existing() {
            return Ok(p);
        }
        let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
        let profile_dir =
            exe.parent().and_then(Path::parent).ok_or_else(|| format!("{}: not in <target>/<profile>/deps", exe.display()))?;
        let target_dir = profile_dir.parent().ok_or("no target folder")?;
        // The `test` and `dev` profiles share the `debug` folder; this
        // executable was built with `test`, so reusing it reuses its artifacts.
        let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
            Some("debug") => "test".to_string(),
            Some("release") => "release".to_string(),
            Some(other) => other.to_string(),
            None => return Err(format!("{}: no profile folder name", profile_dir.display())),
        };
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| env!("CARGO").into());
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
        let mut cmd = Command::new(cargo);
        // Cargo sets these for the test process; a build script that reruns
        // on one of them (ring: CARGO_MANIFEST_DIR) would otherwise be rebuilt
        // here and again by the next plain `cargo test`, and so on.
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy();
            if k.starts_with("CARGO_PKG_")
                || k.starts_with("CARGO_BIN_EXE_")
                || [
                    "CARGO_MANIFEST_DIR",
                    "CARGO_MANIFEST_PATH",
                    "CARGO_CRATE_NAME",
                    "CARGO_BIN_NAME",
                    "CARGO_PRIMARY_PACKAGE",
                    "CARGO_TARGET_TMPDIR",
                    "CARGO_RUSTC_CURRENT_DIR",
                    "OUT_DIR",
                ]
                .contains(&k.as_ref())
            {
                cmd.env_remove(k.as_ref());
            }
        }
        let out = cmd
            // `-p sweep-tests` too: features are then unified exactly as for
            // `cargo test -p sweep-tests` (which builds sweep-coordinator's
            // library with them), so every dependency is already fresh.
            .args(["build", "--quiet", "--profile", &profile, "-p", "sweep-tests", "-p", "sweep-coordinator", "--bin", "coordinator"])
            .arg("--manifest-path")
            .arg(&manifest)
            .arg("--target-dir")
            .arg(target_dir)
            .output()
            .map_err(|e| format!("cannot run cargo: {e}"))?;
        if !out.status.success() {
            return Err(format!("building the coordinator failed ({}):\n{}", out.status, String::from_utf8_lossy(&out.stderr)));
        }
        let bin = profile_dir.join(format!("coordinator{}", std::env::consts::EXE_SUFFIX));
        if !bin.is_file() {
            return Err(format!("{}: not produced by the build", bin.display()));
        }
        Ok(bin)
    }

    /// Newest modification time of the workspace's sources and manifests
    /// (`.rs`, `.toml`, `.proto`, `Cargo.lock`), outside `target` and
    /// hidden folders.
    fn newest_source(root: &Path) -> Option<std::time::SystemTime> {
        let mut newest = None;
        let mut stack = vec![root.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).ok()?.flatten() {
                let name = e.file_name();
                let name = name.to_string_lossy();
                let ft = e.file_type().ok()?;
                if ft.is_dir() {
                    if !name.starts_with('.') && name != "target" {
                        stack.push(e.path());
                    }
                } else if name.ends_with(".rs") || name.ends_with(".toml") || name.ends_with(".proto") || name == "Cargo.lock" {
                    let m = e.metadata().ok()?.modified().ok()?;
                    newest = Some(newest.map_or(m, |n: std::time::SystemTime| n.max(m)));
                }
            }
        }
        newest
    }

    /// The binary the current test run's build left behind, if it is newer
    /// than every source (so it was built from them).
    fn fresh_existing() -> Option<PathBuf> {
        let exe = std::env::current_exe().ok()?;
        let bin = exe.parent()?.parent()?.join(format!("coordinator{}", std::env::consts::EXE_SUFFIX));
        let built = std::fs::metadata(&bin).ok()?.modified().ok()?;
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent()?;
        (built > newest_source(root)?).then_some(bin)
    }

    /// Path to an up-to-date `coordinator` binary (built on first use).
    pub fn exe() -> &'static Path {
        static EXE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
        match EXE.get_or_init(build) {
            Ok(p) => p,
            Err(e) => panic!("{e}"),
        }
    }

    /// Run `coordinator <args>` with a fixed environment (no RUST_LOG from
    /// the caller, two threads).
    pub fn run(args: &[&std::ffi::OsStr]) -> Output {
        Command::new(exe())
            .args(args)
            .env_remove("RUST_LOG")
            .env("RAYON_NUM_THREADS", "2")
            .output()
            .expect("cannot start the coordinator binary")
    }

    /// The lines of a process's stderr.
    pub fn stderr_lines(o: &Output) -> Vec<String> {
        String::from_utf8_lossy(&o.stderr).lines().map(str::to_string).collect()
    }
}

/// The hard case of camera rays grazing a 20 km floor: the camera 5 cm
/// above it looking at the horizon, lit by an emitter of radiance `le` over
/// `rect` = [x0, x1, z0, z1] at height `h` (tests/hard_cases.rs and
/// hard_cases_pmcer.rs).
pub fn grazing_plane(rho: f32, le: f32, h: f32, rect: [f32; 4]) -> Scene {
    let mut b = SceneBuilder::new();
    let fl = b.material(Material::diffuse("floor", Rgb::splat(rho)));
    let li = b.material(Material::emitter("light", Rgb::splat(le)));
    add(&mut b, floor("floor", 1e4, fl));
    add(&mut b, ceiling_light("light", rect[0], rect[1], rect[2], rect[3], h, li));
    b.camera_look_at(Vec3::new(0.0, 0.05, 0.0), Vec3::new(0.0, 0.05, -1.0), Vec3::Y, 0.04);
    b.build()
}

/// A square light of half-size `half` and radiance `le` at height `h` over
/// a 50 m floor of albedo `rho`, seen obliquely (the tiny-light hard case).
pub fn light_over_floor(rho: f32, le: f32, half: f32, h: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let fl = b.material(Material::diffuse("floor", Rgb::splat(rho)));
    let li = b.material(Material::emitter("light", Rgb::splat(le)));
    add(&mut b, floor("floor", 50.0, fl));
    add(&mut b, ceiling_light("light", -half, half, -half, half, h, li));
    b.camera_look_at(Vec3::new(0.1, 0.6, 0.0), Vec3::new(0.3, 0.0, 0.0), -Vec3::Z, 0.8);
    b.build()
}
