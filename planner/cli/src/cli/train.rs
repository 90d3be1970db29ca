//! `prophet train --algo ddpg|td3|sac --scenes FAMILY|FILES --steps N --seed S -o DIR`: trains a
//! policy in the arm environment and writes to DIR the checkpoint (`policy.safetensors`,
//! `policy.json`), the learning curve (`curve.csv`, `curve.png`) and prints a JSON summary.
//!
//! Training runs on libtorch and needs the `train` feature (`source scripts/libtorch.sh`, then
//! `cargo build --release -p prophet --features train`); without it the subcommand explains that
//! and exits 2, and the binary needs no libtorch.

use std::path::PathBuf;
#[cfg(not(feature = "train"))]
use std::process::ExitCode;

#[cfg(not(feature = "train"))]
use super::common::CliError;

/// Train a policy (needs the `train` feature).
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ddpg, td3 or sac.
    #[arg(long, default_value = "td3")]
    pub algo: String,
    /// A generated scene family (table_low, table_medium, table_high, shelf, bin, window) or
    /// scene files.
    #[arg(long, num_args = 1.., required = true)]
    pub scenes: Vec<String>,
    /// Environment steps.
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Seeds the networks, the exploration, the batches and the training scenes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if missing).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Evaluate every this many steps (and at the end) on held-out generated scenes.
    #[arg(long, default_value_t = 5_000)]
    pub eval_every: u64,
    /// Deterministic episodes per evaluation.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: usize,
    /// Steps of uniformly random actions before learning.
    #[arg(long, default_value_t = 1_000)]
    pub warmup: u64,
    /// Hidden layer widths of the actor and the critics, comma-separated.
    #[arg(long, default_value = "256,256")]
    pub hidden: String,
    /// libtorch threads (1 is fastest for these small networks on a shared machine).
    #[arg(long, default_value_t = 1)]
    pub threads: i32,
}

#[cfg(not(feature = "train"))]
pub fn run(_args: &TrainArgs) -> Result<ExitCode, CliError> {
    Err(CliError::bad_input(
        "train_feature_missing",
        "this prophet was built without training (libtorch); build it with \
         `source scripts/libtorch.sh && cargo build --release -p prophet --features train`",
    ))
}

#[cfg(feature = "train")]
pub use with_libtorch::run;

/// The training and evaluation environments of `--scenes`.
#[cfg(feature = "train")]
mod arm {
    use prophet_policy::env::{Env, EnvConfig, SceneSource};
    use prophet_policy::Environment;
    use prophet_safety::generate::Family;
    use serde_json::Value;

    use super::super::common::CliError;

    /// Generated training scenes per family.
    const TRAINING_SCENES: usize = 100;
    /// Generated held-out scenes per evaluation.
    const EVALUATION_SCENES: usize = 20;
    /// Offset of the held-out scenes' generator seed from the training seed.
    const HELD_OUT_SEED_OFFSET: u64 = 1_000_003;

    #[derive(Debug)]
    pub struct ArmEnvironments {
        training: EnvConfig,
        evaluation: EnvConfig,
        seed: u64,
    }

    impl ArmEnvironments {
        /// `--scenes FAMILY`: generated scenes of the family from the seed, evaluated on the
        /// family's scenes of another seed (held out). `--scenes FILE...`: the files, evaluated
        /// on the same files with other goal draws (no held-out set exists for given files).
        pub fn from_args(scenes: &[String], seed: u64) -> Result<ArmEnvironments, CliError> {
            let family = match scenes {
                [one] => Family::ALL.into_iter().find(|f| f.name() == one.as_str()),
                _ => None,
            };
            let (training, evaluation) = match family {
                Some(f) => {
                    let generated = |seed: u64, count: usize| SceneSource::Generated {
                        family: f.name().to_string(),
                        seed,
                        count,
                        max_clutter: None,
                    };
                    (
                        generated(seed, TRAINING_SCENES),
                        generated(seed.wrapping_add(HELD_OUT_SEED_OFFSET), EVALUATION_SCENES),
                    )
                }
                None => {
                    let files = SceneSource::Files {
                        paths: scenes.iter().map(Into::into).collect(),
                    };
                    (files.clone(), files)
                }
            };
            let arm = ArmEnvironments {
                training: EnvConfig {
                    scenes: training,
                    ..EnvConfig::default()
                },
                evaluation: EnvConfig {
                    scenes: evaluation,
                    ..EnvConfig::default()
                },
                seed,
            };
            // Build the evaluation environment once now, so that a bad scene fails before
            // training starts.
            let mut env = Env::new(arm.evaluation.clone(), arm.evaluation_seed())
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
            env.preload()
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
            Ok(arm)
        }

        fn evaluation_seed(&self) -> u64 {
            self.seed.wrapping_add(HELD_OUT_SEED_OFFSET)
        }

        pub fn training(&self) -> Result<Box<dyn Environment>, CliError> {
            Env::new(self.training.clone(), self.seed)
                .map(|e| Box::new(e) as Box<dyn Environment>)
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))
        }

        /// A fresh evaluation environment (every evaluation meets the same episodes).
        pub fn evaluation(&self) -> Box<dyn Environment> {
            Box::new(
                Env::new(self.evaluation.clone(), self.evaluation_seed())
                    .expect("the evaluation environment was built once at the start"),
            )
        }

        /// The training environment's configuration, for the checkpoint's manifest.
        pub fn config_json(&self) -> Value {
            serde_json::to_value(&self.training).expect("EnvConfig serialises")
        }
    }
}

