//! `prophet bench SCENE_OR_DIR...`: plan every scene `--repeat` times and tabulate, per scene
//! family, success rate, certified rate, planning time percentiles, trajectory duration and
//! joint path length; then, over all plans, the same time percentiles overall and per source
//! (what produced each solved plan's path: "optimizer" for the straight lines tried first and
//! the optimiser, "policy", "sampler", with "+repair"), so that each source's own latency shows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use prophet_planner::{PlanStatus, PlannerSettings, MAX_TIME_LIMIT};
use serde_json::json;

use super::common::{seconds, CliError};
use super::plan::load_scene;
use super::policy::{planner, PolicyArgs};

/// Benchmarks the planner on scene files.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Scene files or folders of them (`*.json` that are scenes; `*.meta.json` are skipped).
    #[arg(required = true)]
    pub scenes: Vec<PathBuf>,
    /// Plans per scene (each with its own seed).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Planning time budget per plan, seconds.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub time_limit: f64,
    /// Also write the per-family numbers and every plan's outcome as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub policy: PolicyArgs,
}

fn scene_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| CliError::bad_input("unreadable", format!("{}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    let n = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    n.ends_with(".json") && !n.ends_with(".meta.json") && !n.ends_with(".traj.json")
                })
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        return Err(CliError::bad_input("no_scenes", "no scene files found"));
    }
    Ok(out)
}

