//! `tools campaign`: database schema, determinism, resume, shards and merge, refusal of foreign
//! databases, the report, and the statistics against published textbook values.
// A test reports failure by panicking.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use clap::Parser;
use firmware::outcome::{Container, Outcome};
use rusqlite::Connection;
use shared::Medium;
use sitl::mission::{MissionResult, MissionRunner, MissionSetupError, MissionSpec, Vehicle};
use sitl::scenario::ScenarioError;
use tools::campaign::db::{CampaignDb, Identity, RunRecord, SCHEMA_VERSION, StoredRun, key_of};
use tools::campaign::outcomes::{Connected, Connectivity, connectivity};
use tools::campaign::report::{self, Report};
use tools::campaign::{CampaignArgs, CampaignPlan, Shard, run, run_campaign, stats};

/// splitmix64: a fixed pseudo-random function of the spec.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(spec: &MissionSpec, salt: u64) -> f64 {
    let code = spec.seed * 16 + spec.problem as u64 * 4 + spec.vehicle as u64;
    (mix(code ^ salt.wrapping_mul(0xA24B_AED4_963E_E407)) >> 11) as f64 / (1u64 << 53) as f64
}

/// A deterministic stand-in for the closed-loop runner: plausible results, failures, errors
/// (every 7th cave cannot host its water problem) and a panic (seed 10, air-only).
#[derive(Debug, Clone)]
struct TestRunner {
    parameters: String,
    energy_scale: f64,
    version: &'static str,
}

impl TestRunner {
    fn new() -> TestRunner {
        TestRunner {
            parameters: r#"{"runner":"test","nodes":400}"#.to_string(),
            energy_scale: 1.0,
            version: "test-1",
        }
    }
}

impl MissionRunner for TestRunner {
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, MissionSetupError> {
        if spec.problem == Medium::Water && spec.seed.is_multiple_of(7) {
            return Err(MissionSetupError::Scenario(ScenarioError::Cave(format!(
                "cave {} has no free water near the x boundary",
                spec.seed
            ))));
        }
        if spec.seed == 10 && spec.vehicle == Vehicle::Air {
            panic!("simulated crash");
        }
        let p_solve = if spec.vehicle == Vehicle::Hybrid {
            0.75
        } else {
            0.5
        };
        let solved = unit(spec, 1) < p_solve;
        let graph_length_m = 40.0 + 60.0 * unit(spec, 2);
        let graph_cost_j = self.energy_scale * 2.0e3 * graph_length_m;
        let actual_energy_j = graph_cost_j * (0.8 + 0.5 * unit(spec, 3));
        let duration_s = graph_length_m / (0.5 + unit(spec, 4));
        Ok(MissionResult {
            solved,
            reason: if solved {
                Outcome::GoalReached
            } else {
                Outcome::NoPath { at_start: true }
            },
            graph_cost_j,
            dynamic_cost_j: 0.9 * graph_cost_j,
            actual_energy_j,
            duration_s,
            path_length_m: graph_length_m * 1.1,
            graph_length_m,
            mean_speed_mps: graph_length_m * 1.1 / duration_s,
            replans: (unit(spec, 5) * 5.0) as u32,
            medium_changes: if spec.vehicle == Vehicle::Hybrid {
                2
            } else {
                0
            },
            nodes_final: 400,
            real_time_factor: 10.0,
        })
    }

    fn code_version(&self) -> String {
        self.version.to_string()
    }

    fn parameters_json(&self) -> String {
        self.parameters.clone()
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("aqwua-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn plan(caves: u64, shard: Shard) -> CampaignPlan {
    CampaignPlan {
        caves,
        first_seed: 1,
        shard,
    }
}

fn by_key(runs: &[RunRecord]) -> BTreeMap<(u64, &'static str, &'static str), RunRecord> {
    runs.iter().map(|r| (key_of(&r.spec), r.clone())).collect()
}

fn assert_same_content(a: &[RunRecord], b: &[RunRecord]) {
    let (a, b) = (by_key(a), by_key(b));
    assert_eq!(a.len(), b.len());
    for (key, record) in &a {
        let other = b.get(key).unwrap_or_else(|| panic!("{key:?} missing"));
        assert!(record.same_content(other), "{key:?} differs");
    }
}

fn stored(path: &Path) -> Vec<StoredRun> {
    CampaignDb::open_read_only(path)
        .unwrap()
        .stored_runs()
        .unwrap()
}

#[test]
fn schema_holds_one_row_per_run_with_every_field() {
    let dir = scratch("schema");
    let db = dir.join("c.sqlite");
    let progress = run_campaign(
        &db,
        &plan(10, Shard::ALL),
        &TestRunner::new(),
        Some(2),
        false,
    )
    .unwrap();
    assert_eq!(
        (progress.planned, progress.skipped, progress.flown),
        (40, 0, 40)
    );
    // Cave 7 cannot host its water problem (2 runs) and seed 10 air-only panics (1 run).
    assert_eq!(progress.errors, 3);

    let connection = Connection::open(&db).unwrap();
    let version: i64 = connection
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(version, SCHEMA_VERSION);
    let mut statement = connection.prepare("PRAGMA table_info(runs)").unwrap();
    let columns: Vec<String> = statement
        .query_map([], |r| r.get::<_, String>(1))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    for name in [
        "cave_seed",
        "problem",
        "vehicle",
        "solved",
        "reason",
        "graph_cost_j",
        "dynamic_cost_j",
        "actual_energy_j",
        "duration_s",
        "path_length_m",
        "graph_length_m",
        "mean_speed_mps",
        "replans",
        "medium_changes",
        "nodes_final",
        "real_time_factor",
        "error",
        "parameters_json",
        "code_version",
        "shard",
    ] {
        assert!(columns.iter().any(|c| c == name), "column {name} missing");
    }
    let count: i64 = connection
        .query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0))
        .unwrap();
    assert_eq!(count, 40);
    let duplicate = connection.execute(
        "INSERT INTO runs (cave_seed, problem, vehicle, solved, reason, parameters_json, \
         code_version, shard, wall_time_s, finished_at_ms) \
         SELECT cave_seed, problem, vehicle, solved, reason, parameters_json, code_version, \
         shard, wall_time_s, finished_at_ms FROM runs LIMIT 1",
        [],
    );
    assert!(duplicate.is_err(), "UNIQUE(cave_seed, problem, vehicle)");

