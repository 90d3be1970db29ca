//! `prophet experiment table5|table6|lambda2|nf [--quick] [-o docs/results]`: the paper's
//! comparison (Table 5) and ablation (Table 6) re-run on the UR10 arm environment, and the two
//! ablations issue 6 adds (PAC's auxiliary loss off, `lambda2 = 0`, against on; the prophet's
//! update period n_f).
//!
//! Every training run is this program's own `prophet train` (spawned from the current executable,
//! one run at a time, so each run's time is its own), with the flags fixed for issue 6: `--algo`,
//! `--pac`, `--eds`, `--cor`, `--lambda2`, `--prophet-every`, `--demos`, `--steps`, `--seed`,
//! `--scenes`, `-o`, `--eval-every`, `--eval-episodes` (plus `--warmup` and `--hidden`). The
//! experiment reads back the run's JSON summary (stdout), its `curve.csv` (held-out evaluations)
//! and its per-episode record (training episodes in order, see [`read_episode_successes`]); for
//! the ablations it evaluates the run's checkpoint itself on held-out scenes of each obstacle
//! complexity.
//!
//! Writes to OUTPUT (default `docs/results`): `<name>.md` (our numbers beside the paper's, the
//! budgets, the machine load), `<name>.csv` (one line per variant: means and standard
//! deviations), `<name>_runs.csv` (one line per run), `<name>_curves.csv` (every run's curve) and
//! PNG learning curves. The runs' own folders (checkpoints, logs) go to `--runs` (default
//! `target/experiments/<name>`).
//!
//! Budgets (per run; `--quick` scales them so that a whole quick table takes at most about half
//! an hour on a 2-core machine; the overrides `--steps`, `--seeds`, ... replace either):
//!
//! | | full | quick |
//! |---|---|---|
//! | Table 5 steps per run | 300,000 (for 2,000 episodes) | 5,000 |
//! | Table 5 episode bins | 1-500, 501-1000, 1001-2000 | 1-50, 51-100, 101-200 |
//! | Table 6 / ablation steps per run | 30,000 | 5,000 |
//! | seeds | Table 5: 1, the others: 3 | the same |
//! | hidden layers | 256, 256 | 64, 64 |
//! | warm-up steps | 1,000 | 300 |
//! | evaluation | every 1,000 steps, 20 episodes | every 500 steps, 10 episodes |
//! | complexity evaluation | 100 episodes per level | 20 per level |
//!
//! Duration. Quick, measured (session 3, 2 cores shared, load 8-14): Table 5 31.6 min wall (6.8
//! CPU-minutes), Table 6 29.8 min wall (about 6 CPU-minutes). Full, estimated from measured CPU
//! step rates (TD3 PAC+EDS+COR with 256-256 networks: 13 ms of CPU per environment step plus
//! about 22 s of start-up; the other variants scaled by their quick-run CPU ratios): Table 5
//! about 16 hours of CPU (15 runs x 300,000 steps), Table 6 about 1.5 hours (12 x 30,000), the
//! lambda2 ablation about 45 minutes (6 runs), n_f about 65 (9), on an otherwise idle machine,
//! one run at a time; a loaded
//! machine multiplies the wall time (3-5x at load 10).
//!
//! Training scenes are the `table_medium` family (100 generated scenes of the run's seed, the
//! trainer's default), and the trainer's evaluation (its `curve.csv`, hence "steps to 90 %") is on
//! held-out `table_medium` scenes. Obstacle complexity low / medium / high is `table_low` /
//! `table_medium` / `table_high` (docs/paper-notes.md).
//!
//! Needs the `train` feature, as `prophet train` does; without it the subcommand says so and
//! exits 2.

use std::path::PathBuf;
#[cfg(not(feature = "train"))]
use std::process::ExitCode;

#[cfg(not(feature = "train"))]
use super::common::CliError;

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Experiment {
    /// DDPG, TD3, SAC, each plain and as _PAC, _EDS, _COR and _PEC (all three): training
    /// success over episode ranges and training time.
    Table5,
    /// Ablation of PAC+EDS+COR (TD3): EDS+COR, PAC+COR, PAC+EDS; success at low, medium and
    /// high obstacle complexity, steps to 90 % success, sample utilisation; mean and standard
    /// deviation over seeds.
    Table6,
    /// PAC+EDS+COR (TD3) with `--lambda2 1` against `--lambda2 0` (PAC's auxiliary loss off),
    /// measured as Table 6.
    Lambda2,
    /// PAC+EDS+COR (TD3) with `--prophet-every` 1, 2 and 4, measured as Table 6.
    Nf,
}

/// Run the paper's comparisons (needs the `train` feature).
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// table5, table6, lambda2 or nf.
    #[arg(value_enum)]
    pub experiment: Experiment,
    /// Scaled-down budgets (Table 5: 5,000 steps per run and episode bins 1-50, 51-100, 101-200;
    /// the others: 5,000 steps per run; 64-64 networks, 300 warm-up steps, evaluation every 500
    /// steps over 10 episodes, 20 episodes per complexity level): a whole quick table in about
    /// 30 minutes on 2 cores at load 10 (7 CPU-minutes). Without it, the full budgets (Table 5:
    /// 300,000 steps per run, 256-256 networks) take an estimated 16 CPU-hours (Table 5) and 1.5
    /// (Table 6).
    #[arg(long)]
    pub quick: bool,
    /// Folder of the tables, CSVs and PNGs (created if missing).
    #[arg(short, long, default_value = "docs/results")]
    pub output: PathBuf,
    /// Folder of the training runs' own outputs (default target/experiments/<experiment>).
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Seeds per variant, 0..N (default: Table 5 1, the others 3).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Environment steps per run (replaces the budget's).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Evaluate every this many steps (replaces the budget's).
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Episodes per evaluation (replaces the budget's).
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Episodes per obstacle complexity level in the ablations' final evaluation.
    #[arg(long)]
    pub complexity_episodes: Option<usize>,
    /// Steps of random actions before learning (replaces the budget's).
    #[arg(long)]
    pub warmup: Option<u64>,
    /// Hidden layer widths, comma-separated (replaces the budget's).
    #[arg(long)]
    pub hidden: Option<String>,
    /// Expert demonstrations per run with PAC or EDS (default: the trainer's, 20).
    #[arg(long)]
    pub demos: Option<u32>,
    /// Table 5 only: the base algorithms, comma-separated (default ddpg,td3,sac).
    #[arg(long, default_value = "ddpg,td3,sac")]
    pub algos: String,
    /// Every run with the straight-line action prior (`prophet train --prior`, a departure from
    /// the paper, docs/paper-notes.md), with `--burn-in` and `--residual-alpha` passed on.
    #[arg(long)]
    pub prior: bool,
    /// With `--prior`: critic updates before the first actor update.
    #[arg(long, default_value_t = 2_000, requires = "prior")]
    pub burn_in: u64,
    /// With `--prior`: the critic's weight against the residual's size (TD3+BC's alpha).
    #[arg(long, default_value_t = 2.5, requires = "prior")]
    pub residual_alpha: f64,
}

