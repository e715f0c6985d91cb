//! The campaign on a cluster (`deploy/slurm/`, README "The campaign on a cluster"): a one-node
//! Slurm (munged, slurmctld, slurmd from Debian's packages) started by this test under its own
//! directory, a few caves flown as a job array and merged by the dependent job, and the merged
//! database compared row by row with a one-process run of the same seeds.
//!
//! The daemons run as root (slurmd starts jobs as their user), so the test runs only when
//! uid 0 and `CI=true` or `AQWUA_SLURM_AS_ROOT=1` (`./test.sh` sets it when root); anywhere
//! else, and when Slurm is not installed, it fails loudly saying why and how to fix it.
//! Everything (munge key and socket, slurm.conf, state, spool, logs, databases) lives in
//! `target/tmp/slurm-test/<pid>`. The cluster listens on the fixed ports [`CTLD_PORT`] and
//! [`SLURMD_PORT`]; the test fails at once, naming the port, if one is taken.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use rusqlite::types::Value;

/// slurmctld's port (Slurm's default 6817 plus 30000, away from a real cluster's).
const CTLD_PORT: u16 = 36817;
/// slurmd's port (Slurm's default 6818 plus 30000).
const SLURMD_PORT: u16 = 36818;
/// The name of the test's one node.
const NODE: &str = "aqwua";
/// The campaign the test flies: caves, first seed, shards.
const CAVES: u64 = 3;
const FIRST_SEED: u64 = 5;
const SHARDS: u64 = 2;
/// Columns that legitimately differ between two runs of the same seeds: the row id, timing,
/// and the shard that flew the row (checked on its own).
const NOT_COMPARED: [&str; 5] = [
    "id",
    "real_time_factor",
    "wall_time_s",
    "finished_at_ms",
    "shard",
];
/// How long munged may take to say it is ready before the test gives up (a bound, not a sleep).
const READY_BOUND: Duration = Duration::from_secs(60);
/// How long a `submit.sh --wait` may take before the test gives up (about 40 s here).
const SUBMIT_BOUND: Duration = Duration::from_secs(600);
const INSTALL: &str = "apt-get install -y slurmctld slurmd slurm-client munge \
    (./test.sh installs them when run as root or in CI)";

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn output(command: &mut Command) -> Output {
    command
        .output()
        .unwrap_or_else(|e| panic!("cannot run {command:?}: {e}"))
}

fn installed(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Fails loudly unless Slurm and munge are installed and the test may start them as root.
fn require_slurm() {
    let missing: Vec<&str> = [
        "munged",
        "munge",
        "slurmctld",
        "slurmd",
        "sbatch",
        "sinfo",
        "scontrol",
        "squeue",
        "scancel",
    ]
    .into_iter()
    .filter(|p| !installed(p))
    .collect();
    assert!(
        missing.is_empty(),
        "SLURM TEST CANNOT RUN: {} not found; install them: {INSTALL}",
        missing.join(", ")
    );
    let uid = String::from_utf8_lossy(&output(Command::new("id").arg("-u")).stdout)
        .trim()
        .to_string();
    assert_eq!(
        uid, "0",
        "SLURM TEST CANNOT RUN: it starts slurmd, which runs jobs as their user, and needs \
         root (uid 0); run it as root, as CI does"
    );
    let allowed = std::env::var("CI").is_ok_and(|v| v == "true")
        || std::env::var("AQWUA_SLURM_AS_ROOT").is_ok_and(|v| v == "1");
    assert!(
        allowed,
        "SLURM TEST NOT ALLOWED: it would start munged, slurmctld and slurmd as root (private \
         config, ports {CTLD_PORT}/{SLURMD_PORT}, stopped at the end); allow it with \
         AQWUA_SLURM_AS_ROOT=1 (./test.sh sets it when root; CI=true allows it too)"
    );
}

fn require_free(port: u16) {
    if let Err(e) = std::net::TcpListener::bind(("0.0.0.0", port)) {
        panic!(
            "SLURM TEST CANNOT RUN: TCP port {port} is taken ({e}); is another Slurm (or this \
             test) running? The test's ports are fixed in tools/tests/slurm.rs"
        );
    }
}

/// A command with the test cluster's configuration and none of an enclosing job's variables.
fn slurm_command(program: impl AsRef<std::ffi::OsStr>, conf: &Path) -> Command {
    let mut command = Command::new(program);
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy().to_string();
        if key.starts_with("SLURM_") || key.starts_with("SBATCH_") {
            command.env_remove(key);
        }
    }
    command.env("SLURM_CONF", conf);
    command
}