    let runs = stored(&db);
    let errors: Vec<&RunRecord> = runs
        .iter()
        .map(|s| &s.record)
        .filter(|r| r.outcome.is_err())
        .collect();
    assert_eq!(errors.len(), 3);
    assert!(
        errors
            .iter()
            .any(|r| r.outcome.as_ref().unwrap_err().contains("simulated crash"))
    );
    for record in runs.iter().map(|s| &s.record) {
        assert_eq!(record.identity.code_version, "test-1");
        assert_eq!(
            record.identity.parameters_json,
            TestRunner::new().parameters
        );
        assert_eq!(record.shard, "0/1");
        if record.outcome.is_ok() {
            assert_eq!(
                record.outcome,
                TestRunner::new()
                    .run(&record.spec)
                    .map_err(|e| e.to_string()),
                "stored result equals the runner's"
            );
        }
    }
    // The reason column holds the outcome's words; other text is refused on reading.
    let words: Vec<String> = connection
        .prepare("SELECT DISTINCT reason FROM runs WHERE reason IS NOT NULL ORDER BY reason")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(words, ["goal reached", "no path (returned to start)"]);
    connection
        .execute(
            "UPDATE runs SET reason = 'no path' WHERE rowid = \
             (SELECT MIN(rowid) FROM runs WHERE reason IS NOT NULL)",
            [],
        )
        .unwrap();
    let error = CampaignDb::open_read_only(&db)
        .unwrap()
        .stored_runs()
        .unwrap_err();
    assert!(
        format!("{error:#}").contains("unknown mission outcome"),
        "{error:#}"
    );
}

#[test]
fn same_seeds_give_the_same_rows() {
    let dir = scratch("determinism");
    let (a, b) = (dir.join("a.sqlite"), dir.join("b.sqlite"));
    run_campaign(&a, &plan(8, Shard::ALL), &TestRunner::new(), Some(1), false).unwrap();
    run_campaign(&b, &plan(8, Shard::ALL), &TestRunner::new(), Some(2), false).unwrap();
    let records =
        |p: &Path| -> Vec<RunRecord> { stored(p).into_iter().map(|s| s.record).collect() };
    assert_same_content(&records(&a), &records(&b));
}

#[test]
fn resumed_campaign_skips_finished_runs_and_loses_none() {
    let dir = scratch("resume");
    let db = dir.join("c.sqlite");
    let runner = TestRunner::new();
    // The interrupted campaign got through the first half of the seeds: the rows of the
    // second half are taken out again, as if they had never been committed.
    run_campaign(&db, &plan(12, Shard::ALL), &runner, Some(2), false).unwrap();
    Connection::open(&db)
        .unwrap()
        .execute("DELETE FROM runs WHERE cave_seed > 6", [])
        .unwrap();
    let before = stored(&db);
    assert_eq!(before.len(), 24);

    let resumed = run_campaign(&db, &plan(12, Shard::ALL), &runner, Some(2), false).unwrap();
    assert_eq!(
        (resumed.planned, resumed.skipped, resumed.flown),
        (48, 24, 24)
    );
    let after = stored(&db);
    assert_eq!(after.len(), 48);
    let keys: std::collections::BTreeSet<_> =
        after.iter().map(|s| key_of(&s.record.spec)).collect();
    assert_eq!(keys.len(), 48, "no duplicates");
    for old in &before {
        let now = after.iter().find(|s| s.rowid == old.rowid).unwrap();
        assert_eq!(
            now, old,
            "finished rows untouched (rowid, timestamp, content)"
        );
    }
    // The resumed runs come after the finished ones (rowids only grow; no wall clock).
    let last_old = before.iter().map(|s| s.rowid).max().unwrap();
    assert!(
        after
            .iter()
            .filter(|s| !before.iter().any(|b| b.rowid == s.rowid))
            .all(|s| s.rowid > last_old && s.record.spec.seed > 6)
    );
    let unsharded = dir.join("whole.sqlite");
    run_campaign(&unsharded, &plan(12, Shard::ALL), &runner, None, false).unwrap();
    let records =
        |v: Vec<StoredRun>| -> Vec<RunRecord> { v.into_iter().map(|s| s.record).collect() };
    assert_same_content(&records(after), &records(stored(&unsharded)));

    let again = run_campaign(&db, &plan(12, Shard::ALL), &runner, Some(2), false).unwrap();
    assert_eq!((again.skipped, again.flown), (48, 0));
}

#[test]
fn merged_shards_equal_the_unsharded_campaign() {
    let dir = scratch("shards");
    let runner = TestRunner::new();
    let whole = dir.join("whole.sqlite");
    run_campaign(&whole, &plan(9, Shard::ALL), &runner, Some(2), false).unwrap();
    let shard_paths: Vec<PathBuf> = (0..3).map(|k| dir.join(format!("s{k}.sqlite"))).collect();
    for (k, path) in shard_paths.iter().enumerate() {
        let shard = Shard {
            index: k as u64,
            count: 3,
        };
        run_campaign(path, &plan(9, shard), &runner, Some(1), false).unwrap();
        let seeds: Vec<u64> = stored(path).iter().map(|s| s.record.spec.seed).collect();
        assert!(seeds.iter().all(|s| (s - 1) % 3 == k as u64), "{seeds:?}");
    }
    let merged = dir.join("merged.sqlite");
    let inputs: Vec<&Path> = shard_paths.iter().map(PathBuf::as_path).collect();
    assert_eq!(CampaignDb::merge(&merged, &inputs).unwrap(), 36);
    let records =
        |p: &Path| -> Vec<RunRecord> { stored(p).into_iter().map(|s| s.record).collect() };
    assert_same_content(&records(&merged), &records(&whole));
    // Merging the same shards again adds nothing: identical duplicates are fine.
    assert_eq!(CampaignDb::merge(&merged, &inputs).unwrap(), 0);
    let shards: std::collections::BTreeSet<String> =
        records(&merged).into_iter().map(|r| r.shard).collect();
    assert_eq!(shards.len(), 3, "each row keeps the shard that flew it");
}

