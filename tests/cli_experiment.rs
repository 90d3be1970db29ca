//! `prophet experiment` on a tiny budget (a few hundred steps per run, seconds in all): the
//! Markdown table, the CSVs and the PNG curves appear in the output folder with one row per
//! variant, and the per-run numbers agree with the training runs' own episode logs.
//!
//! Needs the `train` feature (`[[test]] required-features`), like `prophet train`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "prophet-cli-experiment-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `prophet experiment` with a tiny budget; returns the JSON summary.
fn experiment(which: &str, out: &Path, extra: &[&str]) -> Value {
    let runs = out.join("runs");
    let mut args = vec![
        "experiment",
        which,
        "-o",
        out.to_str().unwrap(),
        "--runs",
        runs.to_str().unwrap(),
        "--seeds",
        "1",
        "--steps",
        "120",
        "--warmup",
        "60",
        "--eval-every",
        "60",
        "--eval-episodes",
        "1",
        "--complexity-episodes",
        "1",
        "--hidden",
        "8,8",
        "--demos",
        "1",
    ];
    args.extend_from_slice(extra);
    let output = Command::new(env!("CARGO_BIN_EXE_prophet"))
        .args(&args)
        .output()
        .expect("run prophet experiment");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "prophet {}: {}\n{stdout}\n{}",
        args.join(" "),
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&stdout).expect("a JSON summary")
}

/// Rows of a CSV file with a header line, as maps from column to text.
fn csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            // Variant names with commas are quoted; the tests' names have none.
            header
                .iter()
                .map(|h| h.to_string())
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{path:?} is not a PNG"
    );
}

#[test]
fn table5_writes_one_row_per_variant_with_bins_from_the_episode_logs() {
    let out = temp_dir("table5");
    let summary = experiment("table5", &out, &["--quick", "--algos", "td3"]);
    assert_eq!(summary["runs"], 5);

    let names = ["TD3", "TD3_PAC", "TD3_EDS", "TD3_COR", "TD3_PEC"];
    let table = csv(&out.join("table5.csv"));
    let variants: Vec<&str> = table.iter().map(|r| r["variant"].as_str()).collect();
    assert_eq!(variants, names);
    // The paper's numbers sit beside ours: TD3_PEC's 91.87 % over episodes 1-500.
    assert_eq!(table[4]["paper_1_500"], "91.87");

    let md = std::fs::read_to_string(out.join("table5.md")).unwrap();
    for name in names {
        assert!(
            md.contains(&format!("| {name} |")),
            "no row {name} in\n{md}"
        );
    }
    assert!(md.contains("91.87"));

    // Every run's episode count and success over the quick bins 1-50, 51-100 against its own
    // episodes.csv, counted here.
    let runs = csv(&out.join("table5_runs.csv"));
    assert_eq!(runs.len(), 5);
    for (run, name) in runs.iter().zip(names) {
        assert_eq!(run["variant"], name);
        let dir = out
            .join("runs")
            .join(format!("{}-seed0", name.to_lowercase()));
        let episodes = csv(&dir.join("episodes.csv"));
        assert_eq!(run["episodes"], episodes.len().to_string(), "{name}");
        let success: Vec<bool> = episodes.iter().map(|e| e["success"] == "1").collect();
        for (column, range) in [("success_1-50", 0..50), ("success_51-100", 50..100)] {
            let within = &success[range.start.min(success.len())..range.end.min(success.len())];
            if within.is_empty() {
                assert_eq!(run[column], "", "{name} {column}");
            } else {
                let rate = within.iter().filter(|&&s| s).count() as f64 / within.len() as f64;
                let got: f64 = run[column].parse().unwrap();
                assert!(
                    (got - rate).abs() < 1e-4,
                    "{name} {column}: {got} vs {rate}"
                );
            }
        }
    }
    assert_png(&out.join("table5_td3.png"));
}

#[test]
fn table6_writes_the_ablation_rows_with_complexity_success_and_utilisation() {
    let out = temp_dir("table6");
    let summary = experiment("table6", &out, &[]);
    assert_eq!(summary["runs"], 4);

    let table = csv(&out.join("table6.csv"));
    let variants: Vec<&str> = table.iter().map(|r| r["variant"].as_str()).collect();
    assert_eq!(variants, ["PAC+EDS+COR", "EDS+COR", "PAC+COR", "PAC+EDS"]);
    for row in &table {
        for level in ["low_mean", "medium_mean", "high_mean"] {
            let v: f64 = row[level].parse().unwrap();
            // One episode per level: success is 0 or 1.
            assert!(v == 0.0 || v == 1.0, "{level} = {v}");
        }
        let u: f64 = row["utilisation_mean"].parse().unwrap();
        assert!(u > 0.0 && u.is_finite(), "utilisation {u}");
    }
    assert_eq!(table[0]["paper_steps_to_90"], "11000");

    // The utilisation is the trainer's own count, read back from each run's summary.
    let runs = csv(&out.join("table6_runs.csv"));
    for run in &runs {
        let dir = out.join("runs").join(format!(
            "{}-seed0",
            run["variant"].to_lowercase().replace('+', "_")
        ));
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let want = s["policy_updates_per_1000_steps"].as_f64().unwrap();
        let got: f64 = run["utilisation"].parse().unwrap();
        assert!((got - want).abs() < 0.05 + 1e-9, "{got} vs {want}");
    }
    let md = std::fs::read_to_string(out.join("table6.md")).unwrap();
    assert!(md.contains("| PAC+EDS+COR |") && md.contains("98.01"));
    assert_png(&out.join("table6.png"));
}
