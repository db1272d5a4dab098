//! Image textures: decoded images in linear f32 and the glTF sampler that
//! reads them (glTF 2.0 §3.8: samplers, wrap modes, filters; §3.9.2: uv
//! origin at the image's top-left, v growing downward) with
//! `KHR_texture_transform`.
//!
//! Images are decoded once per job by the loader and shared by every
//! material that uses them. Colour images (baseColor, emissive) are
//! converted from sRGB to linear at decode (IEC 61966-2-1); data images
//! (metallicRoughness, normal) are kept as the file's numbers / 255 (or
//! 65535). Filtering is nearest or bilinear per the sampler's `magFilter`;
//! there are no mipmaps (a texture seen from far away aliases instead of
//! blurring: path tracing averages many samples per pixel, so it shows as
//! the image's mean, not as moiré, once enough samples are taken).

use std::sync::Arc;

/// A decoded image: `width × height` RGBA texels, row 0 at the top (glTF's
/// uv origin), linear values.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Row-major, top row first.
    pub texels: Vec<[f32; 4]>,
}

/// How a coordinate outside [0, 1] is brought back (glTF sampler
/// `wrapS`/`wrapT`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

/// Magnification filter (glTF `magFilter`); also used for minification,
/// since there are no mipmaps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Filter {
    Nearest,
    /// Bilinear between the four nearest texel centres.
    #[default]
    Linear,
}

/// `KHR_texture_transform`: uv' = T(offset) · R(rotation) · S(scale) · uv.
/// The rotation turns uv counter-clockwise as the image is shown (v down),
/// so that the extension's own example (offset (0, 1), rotation π/2,
/// scale ½) reads the lower-left quadrant: u' = cos·sᵤu + sin·s_v v + oᵤ,
/// v' = −sin·sᵤu + cos·s_v v + o_v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform {
    pub offset: [f32; 2],
    pub rotation: f32,
    pub scale: [f32; 2],
}

impl Default for UvTransform {
    fn default() -> Self {
        UvTransform { offset: [0.0, 0.0], rotation: 0.0, scale: [1.0, 1.0] }
    }
}

impl UvTransform {
    pub fn apply(&self, uv: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let (u, v) = (uv[0] * self.scale[0], uv[1] * self.scale[1]);
        [c * u + s * v + self.offset[0], -s * u + c * v + self.offset[1]]
    }
}

/// One use of an image by a material (a glTF `textureInfo` with its
/// texture's sampler resolved).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    /// Index in `SceneTextures::images`.
    pub image: u32,
    /// Which `TEXCOORD_n` (after `KHR_texture_transform`'s override).
    pub tex_coord: u32,
    pub wrap: [Wrap; 2],
    pub filter: Filter,
    pub transform: Option<UvTransform>,
}

/// What textures a material has (glTF 2.0 §3.9); each multiplies the
/// corresponding factor already stored on the material.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MaterialTextures {
    /// `baseColorTexture` (sRGB-decoded RGBA; alpha kept).
    pub base_color: Option<TextureRef>,
    /// `metallicRoughnessTexture`: G = roughness, B = metallic (linear).
    pub metallic_roughness: Option<TextureRef>,
    /// `emissiveTexture` (sRGB-decoded RGB).
    pub emissive: Option<TextureRef>,
    /// `normalTexture` (linear, tangent space) and its `scale`.
    pub normal: Option<(TextureRef, f32)>,
    /// `alphaMode` MASK: where alpha (baseColorFactor's × the
    /// baseColorTexture's) is below the cutoff the surface is not there.
    pub alpha_mask: Option<AlphaMask>,
}

/// glTF `alphaMode` MASK (§3.9.4): the surface exists where
/// `factor` × texel alpha ≥ `cutoff`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlphaMask {
    /// baseColorFactor's alpha.
    pub factor: f32,
    /// `alphaCutoff` (default 0.5).
    pub cutoff: f32,
}

impl MaterialTextures {
    pub fn is_empty(&self) -> bool {
        self.base_color.is_none()
            && self.metallic_roughness.is_none()
            && self.emissive.is_none()
            && self.normal.is_none()
            && self.alpha_mask.is_none()
    }
    /// Whether anything the BSDF reads is textured.
    pub fn shapes_bsdf(&self) -> bool {
        self.base_color.is_some() || self.metallic_roughness.is_some()
    }
}

/// The scene's images and, per material (same index as
/// `Scene::materials`), its textures. Empty for an untextured scene.
#[derive(Clone, Debug, Default)]
pub struct SceneTextures {
    pub images: Vec<Arc<Image>>,
    /// `materials[i]` belongs to `Scene::materials[i]`; shorter than the
    /// material list when the last materials have no textures.
    pub materials: Vec<Option<MaterialTextures>>,
}