#[test]
fn conflicting_duplicates_fail_the_merge_and_write_nothing() {
    let dir = scratch("conflict");
    let a = dir.join("a.sqlite");
    let b = dir.join("b.sqlite");
    run_campaign(&a, &plan(3, Shard::ALL), &TestRunner::new(), Some(1), false).unwrap();
    let other = TestRunner {
        energy_scale: 1.5,
        ..TestRunner::new()
    };
    run_campaign(&b, &plan(3, Shard::ALL), &other, Some(1), false).unwrap();
    let merged = dir.join("m.sqlite");
    CampaignDb::merge(&merged, &[a.as_path()]).unwrap();
    let before = std::fs::read(&merged).unwrap();
    let error = CampaignDb::merge(&merged, &[b.as_path()]).unwrap_err();
    assert!(format!("{error:#}").contains("conflicts"), "{error:#}");
    assert_eq!(std::fs::read(&merged).unwrap(), before);
}

#[test]
fn foreign_databases_are_refused_untouched() {
    let dir = scratch("foreign");
    let runner = TestRunner::new();

    let old_schema = dir.join("old.sqlite");
    run_campaign(&old_schema, &plan(2, Shard::ALL), &runner, Some(1), false).unwrap();
    Connection::open(&old_schema)
        .unwrap()
        .execute_batch("PRAGMA user_version = 99;")
        .unwrap();
    let bytes = std::fs::read(&old_schema).unwrap();
    let error =
        run_campaign(&old_schema, &plan(4, Shard::ALL), &runner, Some(1), false).unwrap_err();
    assert!(
        format!("{error:#}").contains("schema version 99"),
        "{error:#}"
    );
    assert_eq!(std::fs::read(&old_schema).unwrap(), bytes);

    let other_parameters = dir.join("params.sqlite");
    run_campaign(
        &other_parameters,
        &plan(2, Shard::ALL),
        &runner,
        Some(1),
        false,
    )
    .unwrap();
    let bytes = std::fs::read(&other_parameters).unwrap();
    let changed = TestRunner {
        parameters: r#"{"runner":"test","nodes":800}"#.to_string(),
        ..TestRunner::new()
    };
    let error = run_campaign(
        &other_parameters,
        &plan(2, Shard::ALL),
        &changed,
        Some(1),
        false,
    )
    .unwrap_err();
    assert!(
        format!("{error:#}").contains("parameter nodes 400 vs 800"),
        "{error:#}"
    );
    assert_eq!(std::fs::read(&other_parameters).unwrap(), bytes);

    let not_ours = dir.join("other.sqlite");
    Connection::open(&not_ours)
        .unwrap()
        .execute_batch("CREATE TABLE runs (x INTEGER); INSERT INTO runs VALUES (1);")
        .unwrap();
    let bytes = std::fs::read(&not_ours).unwrap();
    let error = run_campaign(&not_ours, &plan(2, Shard::ALL), &runner, Some(1), false).unwrap_err();
    assert!(
        format!("{error:#}").contains("not an AQWUA campaign"),
        "{error:#}"
    );
    assert_eq!(std::fs::read(&not_ours).unwrap(), bytes);

    let text = dir.join("notes.sqlite");
    std::fs::write(
        &text,
        "not a database at all, just some text that is long enough",
    )
    .unwrap();
    let bytes = std::fs::read(&text).unwrap();
    assert!(run_campaign(&text, &plan(2, Shard::ALL), &runner, Some(1), false).is_err());
    assert_eq!(std::fs::read(&text).unwrap(), bytes);
}

/// The one-line error of a refused campaign run or merge.
fn one_line(error: impl Into<anyhow::Error>) -> String {
    let text = format!("{:#}", error.into());
    assert!(!text.contains('\n'), "{text}");
    text
}

#[test]
fn resume_refuses_another_campaign_definition_untouched() {
    let dir = scratch("resume-mismatch");
    let db = dir.join("c.sqlite");
    let runner = TestRunner::new();
    let shard = |index, count| Shard { index, count };
    run_campaign(&db, &plan(4, shard(0, 2)), &runner, Some(1), false).unwrap();
    let bytes = std::fs::read(&db).unwrap();
    let other_code = TestRunner {
        version: "test-2",
        ..TestRunner::new()
    };
    let other_edge_cost = TestRunner {
        parameters: r#"{"runner":"test","nodes":400,"edge_cost":"dynamic"}"#.to_string(),
        ..TestRunner::new()
    };
    let cases: [(CampaignPlan, &TestRunner, &str); 6] = [
        (
            CampaignPlan {
                first_seed: 5,
                ..plan(4, shard(0, 2))
            },
            &runner,
            "first seed 1 vs 5",
        ),
        (plan(6, shard(0, 2)), &runner, "caves 4 vs 6"),
        (plan(4, shard(1, 2)), &runner, "shards 0/2 vs 1/2"),
        (plan(4, shard(0, 3)), &runner, "shard count 2 vs 3"),
        (
            plan(4, shard(0, 2)),
            &other_code,
            "code version 'test-1' vs 'test-2'",
        ),
        (
            plan(4, shard(0, 2)),
            &other_edge_cost,
            "parameter edge_cost \"(none)\" vs \"dynamic\"",
        ),
    ];
    for (other, runner, needle) in cases {
        let error = one_line(run_campaign(&db, &other, runner, Some(1), false).unwrap_err());
        assert!(error.contains(needle), "{needle}: {error}");
        assert!(error.contains("another campaign"), "{error}");
        assert_eq!(
            std::fs::read(&db).unwrap(),
            bytes,
            "{needle}: file untouched"
        );
    }
    // The same definition resumes.
    let again = run_campaign(&db, &plan(4, shard(0, 2)), &runner, Some(1), false).unwrap();
    assert_eq!((again.skipped, again.flown), (8, 0));
}