#[cfg(feature = "train")]
mod with_libtorch {
    use std::process::ExitCode;
    use std::time::{Duration, Instant};

    use indicatif::{ProgressBar, ProgressStyle};
    use prophet_policy::algo::{build, Algo, ChaCha8Rng, LearnerSettings, SeedableRng};
    use prophet_policy::checkpoint::{learner_arrays, write_checkpoint, PolicyManifest};
    use prophet_policy::train::{plot_curve, train, write_curve_csv, Progress, TrainSettings};
    use serde_json::{json, Value};

    use super::super::common::{print_json, CliError};
    use super::TrainArgs;

    pub fn run(args: &TrainArgs) -> Result<ExitCode, CliError> {
        let algo: Algo = args
            .algo
            .parse()
            .map_err(|e: prophet_policy::algo::LearnerError| {
                CliError::bad_input(e.kind(), e.to_string())
            })?;
        let hidden = args
            .hidden
            .split(',')
            .map(|s| s.trim().parse::<usize>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| {
                CliError::bad_input(
                    "bad_hidden",
                    format!("--hidden {:?}: comma-separated layer widths", args.hidden),
                )
            })?;
        let learner_settings = LearnerSettings {
            hidden,
            ..LearnerSettings::default()
        };
        let train_settings = TrainSettings {
            steps: args.steps,
            warmup_steps: args.warmup,
            eval_every: args.eval_every,
            eval_episodes: args.eval_episodes,
            seed: args.seed,
            ..TrainSettings::default()
        };
        train_settings
            .validate()
            .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
        tch::set_num_threads(args.threads.max(1));

        let arm = super::arm::ArmEnvironments::from_args(&args.scenes, args.seed)?;
        let mut env = arm.training()?;
        let mut init_rng = ChaCha8Rng::seed_from_u64(args.seed);
        let mut learner = build(
            algo,
            env.observation_dim(),
            env.action_dim(),
            &learner_settings,
            &mut init_rng,
        )
        .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
        tracing::info!(
            %algo,
            steps = args.steps,
            seed = args.seed,
            observation_dim = env.observation_dim(),
            action_dim = env.action_dim(),
            "training"
        );

        let bar = ProgressBar::new(args.steps);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
                .expect("a valid progress template"),
        );
        let started = Instant::now();
        let mut last_eval: Option<f64> = None;
        let mut observe = |p: &Progress| {
            if let Some(e) = p.evaluation {
                last_eval = Some(e.success_rate());
                tracing::info!(
                    step = p.step,
                    episodes = p.episodes,
                    eval_success = e.success_rate(),
                    eval_return = e.mean_return,
                    train_success = p.train_success,
                    "evaluation"
                );
            }
            if p.step % 100 == 0 || p.evaluation.is_some() {
                bar.set_position(p.step);
                let eval = last_eval.map_or("-".to_owned(), |s| format!("{:.0} %", 100.0 * s));
                bar.set_message(format!(
                    "success {:.0} % (last {} episodes)  eval {eval}",
                    100.0 * p.train_success,
                    p.episodes.min(100)
                ));
            }
        };
        let mut make_eval_env = || arm.evaluation();
        let report = train(
            learner.as_mut(),
            env.as_mut(),
            &mut make_eval_env,
            &train_settings,
            &mut observe,
        )
        .map_err(|e| CliError::no_answer(e.kind(), e.to_string()))?;
        bar.finish();
        let elapsed = started.elapsed();

        let dir = &args.output;
        let manifest = PolicyManifest {
            observation_dim: learner.observation_dim(),
            action_dim: learner.action_dim(),
            hidden: learner.hidden().to_vec(),
            env: arm.config_json(),
            algo: algo.to_string(),
            seed: args.seed,
            steps: args.steps,
        };
        write_checkpoint(dir, &learner_arrays(learner.as_ref()), &manifest)
            .map_err(|e| CliError::no_answer(e.kind(), e.to_string()))?;
        write_curve_csv(&report.curve, &dir.join("curve.csv"))
            .map_err(|e| CliError::no_answer(e.kind(), e.to_string()))?;
        let title = format!("{algo}, seed {}", args.seed);
        let plot = match plot_curve(&report.curve, &title, &dir.join("curve.png")) {
            Ok(()) => Value::String(dir.join("curve.png").display().to_string()),
            Err(e) => {
                tracing::warn!(error = %e, "no PNG learning curve");
                Value::Null
            }
        };
        let e = report.final_evaluation;
        Ok(print_json(&json!({
            "algo": algo.to_string(),
            "seed": args.seed,
            "steps": args.steps,
            "episodes": report.episodes,
            "updates": report.updates,
            "seconds": round3(elapsed),
            "steps_per_second": (args.steps as f64 / elapsed.as_secs_f64()).round(),
            "evaluation": {
                "episodes": e.episodes,
                "reached": e.reached,
                "collided": e.collided,
                "success_rate": e.success_rate(),
                "mean_return": e.mean_return,
            },
            "checkpoint": dir.join(prophet_policy::checkpoint::WEIGHTS_FILE).display().to_string(),
            "curve_csv": dir.join("curve.csv").display().to_string(),
            "curve_png": plot,
        })))
    }

    fn round3(d: Duration) -> f64 {
        (d.as_secs_f64() * 1000.0).round() / 1000.0
    }
}
