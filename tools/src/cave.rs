//! `tools cave`: generate one cave (paper Appendix), describe it, export PLY and slices.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use clap::Args;
use sitl::cave::{Cave, CaveError, CaveParams};
use sitl::output::OutputError;

/// Why `tools cave` failed.
#[derive(Debug, thiserror::Error)]
pub enum CaveRunError {
    /// A file or directory could not be created, written or read.
    #[error(transparent)]
    File(#[from] tools::error::FileError),
    /// The cave of a seed could not be generated.
    #[error("generating cave {seed}")]
    Generate {
        /// The seed.
        seed: u64,
        /// Why.
        source: CaveError,
    },
    /// The cave's summary could not be computed.
    #[error("describing the cave")]
    Describe(#[source] CaveError),
    /// The slices could not be drawn.
    #[error(transparent)]
    Slices(#[from] OutputError),
    /// The JSON line could not be serialised.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

/// Arguments of `tools cave`.
#[derive(Debug, Args)]
pub struct CaveArgs {
    /// Cave seed: the same seed always gives the same cave.
    #[arg(long)]
    seed: u64,
    /// Write the rock surface as an ASCII PLY mesh to this file.
    #[arg(long, value_name = "FILE.ply")]
    out: Option<PathBuf>,
    /// Write horizontal and vertical slices as a PNG to this file.
    #[arg(long, value_name = "FILE.png")]
    slices: Option<PathBuf>,
    /// Print the cave summary as one JSON line (the last line on stdout).
    #[arg(long)]
    json: bool,
}

/// Runs `tools cave`. Naming one file for both outputs is bad input (exit 2).
pub fn run(args: &CaveArgs) -> Result<(), CaveRunError> {
    if args.out.is_some() && args.out == args.slices {
        sitl::cli::exit_bad_input("--out and --slices name the same file");
    }
    let cave = Cave::generate(args.seed, &CaveParams::default()).map_err(|source| {
        CaveRunError::Generate {
            seed: args.seed,
            source,
        }
    })?;
    let summary = cave.summary().map_err(CaveRunError::Describe)?;
    if let Some(path) = &args.out {
        let file = File::create(path).map_err(|source| tools::error::FileError::Create {
            path: path.clone(),
            source,
        })?;
        let mut writer = BufWriter::new(file);
        cave.to_ply(&mut writer)
            .and_then(|()| writer.flush())
            .map_err(|source| tools::error::FileError::Write {
                path: path.clone(),
                source,
            })?;
        println!("mesh: {}", path.display());
    }
    if let Some(path) = &args.slices {
        cave.write_slices_png(path)?;
        println!("slices: {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let [nx, ny, nh] = summary.dims;
        let yes = |b: bool| if b { "connected" } else { "not connected" };
        println!(
            "cave {}: {nx} x {ny} x {nh} voxels of 1 m, water below h = {}, hash {}",
            summary.seed, summary.water_level, summary.content_hash
        );
        println!(
            "free voxels: {} air, {} water; prior map differs in {} voxels (wall i = {}, gallery k = {})",
            summary.free_air,
            summary.free_water,
            summary.prior_differences,
            summary.phantom_wall_i,
            summary.phantom_gallery_k
        );
        for (name, single, p) in [
            ("air", "air-only", &summary.air),
            ("water", "water-only", &summary.water),
        ] {
            println!(
                "{name} problem {:?} -> {:?}: {single} {}, hybrid {}",
                p.start,
                p.goal,
                yes(p.single_medium),
                yes(p.hybrid)
            );
        }
    }
    Ok(())
}