#[test]
fn merge_refuses_databases_of_different_campaigns() {
    let dir = scratch("merge-mismatch");
    let runner = TestRunner::new();
    let shard = |index| Shard { index, count: 2 };
    let path = |name: &str| dir.join(format!("{name}.sqlite"));
    run_campaign(&path("s0"), &plan(4, shard(0)), &runner, Some(1), false).unwrap();
    run_campaign(&path("s1"), &plan(4, shard(1)), &runner, Some(1), false).unwrap();
    let seeds = CampaignPlan {
        first_seed: 9,
        ..plan(4, shard(1))
    };
    run_campaign(&path("seeds"), &seeds, &runner, Some(1), false).unwrap();
    run_campaign(&path("caves"), &plan(6, shard(1)), &runner, Some(1), false).unwrap();
    let other_code = TestRunner {
        version: "test-2",
        ..TestRunner::new()
    };
    run_campaign(
        &path("code"),
        &plan(4, shard(1)),
        &other_code,
        Some(1),
        false,
    )
    .unwrap();
    let three = Shard { index: 1, count: 3 };
    run_campaign(&path("thirds"), &plan(4, three), &runner, Some(1), false).unwrap();
    for (other, needle) in [
        ("seeds", "first seed 1 vs 9"),
        ("caves", "caves 4 vs 6"),
        ("code", "code version 'test-1' vs 'test-2'"),
        ("thirds", "shard count 2 vs 3"),
    ] {
        let out = dir.join(format!("m-{other}.sqlite"));
        let error = one_line(CampaignDb::merge(&out, &[&path("s0"), &path(other)]).unwrap_err());
        assert!(error.contains(needle), "{needle}: {error}");
        assert!(!out.exists(), "nothing written");
    }
    // Shards of one campaign merge, and the result says which shards it holds.
    let merged = path("merged");
    CampaignDb::merge(&merged, &[&path("s0")]).unwrap();
    let before = std::fs::read(&merged).unwrap();
    let error = one_line(CampaignDb::merge(&merged, &[&path("caves")]).unwrap_err());
    assert!(error.contains("caves 4 vs 6"), "{error}");
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        before,
        "existing output untouched"
    );
    CampaignDb::merge(&merged, &[&path("s1")]).unwrap();
    let db = CampaignDb::open_read_only(&merged).unwrap();
    assert_eq!(db.definition().shards_text(), "0,1/2");
    assert_eq!(db.definition().first_seed, 1);
    assert_eq!(db.definition().caves, 4);
}

#[test]
fn the_closed_loop_runner_records_a_hash_of_its_sources() {
    let version = sitl::mission::ClosedLoopRunner::default().code_version();
    let hash = sitl::mission::SOURCE_HASH;
    assert_eq!(hash.len(), 16, "{hash}");
    assert!(hash.bytes().all(|b| b.is_ascii_hexdigit()), "{hash}");
    assert!(version.ends_with(&format!("sources {hash}")), "{version}");
}

/// `--roadmap-nodes`: the board's capacity by default, recorded in the parameters only when
/// it is not the board's (so default databases keep their identity).
#[test]
fn the_roadmap_capacity_is_chosen_at_run_time_and_recorded_when_not_the_boards() {
    use sitl::mission::{ClosedLoopRunner, MissionOptions, RoadmapCapacity};
    assert_eq!(parse(&[]).run.roadmap_nodes, RoadmapCapacity::Board);
    let large_args = parse(&["--roadmap-nodes", "2048"]);
    assert_eq!(large_args.run.roadmap_nodes, RoadmapCapacity::Large);
    assert_eq!(RoadmapCapacity::Large.nodes(), 2048);
    let board = ClosedLoopRunner::default().parameters_json();
    assert!(!board.contains("roadmap_capacity_nodes"), "{board}");
    let large = ClosedLoopRunner {
        options: MissionOptions {
            roadmap: RoadmapCapacity::Large,
            ..MissionOptions::default()
        },
    }
    .parameters_json();
    let mut large: serde_json::Value = serde_json::from_str(&large).unwrap();
    let map = large.as_object_mut().unwrap();
    assert_eq!(map.remove("roadmap_capacity_nodes"), Some(2048.into()));
    assert_eq!(
        large,
        serde_json::from_str::<serde_json::Value>(&board).unwrap()
    );
}

/// Checks the PNG signature, a non-empty IHDR and the IEND trailer.
fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert!(width > 100 && height > 100);
    assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND");
}

#[test]
fn report_renders_tables_and_figures() {
    let dir = scratch("report");
    let db = dir.join("c.sqlite");
    run_campaign(&db, &plan(40, Shard::ALL), &TestRunner::new(), None, false).unwrap();
    let records = CampaignDb::open_read_only(&db).unwrap().records().unwrap();
    let out = dir.join("report");
    let md_path = report::write_report(&records, &out, 1.2e6).unwrap();
    let md = std::fs::read_to_string(&md_path).unwrap();
    for needle in [
        "| completed (ours) |",
        "| completed (paper) | 148 of 200 | 104 of 200 | 134 of 200 | 95 of 200 |",
        "23.17 | 3.38 | 20.42 | 20.81",
        "chi-squared 2x2",
        "McNemar",
        "paired t-test",
        "1.2 x our longest successful run",
        "vs speed increase",
    ] {
        assert!(md.contains(needle), "report.md lacks '{needle}'");
    }
    assert!(!md.contains("NaN") && !md.contains("inf"));
    for png in [
        "fig8_energy.png",
        "fig8_energy_own_scale.png",
        "fig9_prediction.png",
    ] {
        assert_png(&out.join(png));
    }
    // Cave 7, 14, 21, 28, 35 cannot host the water problem; cave 10's air problem errored.
    let report = Report::compute(&records, 1.2e6, &Connectivity::new());
    assert_eq!(report.excluded_error, 6);
    assert_eq!(report.counted, [39, 35]);
}