/// The one-node cluster; stopping it (jobs cancelled, daemons killed) on drop, also when the
/// test fails.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        require_free(CTLD_PORT);
        require_free(SLURMD_PORT);
        for sub in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let mut cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
            daemons: Vec::new(),
        };
        let socket = cluster.start_munge();
        std::fs::write(&cluster.conf, slurm_conf(dir, &socket)).unwrap();
        let conf = cluster.conf.display().to_string();
        // No readiness wait: `sbatch` retries the controller for Slurm's `MessageTimeout`
        // (10 s) while slurmctld comes up, and the jobs queue until slurmd has registered the
        // node (`ReturnToService=2`); `submit`'s bound catches a cluster that never runs them.
        cluster.spawn("slurmctld", &["-D", "-f", &conf]);
        cluster.spawn("slurmd", &["-D", "-N", NODE, "-f", &conf]);
        cluster
    }

    /// munged with the test's own key, socket, seed and pid files; its socket once it answers.
    fn start_munge(&mut self) -> PathBuf {
        let munge = self.dir.join("munge");
        let key = munge.join("munge.key");
        let mut bytes = vec![0u8; 128];
        use std::io::Read;
        std::fs::File::open("/dev/urandom")
            .unwrap()
            .read_exact(&mut bytes)
            .unwrap();
        std::fs::write(&key, &bytes).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        // A Unix socket's path holds at most 107 bytes: a deep checkout puts it in /tmp.
        let mut socket = munge.join("socket");
        if socket.as_os_str().len() > 100 {
            let short = std::env::temp_dir().join(format!("aqwua-munge-{}", std::process::id()));
            std::fs::create_dir_all(&short).unwrap();
            socket = short.join("socket");
        }
        let arg = |flag: &str, path: &Path| format!("--{flag}={}", path.display());
        let args = [
            "--foreground".to_string(),
            "--force".to_string(),
            arg("socket", &socket),
            arg("key-file", &key),
            arg("pid-file", &munge.join("munged.pid")),
            arg("seed-file", &munge.join("munged.seed")),
            "--log-file=/dev/stderr".to_string(),
        ];
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        self.wait_for_line("munged", &args, "work threads");
        socket
    }

    /// Starts `program` with its stderr read line by line into `log/<program>.err`, and returns
    /// once a line contains `ready` (munged's "Created 2 work threads" comes after its socket
    /// listens); fails with the logs if the program exits first or [`READY_BOUND`] passes.
    fn wait_for_line(&mut self, program: &'static str, args: &[&str], ready: &str) {
        let mut log = std::fs::File::create(self.dir.join(format!("log/{program}.err"))).unwrap();
        let mut child = slurm_command(program, &self.conf)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {program}: {e}"));
        let stderr = child.stderr.take().unwrap();
        self.daemons.push((program, child));
        let (seen, wait) = std::sync::mpsc::channel();
        let ready = ready.to_string();
        std::thread::spawn(move || {
            use std::io::{BufRead, Write};
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                let _ = writeln!(log, "{line}");
                if line.contains(&ready) {
                    let _ = seen.send(());
                }
            }
        });
        match wait.recv_timeout(READY_BOUND) {
            Ok(()) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                panic!("{program} exited before it was ready:\n{}", self.logs())
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                panic!("waited {READY_BOUND:?} for {program}:\n{}", self.logs())
            }
        }
    }

    fn spawn(&mut self, program: &'static str, args: &[&str]) {
        let log = |suffix: &str| {
            std::fs::File::create(self.dir.join(format!("log/{program}.{suffix}"))).unwrap()
        };
        let child = slurm_command(program, &self.conf)
            .args(args)
            .stdin(Stdio::null())
            .stdout(log("out"))
            .stderr(log("err"))
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {program}: {e}"));
        self.daemons.push((program, child));
    }

    fn slurm(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        slurm_command(program, &self.conf)
    }

    fn logs(&self) -> String {
        let mut text = String::new();
        for entry in std::fs::read_dir(self.dir.join("log")).unwrap().flatten() {
            let content = std::fs::read_to_string(entry.path()).unwrap_or_default();
            let tail: Vec<&str> = content.lines().rev().take(20).collect();
            text += &format!("--- {}\n", entry.path().display());
            for line in tail.into_iter().rev() {
                text += &format!("{line}\n");
            }
        }
        text
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if self.daemons.len() == 3 {
            let jobs = self.slurm("squeue").args(["-h", "-o", "%A"]).output();
            for job in jobs.iter().flat_map(|o| {
                let text = String::from_utf8_lossy(&o.stdout).to_string();
                text.split_whitespace()
                    .map(str::to_string)
                    .collect::<Vec<_>>()
            }) {
                let _ = self.slurm("scancel").arg(job).status();
            }
        }
        for (_, child) in self.daemons.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A one-node slurm.conf for Slurm 22.05: everything under `dir`, root as Slurm's user, no
/// cgroups (linuxproc process tracking, no task plugin), no accounting.
fn slurm_conf(dir: &Path, munge_socket: &Path) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    let host = host.trim().split('.').next().unwrap().to_string();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let d = dir.display();
    format!(
        "ClusterName=aqwua-test\n\
         SlurmctldHost={host}(127.0.0.1)\n\
         SlurmctldPort={CTLD_PORT}\n\
         SlurmdPort={SLURMD_PORT}\n\
         SlurmUser=root\n\
         SlurmdUser=root\n\
         AuthType=auth/munge\n\
         CredType=cred/munge\n\
         AuthInfo=socket={}\n\
         StateSaveLocation={d}/state\n\
         SlurmdSpoolDir={d}/spool\n\
         SlurmctldPidFile={d}/slurmctld.pid\n\
         SlurmdPidFile={d}/slurmd.pid\n\
         SlurmctldLogFile={d}/log/slurmctld.log\n\
         SlurmdLogFile={d}/log/slurmd.log\n\
         MailProg=/bin/true\n\
         ProctrackType=proctrack/linuxproc\n\
         TaskPlugin=task/none\n\
         SelectType=select/cons_tres\n\
         SelectTypeParameters=CR_CPU\n\
         JobAcctGatherType=jobacct_gather/none\n\
         AccountingStorageType=accounting_storage/none\n\
         MpiDefault=none\n\
         ReturnToService=2\n\
         NodeName={NODE} NodeAddr=127.0.0.1 NodeHostname={host} CPUs={cpus} RealMemory=100 \
         State=UNKNOWN\n\
         PartitionName=campaign Nodes={NODE} Default=YES MaxTime=INFINITE State=UP\n",
        munge_socket.display()
    )
}