#[cfg(not(feature = "train"))]
pub fn run(_args: &ExperimentArgs) -> Result<ExitCode, CliError> {
    Err(super::train::train_feature_missing())
}

#[cfg(feature = "train")]
pub use with_training::run;

/// The numbers an experiment computes from its runs: pure functions, tested against
/// hand-computed cases.
#[cfg_attr(not(feature = "train"), allow(dead_code))]
pub mod aggregate {
    /// An inclusive range of training episodes, counted from 1 (the paper's "1-500").
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct EpisodeRange {
        pub first: u64,
        pub last: u64,
    }

    impl EpisodeRange {
        pub fn label(&self) -> String {
            format!("{}-{}", self.first, self.last)
        }
    }

    /// Success within one episode range of one run.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct BinSuccess {
        /// Episodes of the range the run reached (fewer than the range's width when the run
        /// ended inside it, 0 when it ended before it).
        pub episodes: u64,
        /// Fraction of those episodes that reached the goal; `None` when there are none.
        pub rate: Option<f64>,
    }

    /// Success rate of the training episodes (in order, `true` = reached the goal without
    /// collision) within each range.
    pub fn bin_success(successes: &[bool], ranges: &[EpisodeRange]) -> Vec<BinSuccess> {
        ranges
            .iter()
            .map(|r| {
                let first = (r.first.max(1) - 1) as usize;
                let last = (r.last as usize).min(successes.len());
                if first >= last {
                    return BinSuccess {
                        episodes: 0,
                        rate: None,
                    };
                }
                let bin = &successes[first..last];
                let reached = bin.iter().filter(|&&s| s).count();
                BinSuccess {
                    episodes: bin.len() as u64,
                    rate: Some(reached as f64 / bin.len() as f64),
                }
            })
            .collect()
    }

    /// Mean and sample standard deviation (n - 1 in the denominator) of the values; the
    /// deviation is `None` for fewer than two values, both are `None` for none.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct MeanStd {
        pub n: usize,
        pub mean: Option<f64>,
        pub std: Option<f64>,
    }

    pub fn mean_std(values: &[f64]) -> MeanStd {
        let n = values.len();
        if n == 0 {
            return MeanStd {
                n,
                mean: None,
                std: None,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = (n >= 2).then(|| {
            let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
            (ss / (n - 1) as f64).sqrt()
        });
        MeanStd {
            n,
            mean: Some(mean),
            std,
        }
    }

    /// The first evaluation step whose success rate is at least `threshold` (`curve`: (step,
    /// success) in step order); `None` when no evaluation reached it.
    pub fn steps_to_success(curve: &[(u64, f64)], threshold: f64) -> Option<u64> {
        curve
            .iter()
            .find(|(_, s)| *s >= threshold - 1e-12)
            .map(|(step, _)| *step)
    }

    /// Success over the last `window` episodes after each episode (fewer at the start).
    pub fn running_success(successes: &[bool], window: usize) -> Vec<f64> {
        let window = window.max(1);
        let mut reached = 0usize;
        successes
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                reached += usize::from(s);
                if i >= window && successes[i - window] {
                    reached -= 1;
                }
                reached as f64 / (i + 1).min(window) as f64
            })
            .collect()
    }

    /// The element-wise mean of several series over the length of the shortest.
    pub fn mean_series(series: &[Vec<f64>]) -> Vec<f64> {
        let len = series.iter().map(Vec::len).min().unwrap_or(0);
        (0..len)
            .map(|i| series.iter().map(|s| s[i]).sum::<f64>() / series.len() as f64)
            .collect()
    }
}

#[cfg(feature = "train")]
mod with_training {
    use std::collections::BTreeMap;
    use std::fmt::Write as _;
    use std::path::{Path, PathBuf};
    use std::process::{Command, ExitCode, Stdio};
    use std::time::{Instant, SystemTime, UNIX_EPOCH};

    use prophet_policy::env::{Complexity, Env, EnvConfig, SceneSource};
    use prophet_policy::inference::Actor;
    use prophet_policy::{Environment, Outcome};
    use serde_json::{json, Value};

    use super::super::common::{print_json, CliError};
    use super::aggregate::{
        bin_success, mean_series, mean_std, running_success, steps_to_success, BinSuccess,
        EpisodeRange, MeanStd,
    };
    use super::{Experiment, ExperimentArgs};

    /// Seed offset of the held-out scenes of the complexity evaluation (not the trainer's
    /// training scenes, nor its held-out evaluation scenes).
    const COMPLEXITY_SEED_OFFSET: u64 = 2_000_003;
    /// Generated scenes per complexity level in that evaluation.
    const COMPLEXITY_SCENES: usize = 20;
    /// Success rate that counts as converged (Table 6's "training steps to 90 % success").
    const CONVERGED: f64 = 0.9;
    /// The training scene family of every run.
    const TRAINING_FAMILY: &str = "table_medium";

    /// One row of a table: a base algorithm with a set of modules.
    #[derive(Debug, Clone)]
    struct Variant {
        name: String,
        algo: &'static str,
        pac: bool,
        eds: bool,
        cor: bool,
        lambda2: Option<f64>,
        prophet_every: Option<u32>,
    }

    impl Variant {
        fn new(name: &str, algo: &'static str, pac: bool, eds: bool, cor: bool) -> Variant {
            Variant {
                name: name.to_string(),
                algo,
                pac,
                eds,
                cor,
                lambda2: None,
                prophet_every: None,
            }
        }
    }

    /// The budget of every run of one experiment.
    #[derive(Debug, Clone)]
    struct Budget {
        steps: u64,
        seeds: u64,
        warmup: u64,
        hidden: String,
        eval_every: u64,
        eval_episodes: usize,
        complexity_episodes: usize,
        demos: Option<u32>,
        /// `--prior`: (burn-in, residual alpha).
        prior: Option<(u64, f64)>,
        bins: Vec<EpisodeRange>,
    }

    impl Budget {
        fn of(args: &ExperimentArgs) -> Budget {
            let table5 = args.experiment == Experiment::Table5;
            let range = |first, last| EpisodeRange { first, last };
            let (steps, warmup, hidden, eval_every, eval_episodes, complexity_episodes, bins) =
                if args.quick {
                    (
                        5_000,
                        300,
                        "64,64",
                        500,
                        10,
                        20,
                        vec![range(1, 50), range(51, 100), range(101, 200)],
                    )
                } else {
                    (
                        if table5 { 300_000 } else { 30_000 },
                        1_000,
                        "256,256",
                        1_000,
                        20,
                        100,
                        vec![range(1, 500), range(501, 1000), range(1001, 2000)],
                    )
                };
            Budget {
                steps: args.steps.unwrap_or(steps),
                seeds: args.seeds.unwrap_or(if table5 { 1 } else { 3 }),
                warmup: args.warmup.unwrap_or(warmup),
                hidden: args.hidden.clone().unwrap_or_else(|| hidden.to_string()),
                eval_every: args.eval_every.unwrap_or(eval_every),
                eval_episodes: args.eval_episodes.unwrap_or(eval_episodes),
                complexity_episodes: args.complexity_episodes.unwrap_or(complexity_episodes),
                demos: args.demos,
                prior: args.prior.then_some((args.burn_in, args.residual_alpha)),
                bins,
            }
        }
    }