fn solved_result(graph: f64, actual: f64, speed: f64, length: f64) -> MissionResult {
    MissionResult {
        solved: true,
        reason: Outcome::GoalReached,
        graph_cost_j: graph,
        dynamic_cost_j: 0.5 * (graph + actual),
        actual_energy_j: actual,
        duration_s: length / speed,
        path_length_m: length,
        graph_length_m: length,
        mean_speed_mps: speed,
        replans: 0,
        medium_changes: 0,
        nodes_final: 100,
        real_time_factor: 1.0,
    }
}

fn record(
    seed: u64,
    problem: Medium,
    vehicle: Vehicle,
    outcome: Result<MissionResult, String>,
) -> RunRecord {
    RunRecord {
        spec: MissionSpec {
            seed,
            problem,
            vehicle,
        },
        outcome,
        identity: Identity {
            parameters_json: "{}".to_string(),
            code_version: "t".to_string(),
        },
        shard: "0/1".to_string(),
        wall_time_s: 0.0,
        finished_at_ms: 0,
    }
}

#[test]
fn report_figures_match_hand_computation() {
    let unsolved = MissionResult {
        solved: false,
        reason: Outcome::NoPath { at_start: true },
        ..solved_result(0.0, 0.0, 1.0, 1.0)
    };
    let records = vec![
        // Air problems: both solve cave 1 and 2, only the hybrid solves cave 3.
        record(
            1,
            Medium::Air,
            Vehicle::Hybrid,
            Ok(solved_result(90.0, 100.0, 1.0, 10.0)),
        ),
        record(
            1,
            Medium::Air,
            Vehicle::Air,
            Ok(solved_result(220.0, 200.0, 1.0, 12.0)),
        ),
        record(
            2,
            Medium::Air,
            Vehicle::Hybrid,
            Ok(solved_result(150.0, 120.0, 2.0, 20.0)),
        ),
        record(
            2,
            Medium::Air,
            Vehicle::Air,
            Ok(solved_result(150.0, 150.0, 1.0, 20.0)),
        ),
        record(
            3,
            Medium::Air,
            Vehicle::Hybrid,
            Ok(solved_result(80.0, 100.0, 3.0, 30.0)),
        ),
        record(3, Medium::Air, Vehicle::Air, Ok(unsolved.clone())),
        // Water: cave 1 errored, cave 2 nobody solves, cave 3 has only one row.
        record(
            1,
            Medium::Water,
            Vehicle::Hybrid,
            Err("no water".to_string()),
        ),
        record(
            1,
            Medium::Water,
            Vehicle::Water,
            Err("no water".to_string()),
        ),
        record(2, Medium::Water, Vehicle::Hybrid, Ok(unsolved.clone())),
        record(2, Medium::Water, Vehicle::Water, Ok(unsolved)),
        record(
            3,
            Medium::Water,
            Vehicle::Hybrid,
            Ok(solved_result(1.0, 1.0, 1.0, 1.0)),
        ),
    ];
    let report = Report::compute(&records, 1000.0, &Connectivity::new());
    assert_eq!(report.counted, [3, 1]);
    assert_eq!((report.excluded_error, report.excluded_incomplete), (1, 1));
    let solved: Vec<usize> = report.columns.iter().map(|c| c.solved).collect();
    assert_eq!(solved, [3, 2, 0, 0]);
    // |90-100|/100, |150-120|/120, |80-100|/100 -> 10 %, 25 %, 20 %.
    let hybrid_air = &report.columns[0];
    assert!((hybrid_air.prediction_abs_pct.unwrap() - 55.0 / 3.0).abs() < 1e-9);
    // Dynamic predictions half-way between: 5 %, 12.5 %, 10 %.
    let dynamic = hybrid_air.dynamic_prediction_abs_pct.unwrap();
    assert!((dynamic - 27.5 / 3.0).abs() < 1e-9, "{dynamic}");
    assert_eq!(hybrid_air.graph_below_actual, 2);
    // Speeds 1, 2, 3: median 2, increases -50, 0, 50 %; relative differences -10, 25, -20 %.
    let r = hybrid_air.against_speed.unwrap();
    assert!((r.slope - (-0.1)).abs() < 1e-9, "{r:?}");
    assert!((r.intercept - (-5.0 / 3.0)).abs() < 1e-9);
    assert_eq!(report.columns[2].prediction_abs_pct, None);
    assert_eq!(report.solved_overall, [3, 2]);
    assert_eq!(report.discordant, [1, 0]);
    // Both solve air caves 1, 2: hybrid 100, 120 vs air-only 200, 150: saving 1 - 110/175.
    let air = &report.paired[0];
    assert_eq!(air.both_solved, 2);
    assert!((air.saving_pct.unwrap() - 100.0 * (1.0 - 110.0 / 175.0)).abs() < 1e-9);
    assert_eq!(report.paired[1].both_solved, 0);
    // Failures at 1000 J: air hybrid (100+120+100)/3; all-scenarios single (200+150+1000+1000)/4.
    let bars = &report.energy_requested.bars;
    assert!((bars[0][0].actual_j.unwrap().mean - 320.0 / 3.0).abs() < 1e-9);
    assert!((bars[2][1].actual_j.unwrap().mean - 2350.0 / 4.0).abs() < 1e-9);
    assert_eq!(report.longest_success_j, Some(200.0));
    let own = report.energy_own_scale.as_ref().unwrap();
    assert_eq!(own.failure_energy_j, 240.0);
    let md = report.to_markdown();
    assert!(md.contains("n/a") && !md.contains("NaN"));
}

