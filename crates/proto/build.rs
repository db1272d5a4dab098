//! Compile proto/sweep/v1/*.proto without a system protoc: protox parses
//! the files in pure Rust and tonic-prost-build generates the code.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Read at run time, not baked in when the script compiles: a target
    // directory copied from another checkout must read this checkout's files.
    let root = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR")?).join("../../proto");
    let files = ["sweep/v1/sweep.proto"];
    for f in &files {
        println!("cargo:rerun-if-changed={}", root.join(f).display());
    }
    let fds = protox::compile(files, [&root])?;
    tonic_prost_build::configure().build_server(true).build_client(true).compile_fds(fds)?;
    Ok(())
}
