//! `scenegen [--out DIR]`: write the bundled demo scenes and the paper's
//! scene set (`paper`) to
//! `DIR/<name>/<name>.gltf` (+ `.bin`).

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "scenegen", about = "Write sweep's bundled demo scenes as glTF 2.0")]
struct Args {
    /// Output folder; each scene goes to OUT/<name>/<name>.gltf.
    #[arg(long, default_value = "scenes")]
    out: PathBuf,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    for (name, scene) in sweep_scenegen::demos::all().into_iter().chain(sweep_scenegen::paper::all()) {
        let dir = args.out.join(name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(format!("{name}.gltf"));
        sweep_scenegen::write_gltf(&scene, &path).with_context(|| format!("writing {}", path.display()))?;
        println!("{}: {} triangles, {} instances, animation {} s", path.display(), scene.triangle_count(), scene.instances.len(), scene.animation_end);
    }
    Ok(())
}