#[test]
fn report_counts_outcomes_beside_the_flood_fill() {
    let ended = |reason: Outcome| MissionResult {
        solved: reason.solved(),
        reason,
        ..solved_result(10.0, 10.0, 1.0, 10.0)
    };
    let full = Outcome::Capacity {
        container: Container::Nodes,
        at_start: true,
    };
    let (back, stranded) = (
        Outcome::NoPath { at_start: true },
        Outcome::NoPath { at_start: false },
    );
    let (air, hybrid) = (Vehicle::Air, Vehicle::Hybrid);
    let records = vec![
        record(1, Medium::Air, hybrid, Ok(ended(Outcome::GoalReached))),
        record(1, Medium::Air, air, Ok(ended(back))),
        record(2, Medium::Air, hybrid, Ok(ended(full))),
        record(2, Medium::Air, air, Ok(ended(stranded))),
        record(3, Medium::Air, hybrid, Ok(ended(Outcome::GoalReached))),
        record(3, Medium::Air, air, Ok(ended(Outcome::GoalReached))),
    ];
    // Cave 1 connects for both, cave 2 for the hybrid only, cave 3 is unknown.
    let connectivity = Connectivity::from([
        (
            (1, "air"),
            Connected {
                single_medium: true,
                hybrid: true,
                single_medium_m: Some(20),
                hybrid_m: Some(8),
            },
        ),
        (
            (2, "air"),
            Connected {
                single_medium: false,
                hybrid: true,
                single_medium_m: None,
                hybrid_m: Some(25),
            },
        ),
    ]);
    let report = Report::compute(&records, 1000.0, &connectivity);
    let h = &report.columns[0].outcomes;
    assert_eq!(
        (
            h.known,
            h.connected,
            h.solved_connected,
            h.false_no_path,
            h.true_no_path
        ),
        (2, 2, 1, 0, 0)
    );
    assert_eq!(h.counts, [(Outcome::GoalReached, 2), (full, 1)]);
    let a = &report.columns[1].outcomes;
    assert_eq!(
        (
            a.known,
            a.connected,
            a.solved_connected,
            a.false_no_path,
            a.true_no_path
        ),
        (2, 1, 0, 1, 1)
    );
    assert_eq!(
        a.counts,
        [(Outcome::GoalReached, 1), (back, 1), (stranded, 1)]
    );
    let md = report.to_markdown();
    for line in [
        "| connected (flood fill) | 2 of 2 (1 unknown) | 1 of 2 (1 unknown) | 0 of 0 | 0 of 0 |",
        "| solved of connected | 1 of 2 | 0 of 1 | 0 of 0 | 0 of 0 |",
        "| false \"no path\" (connected) | 0 | 1 | 0 | 0 |",
        "| true \"no path\" (not connected) | 0 | 1 | 0 | 0 |",
        "| goal reached | 2 | 1 | 0 | 0 |",
        "| no path (returned to start) | 0 | 1 | 0 | 0 |",
        "| no path (stranded) | 0 | 1 | 0 | 0 |",
        "| capacity: roadmap nodes (returned to start) | 1 | 0 | 0 | 0 |",
        // Cave 1's hybrid flew 10 m where the shortest free path is 8 m; nothing else solved
        // is connected and known.
        "| flown / shortest free path, solved: median | 1.25 | n/a | n/a | n/a |",
        "| flown / shortest free path, solved: 90th percentile | 1.25 | n/a | n/a | n/a |",
    ] {
        assert!(md.contains(line), "report.md lacks '{line}':\n{md}");
    }
}

#[test]
fn connectivity_is_the_flood_fill_of_the_true_cave() {
    use sitl::cave::{Cave, CaveParams};
    let connectivity = connectivity(&[(3, Medium::Air), (3, Medium::Water)]);
    let summary = Cave::generate(3, &CaveParams::default())
        .unwrap()
        .summary()
        .unwrap();
    for (medium, p) in [("air", &summary.air), ("water", &summary.water)] {
        let got = connectivity.get(&(3, medium)).copied().unwrap_or_default();
        assert_eq!(
            (got.single_medium, got.hybrid),
            (p.single_medium, p.hybrid),
            "{medium}"
        );
        // A path length exactly where connected, at least the straight distance.
        assert_eq!(got.single_medium_m.is_some(), p.single_medium, "{medium}");
        assert_eq!(got.hybrid_m.is_some(), p.hybrid, "{medium}");
        let straight = (0..3).map(|a| p.goal[a].abs_diff(p.start[a])).sum();
        assert!(
            got.hybrid_m.is_none_or(|d| d >= straight),
            "{medium} {got:?}"
        );
    }
}

#[test]
fn report_of_nothing_solved_prints_na() {
    let dir = scratch("empty-report");
    let unsolved = |seed, problem, vehicle| {
        record(
            seed,
            problem,
            vehicle,
            Ok(MissionResult {
                solved: false,
                reason: Outcome::NoPath { at_start: true },
                ..solved_result(0.0, 0.0, 0.0, 0.0)
            }),
        )
    };
    let records = vec![
        unsolved(1, Medium::Air, Vehicle::Hybrid),
        unsolved(1, Medium::Air, Vehicle::Air),
        unsolved(1, Medium::Water, Vehicle::Hybrid),
        unsolved(1, Medium::Water, Vehicle::Water),
    ];
    for (name, records) in [("none-solved", records), ("empty", Vec::new())] {
        let out = dir.join(name);
        let md =
            std::fs::read_to_string(report::write_report(&records, &out, 1.2e6).unwrap()).unwrap();
        assert!(md.contains("n/a"));
        assert!(!md.contains("NaN") && !md.contains("inf"), "{md}");
        assert_png(&out.join("fig8_energy.png"));
        assert_png(&out.join("fig9_prediction.png"));
    }
}

#[derive(Debug, Parser)]
struct CampaignCli {
    #[command(flatten)]
    campaign: CampaignArgs,
}

fn parse(args: &[&str]) -> CampaignArgs {
    CampaignCli::try_parse_from(std::iter::once("campaign").chain(args.iter().copied()))
        .unwrap()
        .campaign
}