impl SceneTextures {
    /// The textures of material `m`, if it has any.
    #[inline]
    pub fn of(&self, m: u32) -> Option<&MaterialTextures> {
        self.materials.get(m as usize).and_then(Option::as_ref)
    }
    /// Whether any material has an alpha mask (rays must then test it).
    pub fn any_mask(&self) -> bool {
        self.materials.iter().flatten().any(|t| t.alpha_mask.is_some())
    }
    /// Set the textures of material `m` (None or empty: untextured).
    pub fn set(&mut self, m: u32, t: Option<MaterialTextures>) {
        let t = t.filter(|t| !t.is_empty());
        if t.is_none() && self.materials.len() <= m as usize {
            return;
        }
        if self.materials.len() <= m as usize {
            self.materials.resize(m as usize + 1, None);
        }
        self.materials[m as usize] = t;
    }
    /// RGBA of `t` at texture coordinates `uv` (the mesh's set `t.tex_coord`).
    pub fn sample(&self, t: &TextureRef, uv: [f32; 2]) -> [f32; 4] {
        let uv = t.transform.map_or(uv, |x| x.apply(uv));
        match self.images.get(t.image as usize) {
            Some(img) => img.sample(uv, t.wrap, t.filter),
            None => [1.0; 4],
        }
    }
}

/// Integer texel index `i` brought into [0, n) by the wrap mode.
#[inline]
fn wrap_index(i: i64, n: u32, w: Wrap) -> usize {
    let n = n as i64;
    let r = match w {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            // Period 2n: 0..n-1 then n-1..0 (OpenGL MIRRORED_REPEAT).
            let k = i.rem_euclid(2 * n);
            if k < n { k } else { 2 * n - 1 - k }
        }
    };
    r as usize
}

impl Image {
    /// A constant image (tests, placeholders).
    pub fn constant(name: &str, width: u32, height: u32, rgba: [f32; 4]) -> Self {
        Image { name: name.into(), width, height, texels: vec![rgba; (width * height) as usize] }
    }

    fn texel(&self, x: i64, y: i64, wrap: [Wrap; 2]) -> [f32; 4] {
        let (x, y) = (wrap_index(x, self.width, wrap[0]), wrap_index(y, self.height, wrap[1]));
        self.texels[y * self.width as usize + x]
    }

    /// The texel value at `uv` (u right, v down, (0, 0) the image's
    /// top-left corner, (1, 1) its bottom-right): texel (x, y) covers
    /// [x, x+1)/W × [y, y+1)/H and its centre is ((x + ½)/W, (y + ½)/H).
    /// A non-finite coordinate reads texel 0 rather than a NaN.
    pub fn sample(&self, uv: [f32; 2], wrap: [Wrap; 2], filter: Filter) -> [f32; 4] {
        if self.width == 0 || self.height == 0 || self.texels.len() < (self.width * self.height) as usize {
            return [1.0; 4];
        }
        let fin = |x: f32| if x.is_finite() { x as f64 } else { 0.0 };
        let (x, y) = (fin(uv[0]) * self.width as f64, fin(uv[1]) * self.height as f64);
        match filter {
            Filter::Nearest => self.texel(x.floor() as i64, y.floor() as i64, wrap),
            Filter::Linear => {
                let (x, y) = (x - 0.5, y - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let t00 = self.texel(x0, y0, wrap);
                let t10 = self.texel(x0 + 1, y0, wrap);
                let t01 = self.texel(x0, y0 + 1, wrap);
                let t11 = self.texel(x0 + 1, y0 + 1, wrap);
                std::array::from_fn(|c| {
                    let top = t00[c] + (t10[c] - t00[c]) * fx;
                    let bottom = t01[c] + (t11[c] - t01[c]) * fx;
                    top + (bottom - top) * fy
                })
            }
        }
    }

    /// Mean of every texel (what a triangle covering the image emits on
    /// average).
    pub fn mean(&self) -> [f32; 4] {
        let n = self.texels.len().max(1) as f64;
        let mut s = [0.0f64; 4];
        for t in &self.texels {
            for c in 0..4 {
                s[c] += t[c] as f64;
            }
        }
        s.map(|x| (x / n) as f32)
    }
}

/// sRGB electro-optical transfer (IEC 61966-2-1): an 8-bit-style encoded
/// value in [0, 1] to linear.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 2×2: texel (x, y) has red = x, green = y, blue = 10·y + x.
    fn two_by_two() -> Image {
        let t = |x: f32, y: f32| [x, y, 10.0 * y + x, 1.0];
        Image { name: "t".into(), width: 2, height: 2, texels: vec![t(0.0, 0.0), t(1.0, 0.0), t(0.0, 1.0), t(1.0, 1.0)] }
    }

