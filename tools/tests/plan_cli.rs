//! `tools plan` end to end: solved problems (cave 2 air problem with the hybrid vehicle,
//! cave 5 water problem with the water-only vehicle), the JSON fields, the initial-graph
//! export, determinism and the bad-input convention (exit 2, one line on stderr).
// A test reports failure by panicking.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn tools(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tools"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running tools: {e}"))
}

fn last_json_line(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("last line '{last}' is not JSON: {e}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("aqwua-plan-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    dir
}

const FIELDS: [&str; 10] = [
    "solved",
    "reason",
    "graph_cost_j",
    "path_length_m",
    "replans",
    "nodes_initial",
    "nodes_final",
    "expansions_total",
    "max_replan_us",
    "medium_changes",
];

fn check_solved(json: &Value) {
    for field in FIELDS {
        assert!(json.get(field).is_some(), "{field} missing in {json}");
    }
    assert_eq!(json["solved"], true, "{json}");
    assert_eq!(json["reason"], "goal reached");
    let flown = json["flown"].as_array().expect("flown voxels");
    assert_eq!(flown.first(), Some(&json["start"]));
    assert_eq!(flown.last(), Some(&json["goal"]));
    let length: f64 = flown
        .windows(2)
        .map(|w| {
            let d: Vec<f64> = (0..3)
                .map(|x| w[1][x].as_f64().unwrap() - w[0][x].as_f64().unwrap())
                .collect();
            d.iter().map(|c| c * c).sum::<f64>().sqrt()
        })
        .sum();
    let reported = json["path_length_m"].as_f64().unwrap();
    assert!((length - reported).abs() < 1e-6 * length.max(1.0));
    assert!(json["graph_cost_j"].as_f64().unwrap() > 0.0);
    assert!(json["nodes_final"].as_u64() >= json["nodes_initial"].as_u64());
    assert!(json["expansions_total"].as_u64().unwrap() > 0);
}

#[test]
fn hybrid_vehicle_solves_an_air_problem_and_exports_its_initial_graph() {
    let dir = scratch("air");
    let (export, plot) = (dir.join("initial.json"), dir.join("route.png"));
    let (export_arg, plot_arg) = (export.to_string_lossy(), plot.to_string_lossy());
    let out = tools(&[
        "plan",
        "--seed",
        "2",
        "--problem",
        "air",
        "--vehicle",
        "hybrid",
        "--json",
        "--export-initial",
        &export_arg,
        "--plot",
        &plot_arg,
    ]);
    let json = last_json_line(&out);
    check_solved(&json);
    let picture = std::fs::read(&plot).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&picture[..8], b"\x89PNG\r\n\x1a\n");

    let text = std::fs::read_to_string(&export).unwrap_or_else(|e| panic!("{e}"));
    let initial: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let nodes = initial["nodes"].as_array().expect("nodes");
    assert_eq!(Some(nodes.len() as u64), json["nodes_initial"].as_u64());
    assert_eq!(initial["water_level_h"], 7.5);
    let (start, goal) = (
        initial["start"].as_u64().unwrap(),
        initial["goal"].as_u64().unwrap(),
    );
    assert_eq!(nodes[start as usize], json["start"]);
    assert_eq!(nodes[goal as usize], json["goal"]);
    let mut edges = HashMap::new();
    for edge in initial["edges"].as_array().expect("edges") {
        let cost = edge[2].as_f64().unwrap();
        assert!(cost.is_finite() && cost > 0.0);
        edges.insert((edge[0].as_u64().unwrap(), edge[1].as_u64().unwrap()), cost);
    }
    let path: Vec<u64> = initial["path"]
        .as_array()
        .expect("path")
        .iter()
        .map(|n| n.as_u64().unwrap())
        .collect();
    assert_eq!(path.first(), Some(&start));
    assert_eq!(path.last(), Some(&goal));
    let mut sum = 0.0;
    for pair in path.windows(2) {
        sum += edges
            .get(&(pair[0], pair[1]))
            .unwrap_or_else(|| panic!("path edge {pair:?} not in the edges"));
    }
    let cost = initial["cost"].as_f64().unwrap();
    assert!((sum - cost).abs() <= 1e-5 * cost, "{sum} vs {cost}");
    assert_eq!(json["initial_cost_j"].as_f64(), Some(cost));
    // Transitions between air and water are vertical: every edge joining the media.
    let level = initial["water_level_h"].as_f64().unwrap();
    for &(a, b) in edges.keys() {
        let (va, vb) = (&nodes[a as usize], &nodes[b as usize]);
        let water = |v: &Value| v[2].as_f64().unwrap() > level;
        if water(va) != water(vb) {
            assert_eq!((&va[0], &va[1]), (&vb[0], &vb[1]), "{va} -> {vb}");
        }
    }
}