#[test]
fn command_line_flies_shards_merges_and_reports() {
    let dir = scratch("cli");
    let s = |p: PathBuf| p.to_string_lossy().into_owned();
    let (s0, s1, merged) = (
        dir.join("s0.sqlite"),
        dir.join("s1.sqlite"),
        dir.join("m.sqlite"),
    );
    let runner = TestRunner::new();
    for (db, shard) in [(&s0, "0/2"), (&s1, "1/2")] {
        let args = parse(&[
            "--caves",
            "6",
            "--first-seed",
            "3",
            "--jobs",
            "2",
            "--db",
            &s(db.clone()),
            "--shard",
            shard,
        ]);
        run(&args, Some(&runner)).unwrap();
    }
    run(
        &parse(&["merge", "--db", &s(merged.clone()), &s(s0), &s(s1)]),
        None,
    )
    .unwrap();
    let seeds: std::collections::BTreeSet<u64> =
        stored(&merged).iter().map(|r| r.record.spec.seed).collect();
    assert_eq!(seeds, (3..9).collect());
    let report_dir = dir.join("r");
    run(
        &parse(&[
            "report",
            "--db",
            &s(merged.clone()),
            "--report",
            &s(report_dir.clone()),
            "--failure-energy",
            "5e5",
        ]),
        None,
    )
    .unwrap();
    assert!(
        std::fs::read_to_string(report_dir.join("report.md"))
            .unwrap()
            .contains("Failures at 500000 J")
    );
    // The run writes its report at the end too.
    let whole_report = dir.join("whole-report");
    run(
        &parse(&[
            "--caves",
            "6",
            "--first-seed",
            "3",
            "--db",
            &s(dir.join("w.sqlite")),
            "--report",
            &s(whole_report.clone()),
        ]),
        Some(&runner),
    )
    .unwrap();
    assert_png(&whole_report.join("fig8_energy.png"));
    assert!(CampaignCli::try_parse_from(["campaign", "--shard", "2/2"]).is_err());
    assert!(CampaignCli::try_parse_from(["campaign", "--shard", "1"]).is_err());
    assert!(
        run(&parse(&["--caves", "1"]), None).is_err(),
        "flying needs a runner"
    );
}

