//! L1: frame buffers and the files a render leaves behind.
//!
//! Buffers accumulate in f64 so that millions of small deposits (PMC-ER
//! deposits R·e_d per step) sum without losing low bits, and merging is
//! associative enough that a fixed merge order gives fixed bytes.

pub mod buffer;
pub mod io;

pub use buffer::FrameBuffer;
pub use io::{FilmError, read_exr, write_exr, write_json, write_png};
