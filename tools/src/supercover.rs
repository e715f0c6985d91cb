//! `tools supercover`: the voxels a segment between two voxel centres touches under the
//! paper's collision rule (Section III-A), sorted; with `--json` the last stdout line is a
//! JSON list of `[i, j, k]`.

use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::Voxel;

/// Arguments of `tools supercover`.
#[derive(Debug, clap::Args)]
pub struct SupercoverArgs {
    /// Start voxel as I,J,K (integers).
    #[arg(long, value_name = "I,J,K", allow_hyphen_values = true)]
    pub from: String,
    /// End voxel as I,J,K (integers).
    #[arg(long, value_name = "I,J,K", allow_hyphen_values = true)]
    pub to: String,
    /// Print the voxels as a JSON list on the last line.
    #[arg(long)]
    pub json: bool,
}

/// Largest |coordinate| accepted, so every walk stays small and exact.
const MAX_COORDINATE: i64 = 1 << 20;

/// Parses `I,J,K` into a voxel.
pub fn parse_voxel(text: &str) -> Result<Voxel, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected I,J,K with three integers, got '{text}'"));
    }
    let mut c = [0i32; 3];
    for (slot, p) in c.iter_mut().zip(&parts) {
        let v: i64 = p
            .parse()
            .map_err(|_| format!("'{p}' in '{text}' is not an integer"))?;
        if v.abs() > MAX_COORDINATE {
            return Err(format!("'{p}' in '{text}' is beyond +-{MAX_COORDINATE}"));
        }
        *slot = v as i32;
    }
    Ok(Voxel::from_array(c))
}

/// The sorted supercover of the segment between the centres of `from` and `to`.
pub fn sorted_supercover(from: Voxel, to: Voxel) -> Vec<[i32; 3]> {
    let mut voxels: Vec<[i32; 3]> = Supercover::new(from, to)
        .map(|c| c.voxel.to_array())
        .collect();
    voxels.sort_unstable();
    voxels
}

/// Runs the command.
pub fn run(args: &SupercoverArgs) {
    let from = parse_voxel(&args.from)
        .unwrap_or_else(|e| sitl::cli::exit_bad_input(&format!("--from: {e}")));
    let to =
        parse_voxel(&args.to).unwrap_or_else(|e| sitl::cli::exit_bad_input(&format!("--to: {e}")));
    let voxels = sorted_supercover(from, to);
    println!(
        "{} voxels touched by ({},{},{}) -> ({},{},{})",
        voxels.len(),
        from.i,
        from.j,
        from.k,
        to.i,
        to.j,
        to.k
    );
    for v in &voxels {
        println!("{},{},{}", v[0], v[1], v[2]);
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&voxels).unwrap_or_else(|_| "[]".to_owned())
        );
    }
}