#[test]
fn binary_reports_and_refuses_bad_input() {
    let dir = scratch("binary");
    let db = dir.join("c.sqlite");
    run_campaign(
        &db,
        &plan(3, Shard::ALL),
        &TestRunner::new(),
        Some(1),
        false,
    )
    .unwrap();
    let tools = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_tools"))
            .args(args)
            .output()
            .unwrap()
    };
    let report_dir = dir.join("r");
    let out = tools(&[
        "campaign",
        "report",
        "--db",
        &db.to_string_lossy(),
        "--report",
        &report_dir.to_string_lossy(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(report_dir.join("report.md").is_file());
    let never = dir.join("never.sqlite");
    let never = never.to_string_lossy();
    for (args, flag) in [
        (&["campaign", "--shard", "3/2"][..], "--shard"),
        (&["campaign", "--jobs", "0"], "--jobs"),
        (&["campaign", "--jobs", "100000"], "--jobs"),
        (&["campaign", "--caves", "0"], "--caves"),
        (&["campaign", "--roadmap-nodes", "1000"], "--roadmap-nodes"),
        (
            &["campaign", "--first-seed", "9223372036854775808"],
            "--first-seed",
        ),
        (
            &[
                "campaign",
                "--first-seed",
                "9223372036854775807",
                "--caves",
                "2",
            ],
            "--first-seed",
        ),
        (&["campaign", "--failure-energy", "nan"], "--failure-energy"),
        (&["campaign", "--failure-energy", "0"], "--failure-energy"),
        (
            &[
                "campaign",
                "report",
                "--db",
                "x",
                "--report",
                "y",
                "--failure-energy",
                "inf",
            ],
            "--failure-energy",
        ),
        (
            &[
                "plan",
                "--seed",
                "2",
                "--problem",
                "air",
                "--vehicle",
                "air",
                "--hybrid-nodes",
                "99999999",
            ],
            "--hybrid-nodes",
        ),
        (
            &[
                "plan",
                "--seed",
                "2",
                "--problem",
                "air",
                "--vehicle",
                "air",
                "--r-max-edge",
                "100",
            ],
            "--r-max-edge",
        ),
        (
            &[
                "plan",
                "--seed",
                "2",
                "--problem",
                "air",
                "--vehicle",
                "air",
                "--budget",
                "0",
            ],
            "--budget",
        ),
    ] {
        let mut args = args.to_vec();
        if args.get(1) != Some(&"report") && args[0] == "campaign" {
            args.extend(["--db", &never]);
        }
        let out = tools(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
    assert!(!dir.join("never.sqlite").exists(), "no database created");
    let missing = dir.join("missing.sqlite");
    let out = tools(&[
        "campaign",
        "report",
        "--db",
        &missing.to_string_lossy(),
        "--report",
        "x",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
}

/// Numerical Recipes `erfcc` (Chebyshev fit, fractional error below 1.2e-7 everywhere): an
/// oracle independent of statrs. A chi-squared variable with 1 dof has p = erfc(sqrt(x / 2)).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

fn close(a: f64, b: f64, relative: f64) -> bool {
    (a - b).abs() <= relative * b.abs()
}

#[test]
fn chi_squared_of_the_papers_counts_gives_its_p_value() {
    // 282 of 400 vs 199 of 400 (70.5 % vs 49.75 %): N (ad - bc)^2 / (row and column sums).
    let test = stats::chi_squared_2x2([[282, 118], [199, 201]]).unwrap();
    let expected =
        800.0 * (282.0_f64 * 201.0 - 118.0 * 199.0).powi(2) / (400.0 * 400.0 * 481.0 * 319.0);
    assert!(close(test.statistic, expected, 1e-12));
    assert!(close(test.p_value, erfc((expected / 2.0).sqrt()), 1e-5));
    // The paper: "p ~ 2E-9".
    assert!((1.5e-9..2.5e-9).contains(&test.p_value), "{}", test.p_value);
    // Another table: statistic from the margins formula, p from the independent erfc.
    let table = stats::chi_squared_2x2([[30, 70], [44, 56]]).unwrap();
    assert!(close(
        table.p_value,
        erfc((table.statistic / 2.0).sqrt()),
        1e-5
    ));
}

#[test]
fn mcnemar_matches_the_r_documentation_example() {
    // R `mcnemar.test(Performance)`: 794, 150 / 86, 570 -> McNemar's chi-squared = 16.818,
    // df = 1, p-value = 4.115e-05.
    let test = stats::mcnemar(150, 86).unwrap();
    assert!((test.statistic - 16.818).abs() < 5e-4);
    assert!((test.p_value - 4.115e-5).abs() < 5e-9);
    assert!(close(
        test.p_value,
        erfc((test.statistic / 2.0).sqrt()),
        1e-5
    ));
}

#[test]
fn paired_t_matches_students_sleep_data() {
    // Cushny & Peebles as published by Student (1908); R `t.test(extra ~ group, data = sleep,
    // paired = TRUE)`: t = -4.0621, df = 9, p-value = 0.002833.
    let first = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0];
    let second = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4];
    let test = stats::paired_t(&first, &second).unwrap();
    assert!((test.statistic - (-4.0621)).abs() < 5e-5);
    assert_eq!(test.dof, 9.0);
    assert!((test.p_value - 0.002833).abs() < 5e-7);
}

#[test]
fn regression_and_f_test_match_closed_forms() {
    // y on x = 1..5: slope Sxy/Sxx = 6/10, intercept 4 - 0.6 * 3, SSE 2.4, SST 6.
    let x = [1.0, 2.0, 3.0, 4.0, 5.0];
    let y = [2.0, 4.0, 5.0, 4.0, 5.0];
    let r = stats::linear_regression(&x, &y).unwrap();
    assert!((r.slope - 0.6).abs() < 1e-12 && (r.intercept - 2.2).abs() < 1e-12);
    assert!((r.r_squared.unwrap() - 0.6).abs() < 1e-12);
    // t = 0.6 / sqrt(2.4 / 3 / 10) with 3 dof; Student's t with 3 dof has the closed form
    // P(T > t) = 1/2 - (u / (1 + u^2) + atan u) / pi with u = t / sqrt(3).
    let t = 0.6 / (2.4_f64 / 3.0 / 10.0).sqrt();
    let u = t / 3.0_f64.sqrt();
    let two_sided = 2.0 * (0.5 - (u / (1.0 + u * u) + u.atan()) / std::f64::consts::PI);
    assert!(close(r.slope_p_value.unwrap(), two_sided, 1e-9));

    // F with (2, 2) dof has P(F > f) = 1 / (1 + f). var [1,2,3] = 1, var [2,4,6] = 4.
    let f = stats::f_test(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap();
    assert!((f.statistic - 0.25).abs() < 1e-12);
    assert!(close(f.p_value, 2.0 * (1.0 - 1.0 / 1.25), 1e-9));
}

/// A small campaign with the real closed-loop runner through the binary: two caves, eight
/// missions flown by the firmware's autopilot, recorded, resumed and reported.
#[test]
fn small_real_campaign_flies_records_resumes_and_reports() {
    let dir = scratch("real");
    let db = dir.join("campaign.sqlite");
    let report = dir.join("report");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_tools"))
            .args([
                "campaign",
                "--caves",
                "2",
                "--first-seed",
                "2",
                "--jobs",
                "2",
                "--db",
            ])
            .arg(&db)
            .args(extra)
            .output()
            .unwrap()
    };
    let first = run(&["--report", report.to_str().unwrap()]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let rows = stored(&db);
    assert_eq!(rows.len(), 8);
    // Seed 2's air problem is solved by the air-only vehicle (tests/tests/mission.rs).
    let conn = Connection::open(&db).unwrap();
    let solved: i64 = conn
        .query_row(
            "SELECT solved FROM runs WHERE cave_seed = 2 AND problem = 'air' AND vehicle = 'air'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(solved, 1);
    assert!(report.join("report.md").exists());
    assert_png(&report.join("fig8_energy.png"));
    // Run again: everything is already recorded, nothing is flown twice.
    let again = run(&[]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(stored(&db).len(), 8);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("8 already recorded"),
        "{}",
        String::from_utf8_lossy(&again.stdout)
    );
}

/// `--edge-cost dynamic` through the binary: the planner's cost is recorded in the parameters,
/// both predictions in every row, and the report compares them.
#[test]
fn real_campaign_with_the_dynamic_edge_cost_records_both_predictions() {
    let dir = scratch("real-dynamic");
    let db = dir.join("campaign.sqlite");
    let report = dir.join("report");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_tools"))
        .args([
            "campaign",
            "--caves",
            "1",
            "--first-seed",
            "2",
            "--jobs",
            "2",
            "--edge-cost",
            "dynamic",
            "--db",
        ])
        .arg(&db)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let rows = stored(&db);
    assert_eq!(rows.len(), 4);
    for row in &rows {
        let parameters: serde_json::Value =
            serde_json::from_str(&row.record.identity.parameters_json).unwrap();
        assert_eq!(parameters["edge_cost"], "dynamic");
        let result = row.record.outcome.as_ref().unwrap();
        assert!(
            result.dynamic_cost_j > 0.0 && result.graph_cost_j > 0.0,
            "{result:?}"
        );
    }
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("Planner edge cost: dynamic"), "{md}");
    assert!(md.contains("prediction abs. diff. % (ours, dynamic)"));
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_tools"))
        .args(["campaign", "--caves", "1", "--edge-cost", "fast", "--db"])
        .arg(dir.join("never.sqlite"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("invalid value 'fast' for '--edge-cost")
            && stderr.contains("stop-stop, dynamic")
            && stderr.lines().count() == 1,
        "{stderr}"
    );
    assert!(!dir.join("never.sqlite").exists());
}
