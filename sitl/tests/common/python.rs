//! The Python side of the ground-station tests: the venv under `target/pyenv` with the
//! pinned clients (pymavlink, MAVSDK, MAVProxy from PyPI), made once and shared by every test
//! binary (a file lock keeps two binaries from installing at once), and the readers of a
//! child process's output.

use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::sync::mpsc::{Receiver, channel};

/// The clients, pinned: what `import` each is checked with, and its pip requirement.
pub const PACKAGES: [(&str, &str); 3] = [
    ("pymavlink", "pymavlink==2.4.50"),
    ("mavsdk", "mavsdk==4.1.0"),
    ("MAVProxy", "MAVProxy==1.8.75"),
];

/// The workspace's root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The venv's python with [`PACKAGES`] installed, made once per test binary.
pub fn python() -> PathBuf {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(make_venv).clone()
}

fn make_venv() -> PathBuf {
    let env = workspace().join("target/pyenv");
    let python = env.join("bin/python");
    std::fs::create_dir_all(workspace().join("target")).unwrap();
    // Held until the venv is complete: another test binary waits here.
    let lock = std::fs::File::create(workspace().join("target/pyenv.lock")).unwrap();
    lock.lock().unwrap();
    if !python.exists() {
        let made = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&env)
            .status()
            .unwrap_or_else(|e| panic!("python3 is required for the ground-station tests: {e}"));
        assert!(made.success(), "python3 -m venv {} failed", env.display());
    }
    let missing: Vec<&str> = PACKAGES
        .iter()
        .filter(|(module, _)| {
            !Command::new(&python)
                .args(["-c", &format!("import {module}")])
                .status()
                .unwrap()
                .success()
        })
        .map(|(_, requirement)| *requirement)
        .collect();
    if !missing.is_empty() {
        // All pins in one resolution, so that MAVProxy keeps the pinned pymavlink.
        let all: Vec<&str> = PACKAGES.iter().map(|(_, r)| *r).collect();
        let pip = Command::new(env.join("bin/pip"))
            .args(["install", "-q"])
            .args(&all)
            .status()
            .unwrap();
        assert!(pip.success(), "pip install {} failed", all.join(" "));
    }
    python
}

/// The lines `source` prints, as they come; the channel closes at its end.
pub fn lines_of(source: impl Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(source)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// All that `source` prints, read to its end in a thread (a full pipe never blocks the writer).
pub fn text_of(mut source: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut text = String::new();
        source.read_to_string(&mut text).ok();
        text
    })
}
