//! Typed, bounds-checked reads of accessors (dense and sparse) from the
//! loaded buffers.

use ::gltf::json;
use ::gltf::json::validation::Checked;

use super::Loader;
use crate::error::SceneError;

/// Upper bound on the number of components one accessor may produce without
/// backing data (a sparse accessor without `bufferView`), so a hostile
/// `count` cannot exhaust memory.
const MAX_UNBACKED_COMPONENTS: usize = 1 << 28;

impl Loader<'_> {
    fn accessor_error(&self, index: usize, usage: &str, problem: String) -> SceneError {
        SceneError::Accessor { path: self.path.to_path_buf(), index, usage: usage.to_string(), problem }
    }

    /// The bytes of buffer view `v`, checked against its buffer.
    pub(super) fn view_bytes(&self, v: usize, acc: usize, usage: &str) -> Result<(&[u8], Option<usize>), SceneError> {
        let view = self
            .root
            .buffer_views
            .get(v)
            .ok_or_else(|| self.accessor_error(acc, usage, format!("buffer view {v} does not exist")))?;
        let b = view.buffer.value();
        let buf = self
            .buffers
            .get(b)
            .ok_or_else(|| self.accessor_error(acc, usage, format!("buffer {b} of buffer view {v} does not exist")))?;
        let offset = view.byte_offset.map_or(0, |o| o.0);
        let length = view.byte_length.0;
        let range = offset
            .checked_add(length)
            .and_then(|end| Some(usize::try_from(offset).ok()?..usize::try_from(end).ok()?))
            .and_then(|r| buf.get(r));
        let bytes = range.ok_or_else(|| {
            self.accessor_error(
                acc,
                usage,
                format!(
                    "buffer view {v} (bytes {offset}..{}) extends past the end of buffer {b} ({} bytes)",
                    offset.saturating_add(length),
                    buf.len()
                ),
            )
        })?;
        Ok((bytes, view.byte_stride.map(|s| s.0).filter(|&s| s > 0)))
    }

    /// Read accessor `index` as `count × components(want)` numbers, each
    /// converted by `conv` after glTF normalisation (when `normalize`).
    fn read_accessor<T: Copy + Default>(
        &self,
        index: usize,
        usage: &str,
        want: json::accessor::Type,
        normalize: bool,
        conv: impl Fn(f64) -> T,
    ) -> Result<Vec<T>, SceneError> {
        use json::accessor::{ComponentType, Type};
        let err = |problem: String| self.accessor_error(index, usage, problem);
        let acc = self.root.accessors.get(index).ok_or_else(|| err("does not exist".into()))?;
        let ty = match acc.type_ {
            Checked::Valid(t) => t,
            Checked::Invalid => return Err(err("has an unknown type".into())),
        };
        let type_name = |t: Type| match t {
            Type::Scalar => "SCALAR",
            Type::Vec2 => "VEC2",
            Type::Vec3 => "VEC3",
            Type::Vec4 => "VEC4",
            Type::Mat2 => "MAT2",
            Type::Mat3 => "MAT3",
            Type::Mat4 => "MAT4",
        };
        if ty != want {
            return Err(err(format!("has type {}, expected {}", type_name(ty), type_name(want))));
        }
        let ncomp = match want {
            Type::Scalar => 1,
            Type::Vec2 => 2,
            Type::Vec3 => 3,
            Type::Vec4 => 4,
            _ => return Err(err("matrix accessors are not read".into())),
        };
        let ct = match acc.component_type {
            Checked::Valid(c) => c.0,
            Checked::Invalid => return Err(err("has an unknown componentType".into())),
        };
        let csize = match ct {
            ComponentType::I8 | ComponentType::U8 => 1,
            ComponentType::I16 | ComponentType::U16 => 2,
            ComponentType::U32 | ComponentType::F32 => 4,
        };
        let normalized = normalize && acc.normalized;
        let read = |b: &[u8], at: usize| -> Option<T> {
            let raw = match ct {
                ComponentType::I8 => f64::from(i8::from_le_bytes(b.get(at..at + 1)?.try_into().ok()?)),
                ComponentType::U8 => f64::from(u8::from_le_bytes(b.get(at..at + 1)?.try_into().ok()?)),
                ComponentType::I16 => f64::from(i16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?)),
                ComponentType::U16 => f64::from(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?)),
                ComponentType::U32 => f64::from(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?)),
                ComponentType::F32 => f64::from(f32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?)),
            };
            let v = if normalized {
                match ct {
                    ComponentType::I8 => (raw / 127.0).max(-1.0),
                    ComponentType::U8 => raw / 255.0,
                    ComponentType::I16 => (raw / 32767.0).max(-1.0),
                    ComponentType::U16 => raw / 65535.0,
                    ComponentType::U32 => raw / 4_294_967_295.0,
                    ComponentType::F32 => raw,
                }
            } else {
                raw
            };
            Some(conv(v))
        };
        let short = || err("data runs past the end of its buffer view".into());

        let count = usize::try_from(acc.count.0).map_err(|_| err(format!("count {} is too large", acc.count.0)))?;
        let elem = csize * ncomp;
        let total = count.checked_mul(ncomp).ok_or_else(|| err(format!("count {count} is too large")))?;

        let mut out: Vec<T>;
        if let Some(v) = acc.buffer_view {
            let (bytes, stride) = self.view_bytes(v.value(), index, usage)?;
            let stride = stride.unwrap_or(elem);
            if stride < elem {
                return Err(err(format!("byteStride {stride} is smaller than one element ({elem} bytes)")));
            }
            let offset = usize::try_from(acc.byte_offset.map_or(0, |o| o.0)).map_err(|_| short())?;
            if count > 0 {
                let end = stride
                    .checked_mul(count - 1)
                    .and_then(|x| x.checked_add(offset))
                    .and_then(|x| x.checked_add(elem))
                    .ok_or_else(short)?;
                if end > bytes.len() {
                    return Err(err(format!(
                        "{count} elements from byte {offset} need {end} bytes, but its buffer view has {}",
                        bytes.len()
                    )));
                }
            }
            out = Vec::with_capacity(total);
            for i in 0..count {
                let at = offset + i * stride;
                for k in 0..ncomp {
                    out.push(read(bytes, at + k * csize).ok_or_else(short)?);
                }
            }
        } else {
            if total > MAX_UNBACKED_COMPONENTS {
                return Err(err(format!("count {count} is too large for an accessor without a buffer view")));
            }
            out = vec![conv(0.0); total];
        }

        if let Some(sparse) = &acc.sparse {
            let n = usize::try_from(sparse.count.0).map_err(|_| err("sparse count is too large".into()))?;
            let isize_ = match sparse.indices.component_type {
                Checked::Valid(c) => match c.0 {
                    ComponentType::U8 => 1,
                    ComponentType::U16 => 2,
                    ComponentType::U32 => 4,
                    _ => return Err(err("sparse indices must be unsigned integers".into())),
                },
                Checked::Invalid => return Err(err("sparse indices have an unknown componentType".into())),
            };
            let (ibytes, _) = self.view_bytes(sparse.indices.buffer_view.value(), index, usage)?;
            let (vbytes, _) = self.view_bytes(sparse.values.buffer_view.value(), index, usage)?;
            let ioff = usize::try_from(sparse.indices.byte_offset.0).map_err(|_| short())?;
            let voff = usize::try_from(sparse.values.byte_offset.0).map_err(|_| short())?;
            let iend = n.checked_mul(isize_).and_then(|x| x.checked_add(ioff));
            let vend = n.checked_mul(elem).and_then(|x| x.checked_add(voff));
            if iend.is_none_or(|e| e > ibytes.len()) || vend.is_none_or(|e| e > vbytes.len()) {
                return Err(err("sparse data runs past the end of its buffer views".into()));
            }
            for s in 0..n {
                let at = ioff + s * isize_;
                let target = match isize_ {
                    1 => ibytes.get(at).map(|&b| usize::from(b)),
                    2 => ibytes.get(at..at + 2).and_then(|b| b.try_into().ok()).map(|b| usize::from(u16::from_le_bytes(b))),
                    _ => ibytes
                        .get(at..at + 4)
                        .and_then(|b| b.try_into().ok())
                        .and_then(|b| usize::try_from(u32::from_le_bytes(b)).ok()),
                }
                .ok_or_else(short)?;
                if target >= count {
                    return Err(err(format!("sparse index {target} is out of range (count {count})")));
                }
                for k in 0..ncomp {
                    out[target * ncomp + k] = read(vbytes, voff + s * elem + k * csize).ok_or_else(short)?;
                }
            }
        }
        Ok(out)
    }

    pub(super) fn read_f32(&self, index: usize, usage: &str, want: json::accessor::Type) -> Result<Vec<f32>, SceneError> {
        self.read_accessor(index, usage, want, true, |v| v as f32)
    }

    pub(super) fn read_indices(&self, index: usize, usage: &str) -> Result<Vec<u32>, SceneError> {
        use json::accessor::ComponentType;
        if let Some(acc) = self.root.accessors.get(index)
            && let Checked::Valid(c) = acc.component_type
            && !matches!(c.0, ComponentType::U8 | ComponentType::U16 | ComponentType::U32)
        {
            return Err(self.accessor_error(index, usage, "indices must be unsigned integers".into()));
        }
        self.read_accessor(index, usage, json::accessor::Type::Scalar, false, |v| v as u32)
    }
}