    /// What one training run gave.
    #[derive(Debug, Clone)]
    struct RunResult {
        variant: String,
        algo: String,
        seed: u64,
        steps: u64,
        episodes: u64,
        updates: u64,
        seconds: f64,
        /// CPU time of the training process (its summary's `cpu_seconds`), less sensitive
        /// than `seconds` to the other jobs of a shared machine.
        cpu_seconds: Option<f64>,
        final_eval_success: f64,
        /// Training episodes in order: reached the goal?
        successes: Vec<bool>,
        /// "Effective policy updates per thousand steps" as the trainer counts them (its
        /// summary's `policy_updates_per_1000_steps`: actor gradient steps of every set).
        utilisation: Option<f64>,
        /// (step, evaluation success, training success) of every evaluation.
        curve: Vec<(u64, f64, f64)>,
        /// Held-out success at low, medium, high complexity (ablations only).
        complexity: Option<[f64; 3]>,
        load_before: String,
        load_after: String,
    }

    pub fn run(args: &ExperimentArgs) -> Result<ExitCode, CliError> {
        let budget = Budget::of(args);
        if budget.seeds == 0 || budget.steps == 0 {
            return Err(CliError::bad_input(
                "bad_budget",
                "--seeds and --steps must be at least 1",
            ));
        }
        let variants = variants(args)?;
        let name = match args.experiment {
            Experiment::Table5 => "table5",
            Experiment::Table6 => "table6",
            Experiment::Lambda2 => "ablation_lambda2",
            Experiment::Nf => "ablation_nf",
        };
        let runs_dir = args
            .runs
            .clone()
            .unwrap_or_else(|| PathBuf::from("target/experiments").join(name));
        let exe = std::env::current_exe()
            .map_err(|e| CliError::no_answer("no_executable", e.to_string()))?;
        let io = |path: &Path, e: std::io::Error| {
            CliError::no_answer("output", format!("{}: {e}", path.display()))
        };
        std::fs::create_dir_all(&args.output).map_err(|e| io(&args.output, e))?;
        std::fs::create_dir_all(&runs_dir).map_err(|e| io(&runs_dir, e))?;

        let started = Instant::now();
        let load_start = load_average();
        let started_at = utc_now();
        let total = variants.len() as u64 * budget.seeds;
        let mut results = Vec::new();
        for variant in &variants {
            for seed in 0..budget.seeds {
                eprintln!(
                    "prophet experiment {name}: run {}/{total}: {} seed {seed}",
                    results.len() + 1,
                    variant.name
                );
                let dir = runs_dir.join(format!("{}-seed{seed}", file_name(&variant.name)));
                let mut result = train_once(&exe, variant, seed, &budget, &dir)?;
                if args.experiment != Experiment::Table5 {
                    result.complexity = Some(evaluate_complexity(&dir, seed, &budget)?);
                }
                eprintln!(
                    "prophet experiment {name}: {} seed {seed}: {} episodes, {:.0} s, final \
                     evaluation {:.0} %",
                    variant.name,
                    result.episodes,
                    result.seconds,
                    100.0 * result.final_eval_success
                );
                results.push(result);
            }
        }
        let context = Context {
            name,
            command: command_line(args),
            started_at,
            load_start,
            load_end: load_average(),
            wall_seconds: started.elapsed().as_secs_f64(),
            budget: budget.clone(),
            quick: args.quick,
            runs: results.len(),
        };

        let write = |file: &str, text: String| {
            let path = args.output.join(file);
            std::fs::write(&path, text).map_err(|e| io(&path, e))?;
            Ok::<String, CliError>(path.display().to_string())
        };
        let mut files = vec![
            write(&format!("{name}_runs.csv"), runs_csv(&results, &budget))?,
            write(&format!("{name}_curves.csv"), curves_csv(&results))?,
        ];
        let (table_md, table_csv) = match args.experiment {
            Experiment::Table5 => table5(&variants, &results, &context),
            _ => ablation_table(args.experiment, &variants, &results, &context),
        };
        files.push(write(&format!("{name}.md"), table_md)?);
        files.push(write(&format!("{name}.csv"), table_csv)?);
        let pngs = match args.experiment {
            Experiment::Table5 => plot_table5(&args.output, &variants, &results, &budget),
            _ => plot_ablation(&args.output, name, &variants, &results)
                .map(|p| vec![p])
                .map_err(|e| e.to_string()),
        };
        match pngs {
            Ok(p) => files.extend(p),
            Err(e) => tracing::warn!(error = %e, "no PNG learning curves"),
        }
        Ok(print_json(&json!({
            "experiment": name,
            "runs": results.len(),
            "seconds": (context.wall_seconds * 10.0).round() / 10.0,
            "load_start": context.load_start,
            "load_end": context.load_end,
            "files": files,
        })))
    }