fn submit(cluster: &Cluster, out: &Path, extra: &[&str]) -> Output {
    let mut command = cluster.slurm(repo_root().join("deploy/slurm/submit.sh"));
    command
        .arg("--tools")
        .arg(env!("CARGO_BIN_EXE_tools"))
        .arg("--out")
        .arg(out)
        .args(["--caves", &CAVES.to_string()])
        .args(["--first-seed", &FIRST_SEED.to_string()])
        .args(["--shards", &SHARDS.to_string(), "--wait"]);
    if !extra.is_empty() {
        command.arg("--").args(extra);
    }
    let log = |name: &str| out.with_extension(name);
    let file = |name: &str| std::fs::File::create(log(name)).unwrap();
    let mut child = command
        .stdout(file("stdout"))
        .stderr(file("stderr"))
        .spawn()
        .expect("deploy/slurm/submit.sh");
    // A job that never runs (a node gone down) would keep `sbatch --wait` waiting: bounded.
    // The wait is on the child's exit itself (a thread blocks in `wait`), not a poll.
    let pid = child.id();
    let (exited, exit) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = exited.send(child.wait());
    });
    let status = match exit.recv_timeout(SUBMIT_BOUND) {
        Ok(status) => status.expect("waiting for submit.sh"),
        Err(_) => {
            let _ = Command::new("kill").arg(pid.to_string()).status();
            panic!(
                "submit.sh still waiting after {SUBMIT_BOUND:?}:\n{}",
                cluster.logs()
            );
        }
    };
    let read = |name: &str| std::fs::read(log(name)).unwrap();
    Output {
        status,
        stdout: read("stdout"),
        stderr: read("stderr"),
    }
}

/// The compared columns of every row, ordered by mission, with the shard column apart.
fn rows(path: &Path) -> (Vec<String>, Vec<Vec<Value>>, Vec<String>) {
    let db =
        rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut columns: Vec<String> = db
        .prepare("SELECT name FROM pragma_table_info('runs') ORDER BY cid")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    columns.retain(|c| !NOT_COMPARED.contains(&c.as_str()));
    let order = "ORDER BY cave_seed, problem, vehicle";
    let query = format!("SELECT {}, shard FROM runs {order}", columns.join(", "));
    let mut statement = db.prepare(&query).unwrap();
    let mut values = Vec::new();
    let mut shards = Vec::new();
    let mut result = statement.query([]).unwrap();
    while let Some(row) = result.next().unwrap() {
        let row_values: Vec<Value> = (0..columns.len()).map(|i| row.get(i).unwrap()).collect();
        values.push(row_values);
        shards.push(row.get(columns.len()).unwrap());
    }
    (columns, values, shards)
}