    #[test]
    fn nearest_reads_the_texel_under_uv_with_each_wrap_mode() {
        let img = two_by_two();
        let near = |uv: [f32; 2], w: Wrap| img.sample(uv, [w, w], Filter::Nearest)[2];
        // Inside: top-left quadrant is texel (0,0), bottom-right (1,1).
        assert_eq!(near([0.25, 0.25], Wrap::Repeat), 0.0);
        assert_eq!(near([0.75, 0.25], Wrap::Repeat), 1.0);
        assert_eq!(near([0.25, 0.75], Wrap::Repeat), 10.0);
        // u = 1.25: repeat → 0.25 (x 0); clamp → x 1; mirror → 0.75 (x 1).
        assert_eq!(near([1.25, 0.25], Wrap::Repeat), 0.0);
        assert_eq!(near([1.25, 0.25], Wrap::ClampToEdge), 1.0);
        assert_eq!(near([1.25, 0.25], Wrap::MirroredRepeat), 1.0);
        // u = −0.25: repeat → 0.75 (x 1); clamp → x 0; mirror → 0.25 (x 0).
        assert_eq!(near([-0.25, 0.25], Wrap::Repeat), 1.0);
        assert_eq!(near([-0.25, 0.25], Wrap::ClampToEdge), 0.0);
        assert_eq!(near([-0.25, 0.25], Wrap::MirroredRepeat), 0.0);
        // u = 2.25: mirror period is 2 → 0.25 (x 0).
        assert_eq!(near([2.25, 0.25], Wrap::MirroredRepeat), 0.0);
        // Wrap modes apply per axis.
        assert_eq!(img.sample([1.25, 1.25], [Wrap::Repeat, Wrap::ClampToEdge], Filter::Nearest)[2], 10.0);
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres() {
        let img = two_by_two();
        let lin = |uv: [f32; 2], w: Wrap| img.sample(uv, [w, w], Filter::Linear)[2];
        // At a texel centre: exactly that texel.
        assert_eq!(lin([0.25, 0.25], Wrap::ClampToEdge), 0.0);
        assert_eq!(lin([0.75, 0.75], Wrap::ClampToEdge), 11.0);
        // Halfway between the four centres: their mean (0+1+10+11)/4.
        assert!((lin([0.5, 0.5], Wrap::ClampToEdge) - 5.5).abs() < 1e-6);
        // u = 0.375 lies a quarter of the way from x 0's centre to x 1's.
        assert!((lin([0.375, 0.25], Wrap::ClampToEdge) - 0.25).abs() < 1e-6);
        // Past the last centre: clamp holds the edge texel, repeat blends
        // with the opposite edge: at u = 1.0, y centre 0: (1 + 0)/2.
        assert!((lin([1.0, 0.25], Wrap::ClampToEdge) - 1.0).abs() < 1e-6);
        assert!((lin([1.0, 0.25], Wrap::Repeat) - 0.5).abs() < 1e-6);
        // Mirrored: u = 1.0 is the mirror line: both neighbours are x 1.
        assert!((lin([1.0, 0.25], Wrap::MirroredRepeat) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn texture_transform_matches_the_extensions_example() {
        // KHR_texture_transform's README: offset (0, 1), rotation π/2,
        // scale ½ "utilizes only the lower left quadrant of the source
        // image, rotated clockwise 90°": the uv square's corners land on
        // that quadrant's corners (u in [0, ½], v in [½, 1]).
        let t = UvTransform { offset: [0.0, 1.0], rotation: std::f32::consts::FRAC_PI_2, scale: [0.5, 0.5] };
        let close = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6;
        assert!(close(t.apply([0.0, 0.0]), [0.0, 1.0]));
        assert!(close(t.apply([1.0, 0.0]), [0.0, 0.5]));
        assert!(close(t.apply([1.0, 1.0]), [0.5, 0.5]));
        assert!(close(t.apply([0.0, 1.0]), [0.5, 1.0]));
        // The "bottom-left origin" example: offset (0, 1), scale (1, −1).
        let flip = UvTransform { offset: [0.0, 1.0], rotation: 0.0, scale: [1.0, -1.0] };
        assert!(close(flip.apply([0.3, 0.2]), [0.3, 0.8]));
    }

    #[test]
    fn srgb_decoding_hits_the_standards_anchor_points() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        // Linear segment below 0.04045: c / 12.92.
        assert!((srgb_to_linear(0.04) - 0.04 / 12.92).abs() < 1e-7);
        // 188/255 encodes 0.50289 linear (((0.73725 + 0.055)/1.055)^2.4, by hand).
        assert!((srgb_to_linear(188.0 / 255.0) - 0.50289).abs() < 2e-5);
        // Continuity at the break point 0.04045 (both branches ≈ 0.0031308).
        assert!((srgb_to_linear(0.04045) - 0.0031308).abs() < 1e-6);
    }
}