    fn variants(args: &ExperimentArgs) -> Result<Vec<Variant>, CliError> {
        let full = |algo| Variant::new("PAC+EDS+COR", algo, true, true, true);
        Ok(match args.experiment {
            Experiment::Table5 => {
                let mut v = Vec::new();
                for algo in args.algos.split(',').map(str::trim) {
                    let algo: &'static str = match algo {
                        "ddpg" => "ddpg",
                        "td3" => "td3",
                        "sac" => "sac",
                        other => {
                            return Err(CliError::bad_input(
                                "unknown_algo",
                                format!("--algos: {other:?} is not ddpg, td3 or sac"),
                            ))
                        }
                    };
                    let upper = algo.to_uppercase();
                    v.push(Variant::new(&upper, algo, false, false, false));
                    v.push(Variant::new(
                        &format!("{upper}_PAC"),
                        algo,
                        true,
                        false,
                        false,
                    ));
                    v.push(Variant::new(
                        &format!("{upper}_EDS"),
                        algo,
                        false,
                        true,
                        false,
                    ));
                    v.push(Variant::new(
                        &format!("{upper}_COR"),
                        algo,
                        false,
                        false,
                        true,
                    ));
                    v.push(Variant::new(
                        &format!("{upper}_PEC"),
                        algo,
                        true,
                        true,
                        true,
                    ));
                }
                v
            }
            Experiment::Table6 => vec![
                full("td3"),
                Variant::new("EDS+COR", "td3", false, true, true),
                Variant::new("PAC+COR", "td3", true, false, true),
                Variant::new("PAC+EDS", "td3", true, true, false),
            ],
            Experiment::Lambda2 => [1.0, 0.0]
                .into_iter()
                .map(|l| Variant {
                    name: format!("PAC+EDS+COR, lambda2 = {l}"),
                    lambda2: Some(l),
                    ..full("td3")
                })
                .collect(),
            Experiment::Nf => [1, 2, 4]
                .into_iter()
                .map(|n| Variant {
                    name: format!("PAC+EDS+COR, n_f = {n}"),
                    prophet_every: Some(n),
                    ..full("td3")
                })
                .collect(),
        })
    }

    /// A variant's name as a folder name.
    fn file_name(name: &str) -> String {
        name.chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect::<String>()
            .to_lowercase()
    }

    /// The `prophet train` arguments of one run.
    fn train_args(variant: &Variant, seed: u64, budget: &Budget, dir: &Path) -> Vec<String> {
        let mut a: Vec<String> = [
            "train",
            "--algo",
            variant.algo,
            "--scenes",
            TRAINING_FAMILY,
            "--steps",
            &budget.steps.to_string(),
            "--seed",
            &seed.to_string(),
            "-o",
            &dir.display().to_string(),
            "--eval-every",
            &budget.eval_every.to_string(),
            "--eval-episodes",
            &budget.eval_episodes.to_string(),
            "--warmup",
            &budget.warmup.to_string(),
            "--hidden",
            &budget.hidden,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for (on, flag) in [
            (variant.pac, "--pac"),
            (variant.eds, "--eds"),
            (variant.cor, "--cor"),
        ] {
            if on {
                a.push(flag.to_string());
            }
        }
        if let Some(l) = variant.lambda2 {
            a.extend(["--lambda2".to_string(), l.to_string()]);
        }
        if let Some(n) = variant.prophet_every {
            a.extend(["--prophet-every".to_string(), n.to_string()]);
        }
        if let (Some(d), true) = (budget.demos, variant.pac || variant.eds) {
            a.extend(["--demos".to_string(), d.to_string()]);
        }
        if let Some((burn_in, alpha)) = budget.prior {
            a.extend([
                "--prior".to_string(),
                "--burn-in".to_string(),
                burn_in.to_string(),
                "--residual-alpha".to_string(),
                alpha.to_string(),
            ]);
        }
        a
    }

    fn train_once(
        exe: &Path,
        variant: &Variant,
        seed: u64,
        budget: &Budget,
        dir: &Path,
    ) -> Result<RunResult, CliError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::no_answer("output", format!("{}: {e}", dir.display())))?;
        let log_path = dir.join("train.log");
        let log = std::fs::File::create(&log_path)
            .map_err(|e| CliError::no_answer("output", format!("{}: {e}", log_path.display())))?;
        let args = train_args(variant, seed, budget, dir);
        let load_before = load_average();
        let out = Command::new(exe)
            .args(&args)
            .stdin(Stdio::null())
            .stderr(log)
            .output()
            .map_err(|e| CliError::no_answer("training_run_failed", e.to_string()))?;
        let load_after = load_average();
        let stdout = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            let tail: String = std::fs::read_to_string(&log_path)
                .unwrap_or_default()
                .lines()
                .rev()
                .take(5)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join("\n");
            return Err(CliError::no_answer(
                "training_run_failed",
                format!(
                    "`prophet {}` exited with {}: {} {}",
                    args.join(" "),
                    out.status,
                    stdout.trim(),
                    tail
                ),
            )
            .with_detail(json!({"log": log_path.display().to_string()})));
        }
        let summary: Value = serde_json::from_str(&stdout).map_err(|e| {
            CliError::no_answer(
                "training_summary",
                format!("`prophet train` printed no JSON summary ({e}): {stdout}"),
            )
        })?;
        std::fs::write(dir.join("summary.json"), stdout.as_bytes())
            .map_err(|e| CliError::no_answer("output", format!("{}: {e}", dir.display())))?;
        let number = |key: &str| summary[key].as_f64().unwrap_or(f64::NAN);
        let successes = read_episode_successes(dir)?;
        let curve = read_curve(&dir.join("curve.csv"))?;
        Ok(RunResult {
            variant: variant.name.clone(),
            algo: variant.algo.to_string(),
            seed,
            steps: summary["steps"].as_u64().unwrap_or(budget.steps),
            episodes: summary["episodes"]
                .as_u64()
                .unwrap_or(successes.len() as u64),
            updates: summary["updates"].as_u64().unwrap_or(0),
            seconds: number("seconds"),
            cpu_seconds: summary["cpu_seconds"].as_f64(),
            final_eval_success: summary["evaluation"]["success_rate"]
                .as_f64()
                .unwrap_or(f64::NAN),
            successes,
            utilisation: summary["policy_updates_per_1000_steps"].as_f64(),
            curve,
            complexity: None,
            load_before,
            load_after,
        })
    }

    /// Reads a CSV file with a header line into rows of named fields.
    fn read_csv(path: &Path) -> Result<Vec<BTreeMap<String, String>>, CliError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            CliError::no_answer("training_output", format!("{}: {e}", path.display()))
        })?;
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<String> = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        Ok(lines
            .map(|l| {
                header
                    .iter()
                    .cloned()
                    .zip(l.split(',').map(|s| s.trim().to_string()))
                    .collect()
            })
            .collect())
    }

    fn field_f64(row: &BTreeMap<String, String>, key: &str, path: &Path) -> Result<f64, CliError> {
        row.get(key)
            .and_then(|v| v.parse::<f64>().ok())
            .ok_or_else(|| {
                CliError::no_answer(
                    "training_output",
                    format!("{}: no number in column {key:?}", path.display()),
                )
            })
    }

    /// (step, evaluation success, training success) of every evaluation in `curve.csv`.
    fn read_curve(path: &Path) -> Result<Vec<(u64, f64, f64)>, CliError> {
        read_csv(path)?
            .iter()
            .map(|row| {
                Ok((
                    field_f64(row, "step", path)? as u64,
                    field_f64(row, "eval_success", path)?,
                    field_f64(row, "train_success", path)?,
                ))
            })
            .collect()
    }

    /// The training episodes of a run in order, whether each reached the goal without
    /// collision: the `success` column (1 or 0) of the run folder's `episodes.csv` (written by
    /// `prophet train`, one line per training episode in the order they ended).
    fn read_episode_successes(dir: &Path) -> Result<Vec<bool>, CliError> {
        let path = dir.join("episodes.csv");
        read_csv(&path)?
            .iter()
            .map(|row| Ok(field_f64(row, "success", &path)? > 0.5))
            .collect()
    }

    /// Deterministic success of the run's checkpoint (its original actor, backend-free) on
    /// held-out generated scenes of each obstacle complexity, in the environment it was trained
    /// in.
    fn evaluate_complexity(dir: &Path, seed: u64, budget: &Budget) -> Result<[f64; 3], CliError> {
        let (actor, manifest) =
            Actor::load(dir).map_err(|e| CliError::no_answer(e.kind(), e.to_string()))?;
        let trained_in = manifest.env.unwrap_or_default();
        let mut rates = [0.0; 3];
        for (rate, level) in rates.iter_mut().zip(Complexity::ALL) {
            let config = EnvConfig {
                scenes: SceneSource::complexity(
                    level,
                    seed.wrapping_add(COMPLEXITY_SEED_OFFSET),
                    COMPLEXITY_SCENES,
                ),
                ..trained_in.clone()
            };
            let mut env = Env::new(config, seed.wrapping_add(COMPLEXITY_SEED_OFFSET))
                .map_err(|e| CliError::no_answer(e.kind(), e.to_string()))?;
            let mut reached = 0usize;
            for _ in 0..budget.complexity_episodes {
                let mut obs = env.reset();
                loop {
                    let step = env.step(&actor.act(&obs));
                    match step.outcome {
                        Outcome::Running => obs = step.observation,
                        Outcome::Reached => {
                            reached += 1;
                            break;
                        }
                        Outcome::Collided | Outcome::TimeLimit => break,
                    }
                }
            }
            *rate = reached as f64 / budget.complexity_episodes.max(1) as f64;
        }
        Ok(rates)
    }

    // ---------------------------------------------------------------- tables

    /// What every table's header states.
    #[derive(Debug)]
    struct Context {
        name: &'static str,
        command: String,
        started_at: String,
        load_start: String,
        load_end: String,
        wall_seconds: f64,
        budget: Budget,
        quick: bool,
        runs: usize,
    }

    impl Context {
        fn header(&self, title: &str, out: &mut String) {
            let b = &self.budget;
            let _ = writeln!(out, "# {title}\n");
            let _ = writeln!(
                out,
                "Produced by `{}` (started {} UTC, {:.1} min wall clock for {} runs one at a \
                 time). Machine: 2 cores shared with other jobs; load average (1, 5, 15 min) \
                 at the start {} and at the end {}. Every number below is what these runs \
                 measured.\n",
                self.command,
                self.started_at,
                self.wall_seconds / 60.0,
                self.runs,
                self.load_start,
                self.load_end
            );
            let _ = writeln!(
                out,
                "Budget per run{}: {} environment steps, {} seeds from 0, hidden layers {}, {} \
                 warm-up steps of random actions, held-out evaluation every {} steps over {} \
                 deterministic episodes; training on 100 generated `{TRAINING_FAMILY}` scenes \
                 of the run's seed (the trainer's default).\n",
                if self.quick { " (`--quick`)" } else { "" },
                b.steps,
                b.seeds,
                b.hidden,
                b.warmup,
                b.eval_every,
                b.eval_episodes
            );
            if let Some((burn_in, alpha)) = b.prior {
                let _ = writeln!(
                    out,
                    "Every actor has the straight-line action prior (`--prior`, a departure \
                     from the paper: docs/paper-notes.md), {burn_in} critic updates before the \
                     first actor update, residual weight alpha = {alpha}.\n"
                );
            }
        }
    }

    /// "mean ± std" of fractions as percentages (std only with two or more values).
    fn percent_ms(m: MeanStd) -> String {
        match (m.mean, m.std) {
            (Some(mean), Some(std)) => format!("{:.1} ± {:.1}", 100.0 * mean, 100.0 * std),
            (Some(mean), None) => format!("{:.1}", 100.0 * mean),
            _ => "–".to_string(),
        }
    }

    fn plain_ms(m: MeanStd, digits: usize) -> String {
        match (m.mean, m.std) {
            (Some(mean), Some(std)) => format!("{mean:.digits$} ± {std:.digits$}"),
            (Some(mean), None) => format!("{mean:.digits$}"),
            _ => "–".to_string(),
        }
    }

    fn csv_opt(v: Option<f64>) -> String {
        v.map_or(String::new(), |v| format!("{v:.4}"))
    }

    /// The paper's Table 5 (success % over episodes 1-500, 501-1000, 1001-2000; training time,
    /// unit garbled in the text: "framing time (from)").
    const PAPER_TABLE5: [(&str, [f64; 4]); 15] = [
        ("DDPG", [6.73, 89.50, 97.22, 24.65]),
        ("DDPG_PAC", [81.77, 91.67, 98.31, 20.79]),
        ("DDPG_EDS", [32.67, 97.22, 97.71, 21.98]),
        ("DDPG_COR", [37.22, 99.00, 97.81, 23.36]),
        ("DDPG_PEC", [89.10, 91.08, 97.42, 20.30]),
        ("TD3", [0.00, 70.29, 97.02, 26.04]),
        ("TD3_PAC", [96.03, 95.44, 98.70, 21.58]),
        ("TD3_EDS", [22.57, 98.60, 98.41, 23.27]),
        ("TD3_COR", [15.84, 99.00, 98.31, 23.66]),
        ("TD3_PEC", [91.87, 96.43, 98.80, 21.29]),
        ("SAC", [3.96, 95.24, 97.32, 24.75]),
        ("SAC_PAC", [95.24, 97.02, 98.80, 20.30]),
        ("SAC_EDS", [40.99, 98.60, 97.12, 23.46]),
        ("SAC_COR", [30.10, 98.21, 97.81, 23.96]),
        ("SAC_PEC", [97.42, 96.62, 98.60, 19.80]),
    ];

    /// The paper's Table 6: success % at low, medium, high complexity, steps to 90 %, sample
    /// utilisation (times per thousand steps). The printed column order is garbled; read as
    /// low, medium, high, which the text's differences confirm (removing PAC: high -18 %,
    /// 87.12 - 69.30; removing COR: low -14 %, medium -23 %; removing EDS: utilisation -38 %,
    /// 45 -> 28). The full model's cells are garbled twice ("08 010/" / "96.01%", "04.05%" /
    /// "94.03%", "87 120/" / "07.12%"): read 98.01, 94.05, 87.12.
    const PAPER_TABLE6: [(&str, [f64; 5]); 4] = [
        ("PAC+EDS+COR", [98.01, 94.05, 87.12, 11_000.0, 45.0]),
        ("EDS+COR", [91.08, 82.17, 69.30, 17_820.0, 38.0]),
        ("PAC+COR", [94.05, 86.13, 74.25, 14_850.0, 28.0]),
        ("PAC+EDS", [84.15, 71.28, 57.42, 19_800.0, 41.0]),
    ];

    fn table5(variants: &[Variant], results: &[RunResult], ctx: &Context) -> (String, String) {
        let b = &ctx.budget;
        let mut md = String::new();
        ctx.header(
            "Table 5: DDPG, TD3 and SAC, plain and with PAC, EDS, COR and all three (PEC)",
            &mut md,
        );
        let labels: Vec<String> = b.bins.iter().map(EpisodeRange::label).collect();
        let _ =
            writeln!(
            md,
            "Success is the share of **training** episodes (exploring actions) that reached the \
             goal without collision, in the episode ranges {} (mean over seeds{}). A range the \
             run ended inside is over the episodes it had (the count is given); \"–\" means the \
             run ended before the range.{} Training time is the run's wall-clock time, and its \
             CPU time beside it (the machine is shared: wall time depends on the load; the \
             paper's unit is garbled, \"framing time (from)\"; its values are given as \
             printed).\n",
            labels.join(", "),
            if b.seeds > 1 { " ± standard deviation" } else { "" },
            if ctx.quick {
                " The quick ranges are the paper's 1-500, 501-1000, 1001-2000 scaled by 1/10; \
                 the paper's numbers beside them are for its full ranges."
            } else {
                ""
            }
        );
        let _ = write!(md, "| variant |");
        for l in &labels {
            let _ = write!(md, " ours {l} | paper |");
        }
        let _ = writeln!(
            md,
            " ours episodes | ours final eval | ours time (min) | ours CPU (min) | paper time |"
        );
        let _ = writeln!(
            md,
            "|---|{}---|---|---|---|---|",
            "---|---|".repeat(labels.len())
        );
        let mut csv = String::from("variant,algo,seeds");
        for l in &labels {
            let _ = write!(csv, ",success_{l}_mean,success_{l}_std,episodes_{l}");
        }
        csv.push_str(",episodes_mean,final_eval_mean,minutes_mean,minutes_std,cpu_minutes_mean,paper_1_500,paper_501_1000,paper_1001_2000,paper_time\n");
        for v in variants {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.name).collect();
            let bins: Vec<Vec<BinSuccess>> = runs
                .iter()
                .map(|r| bin_success(&r.successes, &b.bins))
                .collect();
            let paper = PAPER_TABLE5.iter().find(|(n, _)| *n == v.name).map(|p| p.1);
            let _ = write!(md, "| {} |", v.name);
            let _ = write!(csv, "{},{},{}", v.name, v.algo, runs.len());
            for (i, range) in b.bins.iter().enumerate() {
                let rates: Vec<f64> = bins.iter().filter_map(|bs| bs[i].rate).collect();
                let episodes_min = bins.iter().map(|bs| bs[i].episodes).min().unwrap_or(0);
                let m = mean_std(&rates);
                let width = range.last - range.first + 1;
                let partial = if episodes_min > 0 && episodes_min < width {
                    format!(" ({episodes_min} ep.)")
                } else {
                    String::new()
                };
                let _ = write!(
                    md,
                    " {}{partial} | {} |",
                    percent_ms(m),
                    paper.map_or("–".into(), |p| format!("{:.2}", p[i]))
                );
                let _ = write!(
                    csv,
                    ",{},{},{}",
                    csv_opt(m.mean),
                    csv_opt(m.std),
                    episodes_min
                );
            }
            let episodes = mean_std(&runs.iter().map(|r| r.episodes as f64).collect::<Vec<_>>());
            let eval = mean_std(
                &runs
                    .iter()
                    .map(|r| r.final_eval_success)
                    .collect::<Vec<_>>(),
            );
            let minutes = mean_std(&runs.iter().map(|r| r.seconds / 60.0).collect::<Vec<_>>());
            let cpu = mean_std(
                &runs
                    .iter()
                    .filter_map(|r| r.cpu_seconds.map(|s| s / 60.0))
                    .collect::<Vec<_>>(),
            );
            let _ = writeln!(
                md,
                " {} | {} | {} | {} | {} |",
                plain_ms(episodes, 0),
                percent_ms(eval),
                plain_ms(minutes, 2),
                plain_ms(cpu, 2),
                paper.map_or("–".into(), |p| format!("{:.2}", p[3]))
            );
            let _ = writeln!(
                csv,
                ",{},{},{},{},{},{}",
                csv_opt(episodes.mean),
                csv_opt(eval.mean),
                csv_opt(minutes.mean),
                csv_opt(minutes.std),
                csv_opt(cpu.mean),
                paper.map_or(",,,".into(), |p| format!(
                    "{},{},{},{}",
                    p[0], p[1], p[2], p[3]
                ))
            );
        }
        let _ = writeln!(
            md,
            "\n\"ours final eval\": the trainer's last held-out evaluation ({} deterministic \
             episodes on held-out `{TRAINING_FAMILY}` scenes). Per-run numbers: \
             `{}_runs.csv`; curves: `{}_curves.csv` and `{}_<algo>.png` (running training \
             success against the episode).",
            b.eval_episodes, ctx.name, ctx.name, ctx.name
        );
        (md, csv)
    }

    fn ablation_table(
        experiment: Experiment,
        variants: &[Variant],
        results: &[RunResult],
        ctx: &Context,
    ) -> (String, String) {
        let b = &ctx.budget;
        let mut md = String::new();
        let title = match experiment {
            Experiment::Table6 => "Table 6: ablation of PAC+EDS+COR (TD3)",
            Experiment::Lambda2 => "Ablation: PAC's auxiliary loss L2 (lambda2 = 1 against 0)",
            _ => "Ablation: the prophet's update period n_f (`--prophet-every`)",
        };
        ctx.header(title, &mut md);
        let _ = writeln!(
            md,
            "Base learner TD3 (the paper does not name Table 6's). Success: the trained policy \
             (the checkpoint's deterministic actor: with PAC the one `prophet train` \
             deployed, the better of original and prophet alone, ties to the original) on {} \
             episodes per level of held-out generated \
             scenes (20 scenes, seed + {COMPLEXITY_SEED_OFFSET}) of `table_low`, `table_medium`, \
             `table_high`. Steps to 90 %: the first held-out evaluation of the training run at \
             or above 90 % (mean over the seeds that reached it, their count given; \"not \
             reached\" within the budget otherwise). Sample utilisation: \"effective policy updates \
             per thousand steps\", read as the trainer counts them: actor gradient steps of every \
             set (the prophet's included) per thousand environment steps (its summary's \
             `policy_updates_per_1000_steps`; the paper does not define \"effective\"). Mean \
             ± sample standard deviation over {} seeds.\n",
            b.complexity_episodes, b.seeds
        );
        let paper_cols = experiment == Experiment::Table6;
        let _ = writeln!(
            md,
            "| variant | ours low | {}ours medium | {}ours high | {}ours steps to 90 % | {}ours \
             utilisation | {}ours final eval |",
            if paper_cols { "paper | " } else { "" },
            if paper_cols { "paper | " } else { "" },
            if paper_cols { "paper | " } else { "" },
            if paper_cols { "paper | " } else { "" },
            if paper_cols { "paper | " } else { "" },
        );
        let _ = writeln!(
            md,
            "|---|{}",
            if paper_cols {
                "---|".repeat(11)
            } else {
                "---|".repeat(6)
            }
        );
        let mut csv = String::from(
            "variant,algo,seeds,low_mean,low_std,medium_mean,medium_std,high_mean,high_std,\
             steps_to_90_mean,steps_to_90_std,seeds_reaching_90,utilisation_mean,\
             utilisation_std,final_eval_mean,paper_low,paper_medium,paper_high,paper_steps_to_90,\
             paper_utilisation\n",
        );
        for v in variants {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.name).collect();
            let paper = PAPER_TABLE6
                .iter()
                .find(|(n, _)| paper_cols && *n == v.name)
                .map(|p| p.1);
            let level = |i: usize| {
                mean_std(
                    &runs
                        .iter()
                        .filter_map(|r| r.complexity.map(|c| c[i]))
                        .collect::<Vec<_>>(),
                )
            };
            let reached: Vec<f64> = runs
                .iter()
                .filter_map(|r| {
                    let curve: Vec<(u64, f64)> = r.curve.iter().map(|p| (p.0, p.1)).collect();
                    steps_to_success(&curve, CONVERGED).map(|s| s as f64)
                })
                .collect();
            let steps90 = mean_std(&reached);
            let util = mean_std(
                &runs
                    .iter()
                    .filter_map(|r| r.utilisation)
                    .collect::<Vec<_>>(),
            );
            let eval = mean_std(
                &runs
                    .iter()
                    .map(|r| r.final_eval_success)
                    .collect::<Vec<_>>(),
            );
            let paper_cell = |i: usize, pct: bool| match paper {
                Some(p) if pct => format!(" {:.2} |", p[i]),
                Some(p) => format!(" {:.0} |", p[i]),
                None if paper_cols => " – |".to_string(),
                None => String::new(),
            };
            let steps_text = if reached.is_empty() {
                format!("not reached in {}", b.steps)
            } else {
                format!(
                    "{} ({}/{})",
                    plain_ms(steps90, 0),
                    reached.len(),
                    runs.len()
                )
            };
            let _ = writeln!(
                md,
                "| {} | {} |{} {} |{} {} |{} {} |{} {} |{} {} |",
                v.name,
                percent_ms(level(0)),
                paper_cell(0, true),
                percent_ms(level(1)),
                paper_cell(1, true),
                percent_ms(level(2)),
                paper_cell(2, true),
                steps_text,
                paper_cell(3, false),
                plain_ms(util, 0),
                paper_cell(4, false),
                percent_ms(eval),
            );
            let (l, m, h) = (level(0), level(1), level(2));
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                csv_escape(&v.name),
                v.algo,
                runs.len(),
                csv_opt(l.mean),
                csv_opt(l.std),
                csv_opt(m.mean),
                csv_opt(m.std),
                csv_opt(h.mean),
                csv_opt(h.std),
                csv_opt(steps90.mean),
                csv_opt(steps90.std),
                reached.len(),
                csv_opt(util.mean),
                csv_opt(util.std),
                csv_opt(eval.mean),
                paper.map_or(",,,,".into(), |p| format!(
                    "{},{},{},{},{}",
                    p[0], p[1], p[2], p[3], p[4]
                ))
            );
        }
        let _ = writeln!(
            md,
            "\n\"ours final eval\": the trainer's last held-out evaluation ({} deterministic \
             episodes, held-out `{TRAINING_FAMILY}` scenes). Per-run numbers: `{}_runs.csv`; \
             curves: `{}_curves.csv` and `{}.png` (held-out evaluation success against the \
             step, mean over seeds).",
            b.eval_episodes, ctx.name, ctx.name, ctx.name
        );
        (md, csv)
    }

    fn csv_escape(s: &str) -> String {
        if s.contains(',') {
            format!("\"{s}\"")
        } else {
            s.to_string()
        }
    }

    fn runs_csv(results: &[RunResult], budget: &Budget) -> String {
        let mut csv = String::from(
            "variant,algo,seed,steps,episodes,updates,seconds,cpu_seconds,steps_per_second,\
             final_eval_success",
        );
        for r in &budget.bins {
            let _ = write!(csv, ",success_{}", r.label());
        }
        csv.push_str(",low,medium,high,steps_to_90,utilisation,load_before,load_after\n");
        for r in results {
            let _ = write!(
                csv,
                "{},{},{},{},{},{},{:.2},{},{:.1},{:.4}",
                csv_escape(&r.variant),
                r.algo,
                r.seed,
                r.steps,
                r.episodes,
                r.updates,
                r.seconds,
                r.cpu_seconds.map_or(String::new(), |c| format!("{c:.2}")),
                r.steps as f64 / r.seconds,
                r.final_eval_success
            );
            for bin in bin_success(&r.successes, &budget.bins) {
                let _ = write!(csv, ",{}", csv_opt(bin.rate));
            }
            let curve: Vec<(u64, f64)> = r.curve.iter().map(|p| (p.0, p.1)).collect();
            let c = r.complexity.map(|c| c.map(Some)).unwrap_or([None; 3]);
            let _ = writeln!(
                csv,
                ",{},{},{},{},{},{},{}",
                csv_opt(c[0]),
                csv_opt(c[1]),
                csv_opt(c[2]),
                steps_to_success(&curve, CONVERGED).map_or(String::new(), |s| s.to_string()),
                r.utilisation.map_or(String::new(), |u| format!("{u:.1}")),
                r.load_before,
                r.load_after
            );
        }
        csv
    }

    fn curves_csv(results: &[RunResult]) -> String {
        let mut csv = String::from("variant,seed,step,eval_success,train_success\n");
        for r in results {
            for (step, eval, train) in &r.curve {
                let _ = writeln!(
                    csv,
                    "{},{},{step},{eval:.4},{train:.4}",
                    csv_escape(&r.variant),
                    r.seed
                );
            }
        }
        csv
    }

    // ---------------------------------------------------------------- plots

    const PALETTE: [plotters::style::RGBColor; 5] = [
        plotters::style::RGBColor(31, 119, 180),
        plotters::style::RGBColor(214, 39, 40),
        plotters::style::RGBColor(44, 160, 44),
        plotters::style::RGBColor(255, 127, 14),
        plotters::style::RGBColor(148, 103, 189),
    ];

    /// Lines of (x, success) on one chart, success in [0, 1].
    fn plot_lines(
        path: &Path,
        title: &str,
        x_desc: &str,
        lines: &[(String, Vec<(f64, f64)>)],
    ) -> Result<String, String> {
        use plotters::prelude::*;
        let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let max_x = lines
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.0))
            .fold(1.0f64, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..max_x, 0f64..1.0f64)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("success rate")
            .draw()
            .map_err(|x| e(&x))?;
        for (i, (label, points)) in lines.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
        Ok(path.display().to_string())
    }

    /// One PNG per base algorithm: running training success (window: a tenth of the first
    /// episode range) against the episode, mean over seeds, one line per variant.
    fn plot_table5(
        out: &Path,
        variants: &[Variant],
        results: &[RunResult],
        budget: &Budget,
    ) -> Result<Vec<String>, String> {
        let window = budget
            .bins
            .first()
            .map_or(50, |r| ((r.last - r.first + 1) / 10).max(5) as usize);
        let mut files = Vec::new();
        let mut algos: Vec<&str> = variants.iter().map(|v| v.algo).collect();
        algos.dedup();
        for algo in algos {
            let lines: Vec<(String, Vec<(f64, f64)>)> = variants
                .iter()
                .filter(|v| v.algo == algo)
                .map(|v| {
                    let series: Vec<Vec<f64>> = results
                        .iter()
                        .filter(|r| r.variant == v.name)
                        .map(|r| running_success(&r.successes, window))
                        .collect();
                    let mean = mean_series(&series);
                    (
                        v.name.clone(),
                        mean.iter()
                            .enumerate()
                            .map(|(i, s)| ((i + 1) as f64, *s))
                            .collect(),
                    )
                })
                .collect();
            files.push(plot_lines(
                &out.join(format!("table5_{algo}.png")),
                &format!(
                    "Table 5, {}: training success over the last {window} episodes",
                    algo.to_uppercase()
                ),
                "training episode",
                &lines,
            )?);
        }
        Ok(files)
    }

    /// Held-out evaluation success against the step, mean over seeds, one line per variant.
    fn plot_ablation(
        out: &Path,
        name: &str,
        variants: &[Variant],
        results: &[RunResult],
    ) -> Result<String, String> {
        let lines: Vec<(String, Vec<(f64, f64)>)> = variants
            .iter()
            .map(|v| {
                let runs: Vec<&RunResult> =
                    results.iter().filter(|r| r.variant == v.name).collect();
                let series: Vec<Vec<f64>> = runs
                    .iter()
                    .map(|r| r.curve.iter().map(|p| p.1).collect())
                    .collect();
                let steps: Vec<f64> = runs
                    .first()
                    .map(|r| r.curve.iter().map(|p| p.0 as f64).collect())
                    .unwrap_or_default();
                (
                    v.name.clone(),
                    steps.into_iter().zip(mean_series(&series)).collect(),
                )
            })
            .collect();
        plot_lines(
            &out.join(format!("{name}.png")),
            &format!("{name}: held-out evaluation success (table_medium), mean over seeds"),
            "environment steps",
            &lines,
        )
    }

    // ---------------------------------------------------------------- context

    /// The 1, 5 and 15 minute load averages, as `uptime` shows them.
    fn load_average() -> String {
        std::fs::read_to_string("/proc/loadavg")
            .ok()
            .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_else(|| "unknown".to_string())
    }

    /// The current UTC time as `YYYY-MM-DD HH:MM`.
    fn utc_now() -> String {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()) as i64;
        let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
        // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
        let z = days + 719_468;
        let era = z.div_euclid(146_097);
        let doe = z - era * 146_097;
        let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
        let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
        let mp = (5 * doy + 2) / 153;
        let day = doy - (153 * mp + 2) / 5 + 1;
        let month = if mp < 10 { mp + 3 } else { mp - 9 };
        let year = yoe + era * 400 + i64::from(month <= 2);
        format!(
            "{year:04}-{month:02}-{day:02} {:02}:{:02}",
            rem / 3_600,
            rem % 3_600 / 60
        )
    }

    /// The command as a person would type it again.
    fn command_line(args: &ExperimentArgs) -> String {
        let _ = args;
        let words: Vec<String> = std::env::args().skip(1).collect();
        format!("prophet {}", words.join(" "))
    }
}