fn meta(path: &Path, key: &str) -> String {
    let db = rusqlite::Connection::open(path).unwrap();
    db.query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
        .unwrap()
}

fn assert_same_rows(merged: &Path, whole: &Path) {
    let (columns, merged_rows, merged_shards) = rows(merged);
    let (whole_columns, whole_rows, whole_shards) = rows(whole);
    assert_eq!(columns, whole_columns);
    assert!(columns.contains(&"actual_energy_j".to_string()) && columns.len() >= 15);
    assert_eq!(
        merged_rows.len() as u64,
        CAVES * 4,
        "every mission of every cave"
    );
    assert_eq!(merged_rows.len(), whole_rows.len());
    let seed = columns.iter().position(|c| c == "cave_seed").unwrap();
    for (i, (a, b)) in merged_rows.iter().zip(&whole_rows).enumerate() {
        for (column, (x, y)) in columns.iter().zip(a.iter().zip(b)) {
            assert_eq!(x, y, "row {i} ({:?}) column {column}", a[seed]);
        }
        let Value::Integer(s) = a[seed] else {
            panic!("cave_seed {:?}", a[seed])
        };
        let index = s as u64 - FIRST_SEED;
        assert_eq!(merged_shards[i], format!("{}/{SHARDS}", index % SHARDS));
        assert_eq!(whole_shards[i], "0/1");
    }
    assert_eq!(meta(merged, "shards"), "0,1");
    assert_eq!(meta(merged, "shard_count"), SHARDS.to_string());
}

#[test]
fn the_slurm_campaign_equals_the_one_process_campaign() {
    require_slurm();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("slurm-test")
        .join(std::process::id().to_string());
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cluster = Cluster::start(&dir);

    let out = dir.join("campaign");
    let submitted = submit(&cluster, &out, &[]);
    let stdout = String::from_utf8_lossy(&submitted.stdout);
    assert!(
        submitted.status.success() && stdout.contains("completed"),
        "submit.sh: {}\n{stdout}{}\n{}",
        submitted.status,
        String::from_utf8_lossy(&submitted.stderr),
        cluster.logs()
    );
    let report = std::fs::read_to_string(out.join("report/report.md")).unwrap();
    assert!(report.contains("hybrid"), "{report}");

    let whole = dir.join("one-process.sqlite");
    let one = output(
        Command::new(env!("CARGO_BIN_EXE_tools"))
            .args(["campaign", "--caves", &CAVES.to_string()])
            .args(["--first-seed", &FIRST_SEED.to_string(), "--db"])
            .arg(&whole),
    );
    assert!(one.status.success(), "{one:?}");
    assert_same_rows(&out.join("campaign.sqlite"), &whole);

    // A shard that fails (here: a faults file that does not exist) cancels the merge job, and
    // submit.sh says so with exit 1 instead of the 0 `sbatch --wait` returns for it.
    let failing = dir.join("failing");
    let failed = submit(&cluster, &failing, &["--faults", "/nonexistent/faults.txt"]);
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert_eq!(failed.status.code(), Some(1), "{failed:?}");
    assert!(stderr.contains("CANCELLED"), "{stderr}");
    assert!(!failing.join("campaign.sqlite").exists());
    // Stopped before its directory goes; a failing run keeps the directory to read.
    drop(cluster);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn submit_refuses_bad_arguments_with_one_line() {
    let script = repo_root().join("deploy/slurm/submit.sh");
    let cases: [(&[&str], &str); 5] = [
        (&["--caves", "3"], "--out DIR is required"),
        (
            &["--out", "x", "--caves", "zero"],
            "--caves zero is not a positive integer",
        ),
        (
            &["--out", "x", "--caves", "2", "--shards", "3"],
            "--shards 3 is more than --caves 2",
        ),
        (
            &["--out", "x", "--first-seed", "-1"],
            "--first-seed -1 is not a non-negative",
        ),
        (&["--out", "x", "--bogus"], "unknown argument --bogus"),
    ];
    for (args, expected) in cases {
        let result = output(Command::new(&script).args(args));
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}