/// The family of a scene: its file stem without a trailing `_NNNN` index.
fn family(path: &Path) -> String {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("scene");
    match stem.rsplit_once('_') {
        Some((head, tail)) if !tail.is_empty() && tail.chars().all(|c| c.is_ascii_digit()) => {
            head.to_string()
        }
        _ => stem.to_string(),
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (sorted.len() as f64 - 1.0)).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Solved plans of one source (or of all sources).
#[derive(Default)]
struct BySource {
    times_ms: Vec<f64>,
    durations: Vec<f64>,
}

#[derive(Default)]
struct Family {
    plans: usize,
    solved: usize,
    certified: usize,
    times_ms: Vec<f64>,
    durations: Vec<f64>,
    lengths: Vec<f64>,
    failures: BTreeMap<String, usize>,
}

pub fn run(args: &BenchArgs) -> Result<ExitCode, CliError> {
    if args.repeat == 0 {
        return Err(CliError::bad_input(
            "bad_arguments",
            "--repeat must be at least 1",
        ));
    }
    let time_limit = seconds("--time-limit", args.time_limit, MAX_TIME_LIMIT)?;
    let files = scene_files(&args.scenes)?;
    let mut families: BTreeMap<String, Family> = BTreeMap::new();
    let mut records = Vec::new();
    let mut sources: BTreeMap<String, BySource> = BTreeMap::new();
    let mut all = BySource::default();
    let mut all_plans = 0usize;
    let policy = args.policy.load()?;
    for file in &files {
        let (scene, world) = load_scene(file)?;
        let fam = families.entry(family(file)).or_default();
        for r in 0..args.repeat {
            let settings = PlannerSettings {
                time_limit,
                seed: r as u64,
                ..Default::default()
            };
            let planner = planner(world.chain(), settings, policy.as_ref())?;
            let result = planner
                .plan(&world, &scene.start, &scene.goals, scene.clearance)
                .map_err(|e| CliError::bad_input("bad_input", e.to_string()))?;
            fam.plans += 1;
            all_plans += 1;
            let ms = result.timings.total.as_secs_f64() * 1e3;
            let mut record = json!({"scene": file.display().to_string(), "repeat": r, "status": result.status.kind(), "planning_ms": ms});
            if let (PlanStatus::Solved, Some(traj)) = (&result.status, &result.trajectory) {
                fam.solved += 1;
                fam.times_ms.push(ms);
                // Independent of the planner's own claim: every executed segment and every
                // sample's limits checked again here.
                let (vmax, amax) = planner.limits();
                let segments_ok = traj.points.windows(2).all(|w| {
                    world
                        .segment_is_safe(&w[0].positions, &w[1].positions, scene.clearance)
                        .is_safe()
                });
                let limits_ok = traj.points.iter().all(|p| {
                    world.chain().validate_joints(&p.positions).is_ok()
                        && p.velocities
                            .iter()
                            .zip(vmax)
                            .all(|(v, l)| v.abs() <= l * (1.0 + 1e-9))
                        && p.accelerations
                            .iter()
                            .zip(amax)
                            .all(|(a, l)| a.abs() <= l * (1.0 + 1e-9))
                });
                if segments_ok && limits_ok {
                    fam.certified += 1;
                }
                let length: f64 = traj
                    .points
                    .windows(2)
                    .map(|w| {
                        w[0].positions
                            .iter()
                            .zip(&w[1].positions)
                            .map(|(a, b)| (a - b).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .sum();
                fam.durations.push(traj.duration());
                fam.lengths.push(length);
                let by = sources
                    .entry(result.source.clone().unwrap_or_default())
                    .or_default();
                for b in [by, &mut all] {
                    b.times_ms.push(ms);
                    b.durations.push(traj.duration());
                }
                record["source"] = json!(result.source);
                record["tried"] = json!(result.tried);
                record["waypoints"] = json!(result.path.as_ref().map_or(0, Vec::len));
                record["certified"] = json!(segments_ok && limits_ok);
            } else {
                *fam.failures
                    .entry(result.status.kind().to_string())
                    .or_default() += 1;
            }
            records.push(record);
        }
    }
    println!(
        "{:<16} {:>6} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "family",
        "plans",
        "success",
        "certified",
        "p50 ms",
        "p90 ms",
        "p99 ms",
        "max ms",
        "duration s",
        "length rad"
    );
    let mut summary = serde_json::Map::new();
    for (name, f) in &mut families {
        f.times_ms.sort_by(f64::total_cmp);
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let (p50, p90, p99) = (
            percentile(&f.times_ms, 50.0),
            percentile(&f.times_ms, 90.0),
            percentile(&f.times_ms, 99.0),
        );
        let max = f.times_ms.last().copied().unwrap_or(f64::NAN);
        println!(
            "{:<16} {:>6} {:>7.1}% {:>8.1}% {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>10.3} {:>10.3}",
            name,
            f.plans,
            100.0 * f.solved as f64 / f.plans as f64,
            100.0 * f.certified as f64 / f.solved.max(1) as f64,
            p50,
            p90,
            p99,
            max,
            mean(&f.durations),
            mean(&f.lengths)
        );
        summary.insert(
            name.clone(),
            json!({"plans": f.plans, "solved": f.solved, "certified": f.certified, "p50_ms": p50, "p90_ms": p90,
                   "p99_ms": p99, "max_ms": max, "mean_duration_s": mean(&f.durations),
                   "mean_path_length_rad": mean(&f.lengths), "failures": f.failures}),
        );
    }
    // Over every family: all solved plans, then each source's.
    println!(
        "\n{:<16} {:>6} {:>8} {:>9} {:>9} {:>9} {:>10}",
        "source", "solved", "share", "p50 ms", "p90 ms", "max ms", "duration s"
    );
    let mut by_source = serde_json::Map::new();
    let rows = std::iter::once(("all".to_string(), &mut all))
        .chain(sources.iter_mut().map(|(k, v)| (k.clone(), v)));
    for (name, b) in rows {
        b.times_ms.sort_by(f64::total_cmp);
        let (p50, p90) = (percentile(&b.times_ms, 50.0), percentile(&b.times_ms, 90.0));
        let max = b.times_ms.last().copied().unwrap_or(f64::NAN);
        let duration = b.durations.iter().sum::<f64>() / b.durations.len().max(1) as f64;
        println!(
            "{:<16} {:>6} {:>7.1}% {:>9.2} {:>9.2} {:>9.2} {:>10.3}",
            name,
            b.times_ms.len(),
            100.0 * b.times_ms.len() as f64 / all_plans.max(1) as f64,
            p50,
            p90,
            max,
            duration
        );
        by_source.insert(
            name,
            json!({"solved": b.times_ms.len(), "p50_ms": p50, "p90_ms": p90, "max_ms": max,
                   "mean_duration_s": duration}),
        );
    }
    if let Some(path) = &args.json {
        let out = json!({"families": summary, "sources": by_source, "plans": records, "time_limit_s": args.time_limit, "repeat": args.repeat});
        std::fs::write(path, serde_json::to_string_pretty(&out).expect("JSON")).map_err(|e| {
            CliError::bad_input("unwritable_output", format!("{}: {e}", path.display()))
        })?;
    }
    Ok(ExitCode::SUCCESS)
}