#[test]
fn water_vehicle_solves_a_water_problem() {
    let out = tools(&[
        "plan",
        "--seed",
        "5",
        "--problem",
        "water",
        "--vehicle",
        "water",
        "--json",
    ]);
    let json = last_json_line(&out);
    check_solved(&json);
    assert_eq!(json["medium_changes"], 0);
    let level = 7.5;
    for v in json["flown"].as_array().unwrap() {
        assert!(v[2].as_f64().unwrap() > level, "{v} is not in water");
    }
}

#[test]
fn same_seed_same_result_except_timing() {
    let args = [
        "plan",
        "--seed",
        "3",
        "--problem",
        "air",
        "--vehicle",
        "air",
        "--json",
    ];
    let strip = |mut json: Value| {
        let object = json.as_object_mut().expect("object");
        object.retain(|key, _| !key.ends_with("_us"));
        json
    };
    let first = strip(last_json_line(&tools(&args)));
    let second = strip(last_json_line(&tools(&args)));
    assert_eq!(first, second);
}

#[test]
fn bad_input_exits_2_with_one_line() {
    for args in [
        &[
            "plan",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "boat",
        ][..],
        &[
            "plan",
            "--seed",
            "2",
            "--problem",
            "lava",
            "--vehicle",
            "hybrid",
        ],
        &[
            "plan",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "water",
        ],
        &[
            "plan",
            "--seed",
            "2",
            "--problem",
            "water",
            "--vehicle",
            "air",
        ],
        &["plan", "--problem", "air", "--vehicle", "air"],
        &[
            "plan",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "air",
            "--r-max-edge",
            "-1",
        ],
    ] {
        let out = tools(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    }
}

/// A mission that filled the roadmap reports the full container, never "no path" (issue 11):
/// cave 1's air problem fills the hybrid's 1024 nodes with today's planner.
#[test]
fn a_full_roadmap_reports_capacity_not_no_path() {
    // A roadmap sampled full (1024 of 1024 nodes) with 1 m edges: the edge case's chains need
    // nodes, none is left and none can be recycled, so the run names the container.
    let full = last_json_line(&tools(&[
        "plan",
        "--seed",
        "1",
        "--problem",
        "air",
        "--vehicle",
        "hybrid",
        "--hybrid-nodes",
        "1024",
        "--r-max-edge",
        "1",
        "--json",
    ]));
    assert_eq!(
        full["reason"], "capacity: roadmap nodes (stranded)",
        "{full}"
    );
    assert_eq!(full["solved"], false);
    assert_eq!(full["nodes_final"], 1024);
}

/// `tools completeness` over caves 2-3: every problem's row, each solved one connected by the
/// flood fill, and the four columns' table with solved never above connected.
#[test]
fn completeness_sets_solved_beside_connected() {
    let dir = scratch("completeness");
    let rows = dir.join("rows.jsonl");
    let out = tools(&[
        "completeness",
        "--first-seed",
        "2",
        "--caves",
        "2",
        "--rows",
        rows.to_str().unwrap_or_default(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&rows).unwrap_or_else(|e| panic!("{e}"));
    let rows: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    assert_eq!(rows.len(), 8, "2 caves x 4 columns");
    for row in &rows {
        if row["run"]["solved"] == true {
            assert!(
                row["free_distance_m"].is_u64(),
                "solved but not connected: {row}"
            );
        }
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    for column in ["hybrid air", "air air", "hybrid water", "water water"] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(column))
            .unwrap_or_else(|| panic!("no row for {column}: {stdout}"));
        let numbers: Vec<u64> = line[column.len()..]
            .split_whitespace()
            .take(2)
            .map(|n| n.parse().unwrap_or_else(|e| panic!("{line}: {e}")))
            .collect();
        assert!(numbers[1] <= numbers[0], "{line}");
    }
    let bad = tools(&["completeness", "--caves", "0"]);
    assert_eq!(bad.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&bad.stderr).lines().count(), 1);
}
