//! Build script of `sitl`: embeds the code version of every flight result, a SHA-256 of the
//! sources that shape one (`shared`, `firmware`, `sitl`, their manifests and data, the lock
//! file), as `AQWUA_SOURCE_HASH`. It reads only files, so it works in a fresh clone, in CI
//! and in a source tarball without `.git`; any edit of those sources changes it.

use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The inputs, relative to the workspace root: files, or folders read recursively.
const INPUTS: [&str; 12] = [
    "Cargo.lock",
    "rust-toolchain.toml",
    "shared/Cargo.toml",
    "shared/build.rs",
    "shared/src",
    "shared/mavlink",
    "firmware/Cargo.toml",
    "firmware/src",
    "firmware/data",
    "sitl/Cargo.toml",
    "sitl/build.rs",
    "sitl/src",
];

/// Every file under `path` (itself if it is a file).
fn files_under(path: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    if path.is_dir() {
        for entry in std::fs::read_dir(path)? {
            files_under(&entry?.path(), out)?;
        }
    } else if path.is_file() {
        out.push(path.to_path_buf());
    }
    Ok(())
}

fn main() -> std::io::Result<()> {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let root = manifest.parent().unwrap_or(&manifest).to_path_buf();
    let mut files = Vec::new();
    for input in INPUTS {
        let path = root.join(input);
        println!("cargo::rerun-if-changed={}", path.display());
        files_under(&path, &mut files)?;
    }
    let mut named: Vec<(String, PathBuf)> = files
        .into_iter()
        .map(|f| {
            let name = f
                .strip_prefix(&root)
                .unwrap_or(&f)
                .to_string_lossy()
                .replace('\\', "/");
            (name, f)
        })
        .collect();
    named.sort();
    let mut hash = Sha256::new();
    for (name, path) in &named {
        let bytes = std::fs::read(path)?;
        hash.update(name.as_bytes());
        hash.update([0]);
        hash.update((bytes.len() as u64).to_le_bytes());
        hash.update(&bytes);
    }
    let digest = hash.finalize();
    let hex: String = digest.iter().take(8).map(|b| format!("{b:02x}")).collect();
    println!("cargo::rustc-env=AQWUA_SOURCE_HASH={hex}");
    Ok(())
}