#[cfg(test)]
mod tests {
    use super::aggregate::*;

    fn range(first: u64, last: u64) -> EpisodeRange {
        EpisodeRange { first, last }
    }

    #[test]
    fn bins_count_successes_within_inclusive_episode_ranges() {
        // Episodes 1..=7: 1 yes, 2 no, 3 yes, 4 yes, 5 no, 6 no, 7 yes.
        let s = [true, false, true, true, false, false, true];
        let bins = bin_success(&s, &[range(1, 2), range(3, 5), range(6, 10), range(11, 20)]);
        assert_eq!(
            bins[0],
            BinSuccess {
                episodes: 2,
                rate: Some(0.5)
            }
        );
        assert_eq!(bins[1].episodes, 3);
        assert!((bins[1].rate.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        // The run ended inside the third range: over the 2 episodes it had.
        assert_eq!(
            bins[2],
            BinSuccess {
                episodes: 2,
                rate: Some(0.5)
            }
        );
        // ... and before the fourth.
        assert_eq!(
            bins[3],
            BinSuccess {
                episodes: 0,
                rate: None
            }
        );
    }

    #[test]
    fn mean_and_sample_standard_deviation_match_hand_computed_values() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, squared deviations sum 32, sample variance 32 / 7.
        let m = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m.n, 8);
        assert!((m.mean.unwrap() - 5.0).abs() < 1e-12);
        assert!((m.std.unwrap() - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        // Three seeds: 0.8, 0.9, 1.0 -> mean 0.9, std 0.1.
        let m = mean_std(&[0.8, 0.9, 1.0]);
        assert!((m.mean.unwrap() - 0.9).abs() < 1e-12);
        assert!((m.std.unwrap() - 0.1).abs() < 1e-12);
        // One value has no deviation, none has no mean.
        assert_eq!(mean_std(&[3.0]).std, None);
        assert_eq!(mean_std(&[3.0]).mean, Some(3.0));
        assert_eq!(mean_std(&[]).mean, None);
    }

    #[test]
    fn steps_to_ninety_percent_is_the_first_evaluation_at_or_above_it() {
        let curve = [
            (500, 0.2),
            (1000, 0.85),
            (1500, 0.9),
            (2000, 0.8),
            (2500, 1.0),
        ];
        assert_eq!(steps_to_success(&curve, 0.9), Some(1500));
        assert_eq!(steps_to_success(&curve, 0.95), Some(2500));
        assert_eq!(steps_to_success(&curve[..2], 0.9), None);
        // 9 of 10 episodes, computed as a float, counts as 90 %.
        assert_eq!(steps_to_success(&[(7, 9.0 / 10.0)], 0.9), Some(7));
    }

    #[test]
    fn running_success_is_over_the_last_window_episodes() {
        let s = [true, false, true, true, false];
        let r = running_success(&s, 2);
        let expected = [1.0, 0.5, 0.5, 1.0, 0.5];
        for (got, want) in r.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{r:?}");
        }
        let r = running_success(&s, 10);
        assert!((r[4] - 3.0 / 5.0).abs() < 1e-12);
    }

    #[test]
    fn mean_series_averages_element_wise_over_the_shortest() {
        let m = mean_series(&[vec![0.0, 1.0, 1.0], vec![1.0, 0.0]]);
        assert_eq!(m, vec![0.5, 0.5]);
    }
}
