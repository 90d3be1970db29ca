//! `prophet train --algo ddpg|td3|sac [--pac] [--eds] [--cor] --scenes FAMILY|FILES --steps N
//! --seed S -o DIR`: trains a policy in the arm environment and writes to DIR the checkpoint
//! (`policy.safetensors`, `policy.json`), the learning curve (`curve.csv`, `curve.png`), the
//! episode log (`episodes.csv`) and prints a JSON summary (the files' columns are documented in
//! `prophet_policy::train`).
//!
//! The paper's switches: `--pac` (prophet actor-critic; `--lambda2`, `--prophet-every`), `--eds`
//! (dual memory), `--cor` (COR reward; without it the sparse baseline). With `--pac` or `--eds`
//! the planner first makes `--demos N` expert demonstrations on the training scenes
//! (`prophet_planner::demonstrations`); their replays in the training environment seed EDS's
//! expert memory and initialise PAC's prophet (behaviour cloning and fitted returns).
//!
//! With `--pac` the evaluation policy is eq. 3 over both sets' deterministic actions; the
//! checkpoint's `actor.*` (what the planner runs) is the single actor, original or prophet,
//! with the higher success on a final evaluation of each alone (on the same held-out episodes),
//! and the summary says which.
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
    /// Output folder (created if missing); not needed with `--evaluate`.
    #[arg(short, long, required_unless_present = "evaluate")]
    pub output: Option<PathBuf>,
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
    /// PAC: the prophet actor-critic over the base learner.
    #[arg(long)]
    pub pac: bool,
    /// EDS: the dual memory (expert memory from the demonstrations, successful-trajectory
    /// filter, eq. 9 batches).
    #[arg(long)]
    pub eds: bool,
    /// COR: the paper's compound reward (without it: the sparse baseline).
    #[arg(long)]
    pub cor: bool,
    /// PAC's weight of the prophet auxiliary loss L2 (0: the ablation without it).
    #[arg(long, default_value_t = 1.0, requires = "pac")]
    pub lambda2: f64,
    /// PAC's n_f: the prophet set updates on every N-th update.
    #[arg(long, default_value_t = 2, requires = "pac")]
    pub prophet_every: u64,
    /// Expert demonstrations planned for PAC and EDS (0: none).
    #[arg(long, default_value_t = 20)]
    pub demos: usize,
    /// Behaviour-cloning steps of PAC's prophet actor on the demonstrations.
    #[arg(long, default_value_t = 10_000)]
    pub bc_steps: usize,
    /// Generated training scenes of the family (`--scenes FAMILY` only).
    #[arg(long, default_value_t = 100)]
    pub training_scenes: usize,
    /// Which goals the training and evaluation episodes draw from: `all`, or
    /// `without-straight-line` (only goals with no certified straight line from the start,
    /// the only ones the planner runs the policy on; evaluated on 10 times as many held-out
    /// scenes, since few goals qualify). The sweep reports both.
    #[arg(long, default_value = "all", value_parser = ["all", "without-straight-line"])]
    pub goals: String,
    /// The policy-alone sweep: the deployed actor (backend-free inference, no repair, no
    /// fallback) from the start to every feasible goal of this many generated scenes of the
    /// `--scenes` family (a seed of their own), after training; 0: none.
    #[arg(long, default_value_t = 0)]
    pub sweep: usize,
    /// Give every actor the fixed action prior `tanh(MLP(s) + P s)`, `P s` the joint offset
    /// to the nearest IK goal in step units (prophet_policy::prior; a departure from the paper).
    #[arg(long)]
    pub prior: bool,
    /// With `--prior`: critic updates before the first actor update.
    #[arg(long, default_value_t = 2_000)]
    pub burn_in: u64,
    /// With `--prior`: TD3+BC's alpha, the critic's weight against the residual's size.
    #[arg(long, default_value_t = 2.5)]
    pub residual_alpha: f64,
    /// Train nothing: run the sweep (`--sweep`, default 500 then) on the checkpoint folder DIR.
    #[arg(long, value_name = "DIR")]
    pub evaluate: Option<PathBuf>,
}

#[cfg(not(feature = "train"))]
pub fn run(_args: &TrainArgs) -> Result<ExitCode, CliError> {
    Err(train_feature_missing())
}

/// The error of every training subcommand (train, experiment) in a build without libtorch.
#[cfg(not(feature = "train"))]
pub fn train_feature_missing() -> CliError {
    CliError::bad_input(
        "train_feature_missing",
        "this prophet was built without training (libtorch); build it with \
         `source scripts/libtorch.sh && cargo build --release -p prophet --features train`",
    )
}

#[cfg(feature = "train")]
pub use with_libtorch::run;

/// The training and evaluation environments of `--scenes`.
#[cfg(feature = "train")]
mod arm {
    use prophet_policy::env::{Env, EnvConfig, GoalSet, SceneSource};
    use prophet_policy::reward::RewardSettings;
    use prophet_policy::robot_signature::RobotSignature;
    use prophet_policy::Environment;
    use prophet_safety::generate::Family;
    use serde_json::Value;

    use super::super::common::CliError;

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
        pub fn from_args(
            scenes: &[String],
            seed: u64,
            training_scenes: usize,
            reward: RewardSettings,
            goals: &str,
        ) -> Result<ArmEnvironments, CliError> {
            let goal_set = match goals {
                "without-straight-line" => GoalSet::WithoutStraightLine,
                _ => GoalSet::All,
            };
            let evaluation_scenes = match goal_set {
                GoalSet::All => EVALUATION_SCENES,
                _ => 10 * EVALUATION_SCENES,
            };
            if training_scenes == 0 {
                return Err(CliError::bad_input(
                    "bad_training_scenes",
                    "--training-scenes must be at least 1",
                ));
            }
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
                        generated(seed, training_scenes),
                        generated(seed.wrapping_add(HELD_OUT_SEED_OFFSET), evaluation_scenes),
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
                    reward,
                    goal_set,
                    ..EnvConfig::default()
                },
                evaluation: EnvConfig {
                    scenes: evaluation,
                    reward,
                    goal_set,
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
            self.training_env(self.seed)
                .map(|e| Box::new(e) as Box<dyn Environment>)
        }

        /// A training environment with its own seed (demonstration replays use one of their own,
        /// so that the training episodes do not depend on how many demonstrations there are).
        pub fn training_env(&self, seed: u64) -> Result<Env, CliError> {
            Env::new(self.training.clone(), seed)
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))
        }

        pub fn training_config(&self) -> &EnvConfig {
            &self.training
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

        /// The kinematics of the training scenes' robot (of the first scene), for the manifest.
        pub fn robot(&self) -> Result<RobotSignature, CliError> {
            let env = Env::new(self.training.clone(), self.seed)
                .map_err(|e| CliError::bad_input(e.kind(), e.to_string()))?;
            Ok(RobotSignature::of(env.scene().world.chain()))
        }
    }
}

#[cfg(feature = "train")]
mod with_libtorch {
    use std::process::ExitCode;
    use std::time::{Duration, Instant};

    use indicatif::{ProgressBar, ProgressStyle};
    use prophet_planner::demonstrations::{make_demonstrations, DemonstrationSettings};
    use prophet_policy::algo::imitation::{ImitationReport, ImitationSettings};
    use prophet_policy::algo::pac::{Pac, PacEvaluation, PacSettings};
    use prophet_policy::algo::{build, Algo, ChaCha8Rng, Learner, LearnerSettings, SeedableRng};
    use prophet_policy::checkpoint::{learner_arrays, write_checkpoint, PolicyManifest};
    use prophet_policy::eds::{DualMemory, EdsSettings};
    use prophet_policy::memory::{FifoBank, ReplayMemory, Transition};
    use prophet_policy::prior::ActionPrior;
    use prophet_policy::reward::{CorSettings, RewardSettings, SparseSettings};
    use prophet_policy::train::{
        evaluate, plot_curve, train_with, write_curve_csv, write_episodes_csv, Evaluation,
        MethodSettings, Progress, TrainSettings,
    };
    use serde_json::{json, Value};

    use super::super::common::{print_json, CliError};
    use super::TrainArgs;

    /// Seed offset of the environment that replays the demonstrations.
    const DEMO_REPLAY_SEED_OFFSET: u64 = 7_919;

    fn bad(kind: &str, e: impl std::fmt::Display) -> CliError {
        CliError::bad_input(kind, e.to_string())
    }

    fn failed(kind: &str, e: impl std::fmt::Display) -> CliError {
        CliError::no_answer(kind, e.to_string())
    }

    /// The method switches of the arguments, validated.
    fn method(args: &TrainArgs) -> Result<MethodSettings, CliError> {
        let method = MethodSettings {
            pac: args.pac.then(|| PacSettings {
                lambda2: args.lambda2,
                prophet_every: args.prophet_every,
                ..PacSettings::default()
            }),
            eds: args.eds.then(EdsSettings::default),
            cor: args.cor,
            demos: args.demos,
        };
        method.validate().map_err(|e| bad(e.kind(), &e))?;
        Ok(method)
    }

    /// What the demonstrations gave.
    struct Expert {
        /// Transitions of every replay that reached the goal, one list per demonstration.
        episodes: Vec<Vec<Transition>>,
        summary: Value,
    }

    fn demonstrations(
        arm: &super::arm::ArmEnvironments,
        count: usize,
        seed: u64,
    ) -> Result<Expert, CliError> {
        let started = Instant::now();
        let mut settings =
            DemonstrationSettings::for_env(arm.training_config()).map_err(|e| bad(e.kind(), &e))?;
        settings.count = count;
        if let prophet_planner::demonstrations::DemoScenes::Generated { max_scenes, .. } =
            &mut settings.scenes
        {
            // Up to twice as many scenes as demonstrations wanted (some give none), within the
            // training scenes.
            let available = match &arm.training_config().scenes {
                prophet_policy::env::SceneSource::Generated { count, .. } => *count,
                prophet_policy::env::SceneSource::Files { paths } => paths.len(),
            };
            *max_scenes = (2 * count).max(40).min(available);
        }
        let made = make_demonstrations(&settings).map_err(|e| failed(e.kind(), &e))?;
        let mut env = arm.training_env(seed.wrapping_add(DEMO_REPLAY_SEED_OFFSET))?;
        let replays = made
            .set
            .replay_all_in(&mut env)
            .map_err(|e| failed(e.kind(), &e))?;
        let reached: Vec<Vec<Transition>> = replays
            .into_iter()
            .filter(|r| r.reached())
            .map(|r| r.transitions)
            .collect();
        let transitions: usize = reached.iter().map(Vec::len).sum();
        tracing::info!(
            demonstrations = made.set.demonstrations.len(),
            reached_in_env = reached.len(),
            transitions,
            "expert demonstrations"
        );
        Ok(Expert {
            summary: json!({
                "wanted": count,
                "scenes_tried": made.attempts.len(),
                "made": made.set.demonstrations.len(),
                "reached_in_env": reached.len(),
                "transitions": transitions,
                "seconds": round3(started.elapsed()),
            }),
            episodes: reached,
        })
    }

    /// Offset of the sweep's generator seed from `--seed` (apart from the training and
    /// evaluation scenes).
    const SWEEP_SEED_OFFSET: u64 = 2_000_029;

    /// The policy-alone sweep of the checkpoint in `dir` (see `--sweep`).
    fn sweep(args: &TrainArgs, dir: &std::path::Path, scenes: usize) -> Result<Value, CliError> {
        use prophet_policy::env::{Env, SceneSource};
        use prophet_policy::inference::{Actor, Scratch};
        let family = match args.scenes.as_slice() {
            [one]
                if prophet_safety::generate::Family::ALL
                    .iter()
                    .any(|f| f.name() == one.as_str()) =>
            {
                one.clone()
            }
            _ => {
                return Err(CliError::bad_input(
                    "bad_sweep_scenes",
                    "the sweep needs --scenes FAMILY (generated scenes)",
                ))
            }
        };
        let (actor, manifest) = Actor::load(dir).map_err(|e| bad(e.kind(), &e))?;
        let mut config = manifest.env.unwrap_or_default();
        let seed = args.seed.wrapping_add(SWEEP_SEED_OFFSET);
        config.scenes = SceneSource::Generated {
            family: family.clone(),
            seed,
            count: scenes,
            max_clutter: None,
        };
        let started = Instant::now();
        let mut env = Env::new(config, seed).map_err(|e| bad(e.kind(), &e))?;
        let mut scratch = Scratch::default();
        let mut action = vec![0.0f32; actor.action_dim()];
        let mut act = |obs: &[f32]| {
            actor.act_with(obs, &mut action, &mut scratch);
            action.clone()
        };
        let result = prophet_policy::train::evaluate_every_goal(&mut env, &mut act)
            .map_err(|e| failed(e.kind(), &e))?;
        Ok(json!({
            "checkpoint": dir.display().to_string(),
            "family": family,
            "generator_seed": seed,
            "scenes": result.scenes,
            "scenes_without_feasible_goal": result.scenes_without_feasible_goal,
            "feasible_goals": result.goals,
            "reached": result.reached,
            "collided": result.collided,
            "time_limit": result.time_limit,
            "success_rate": result.success_rate(),
            "goals_without_straight_line": result.goals_without_straight_line,
            "reached_without_straight_line": result.reached_without_straight_line,
            "success_rate_without_straight_line": result.success_rate_without_straight_line(),
            "seconds": round3(started.elapsed()),
        }))
    }

    pub fn run(args: &TrainArgs) -> Result<ExitCode, CliError> {
        if let Some(dir) = &args.evaluate {
            let scenes = if args.sweep == 0 { 500 } else { args.sweep };
            return Ok(print_json(&json!({ "sweep": sweep(args, dir, scenes)? })));
        }
        let algo: Algo = args
            .algo
            .parse()
            .map_err(|e: prophet_policy::algo::LearnerError| bad(e.kind(), &e))?;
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
        let mut learner_settings = LearnerSettings {
            hidden,
            ..LearnerSettings::default()
        };
        learner_settings.validate().map_err(|e| bad(e.kind(), &e))?;
        let method = method(args)?;
        let train_settings = TrainSettings {
            steps: args.steps,
            warmup_steps: args.warmup,
            eval_every: args.eval_every,
            eval_episodes: args.eval_episodes,
            seed: args.seed,
            ..TrainSettings::default()
        };
        train_settings.validate().map_err(|e| bad(e.kind(), &e))?;
        tch::set_num_threads(args.threads.max(1));
        let variant = method.variant_name(algo.name());

        let reward = if method.cor {
            RewardSettings::Cor(CorSettings {
                terminal_discount: learner_settings.gamma,
                ..CorSettings::default()
            })
        } else {
            RewardSettings::Sparse(SparseSettings::default())
        };
        let arm = super::arm::ArmEnvironments::from_args(
            &args.scenes,
            args.seed,
            args.training_scenes,
            reward,
            &args.goals,
        )?;
        let mut env = arm.training()?;
        let (obs_dim, action_dim) = (env.observation_dim(), env.action_dim());
        if args.prior {
            let config = arm.training_config();
            learner_settings.action_prior = Some(ActionPrior::joint_offset(
                action_dim,
                config.observation.joint_offset_scale,
                &config.max_joint_step,
            ));
            learner_settings.actor_burn_in = args.burn_in;
            learner_settings.residual_alpha = args.residual_alpha;
            learner_settings.validate().map_err(|e| bad(e.kind(), &e))?;
        }
        let started = Instant::now();

        let expert = if method.wants_demonstrations() {
            Some(demonstrations(&arm, method.demos, args.seed)?)
        } else {
            None
        };
        let expert_episodes: &[Vec<Transition>] = expert.as_ref().map_or(&[], |e| &e.episodes);

        let mut init_rng = ChaCha8Rng::seed_from_u64(args.seed);
        let mut imitation: Option<ImitationReport> = None;
        let mut built = match &method.pac {
            Some(pac_settings) => {
                let mut p = Pac::new(
                    algo,
                    obs_dim,
                    action_dim,
                    &learner_settings,
                    pac_settings.clone(),
                    &mut init_rng,
                )
                .map_err(|e| bad(e.kind(), &e))?;
                if !expert_episodes.is_empty() {
                    let report = p
                        .initialise_prophet(
                            expert_episodes,
                            &ImitationSettings {
                                actor_steps: args.bc_steps,
                                ..ImitationSettings::default()
                            },
                            &mut init_rng,
                        )
                        .map_err(|e| failed(e.kind(), &e))?;
                    tracing::info!(?report, "prophet initialised from the demonstrations");
                    imitation = Some(report);
                }
                Built::Pac(Box::new(p))
            }
            None => Built::Plain(
                build(algo, obs_dim, action_dim, &learner_settings, &mut init_rng)
                    .map_err(|e| bad(e.kind(), &e))?,
            ),
        };
        let mut memory: Box<dyn ReplayMemory> = match &method.eds {
            Some(eds) => {
                let mut dual = DualMemory::new(eds).map_err(|e| bad(e.kind(), &e))?;
                for episode in expert_episodes {
                    dual.add_expert(episode).map_err(|e| failed(e.kind(), &e))?;
                }
                Box::new(dual)
            }
            None => Box::new(
                FifoBank::new(train_settings.memory_capacity).map_err(|e| bad(e.kind(), &e))?,
            ),
        };
        tracing::info!(
            %variant,
            steps = args.steps,
            seed = args.seed,
            observation_dim = obs_dim,
            action_dim = action_dim,
            "training"
        );

        let bar = ProgressBar::new(args.steps);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
                .expect("a valid progress template"),
        );
        let mut last_eval: Option<f64> = None;
        let mut observe = |p: &Progress| {
            if let Some(e) = p.evaluation {
                last_eval = Some(e.success_rate());
                tracing::info!(
                    step = p.step,
                    episodes = p.episodes,
                    eval_success = e.success_rate(),
                    eval_collided = e.collided,
                    eval_return = e.mean_return,
                    train_success = p.train_success,
                    "evaluation"
                );
            }
            if p.step.is_multiple_of(100) || p.evaluation.is_some() {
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
        let report = train_with(
            built.learner_mut(),
            env.as_mut(),
            &mut make_eval_env,
            &train_settings,
            memory.as_mut(),
            &mut observe,
        )
        .map_err(|e| failed(e.kind(), &e))?;
        bar.finish();
        let elapsed = started.elapsed();

        // The checkpoint's single actor: with PAC, the better of the two alone on the same
        // held-out episodes as the evaluations.
        let mut deployed = Value::Null;
        let mut use_prophet = false;
        if let Built::Pac(p) = &mut built {
            let mut alone = |evaluation: PacEvaluation| -> Evaluation {
                p.set_evaluation(evaluation);
                let mut eval_rng = ChaCha8Rng::seed_from_u64(args.seed);
                let mut eval_env = arm.evaluation();
                evaluate(
                    &**p,
                    eval_env.as_mut(),
                    train_settings.eval_episodes,
                    &mut eval_rng,
                )
            };
            let (original, prophet) = (
                alone(PacEvaluation::Original),
                alone(PacEvaluation::Prophet),
            );
            p.set_evaluation(PacEvaluation::Selected);
            use_prophet = prophet.reached > original.reached;
            deployed = json!({
                "actor": if use_prophet { "prophet" } else { "original" },
                "original_alone": evaluation_json(&original),
                "prophet_alone": evaluation_json(&prophet),
            });
        }
        let learner = built.learner_mut();
        let mut arrays = learner_arrays(&*learner);
        if use_prophet {
            arrays = promote_prophet(arrays);
        }

        let dir = args
            .output
            .as_ref()
            .expect("clap requires --output unless --evaluate");
        let manifest = PolicyManifest {
            observation_dim: learner.observation_dim(),
            action_dim: learner.action_dim(),
            hidden: learner.hidden().to_vec(),
            env: arm.config_json(),
            algo: variant.clone(),
            seed: args.seed,
            steps: args.steps,
            robot: Some(arm.robot()?),
        };
        write_checkpoint(dir, &arrays, &manifest).map_err(|e| failed(e.kind(), &e))?;
        write_curve_csv(&report.curve, &dir.join("curve.csv")).map_err(|e| failed(e.kind(), &e))?;
        write_episodes_csv(&report.episode_log, &dir.join("episodes.csv"))
            .map_err(|e| failed(e.kind(), &e))?;
        let title = format!("{variant}, seed {}", args.seed);
        let plot = match plot_curve(&report.curve, &title, &dir.join("curve.png")) {
            Ok(()) => Value::String(dir.join("curve.png").display().to_string()),
            Err(e) => {
                tracing::warn!(error = %e, "no PNG learning curve");
                Value::Null
            }
        };
        let sweep_result = if args.sweep > 0 {
            sweep(args, dir, args.sweep)?
        } else {
            Value::Null
        };
        Ok(print_json(&json!({
            "algo": algo.to_string(),
            "variant": variant,
            "method": {
                "pac": method.pac.is_some(),
                "eds": method.eds.is_some(),
                "cor": method.cor,
                "lambda2": method.pac.as_ref().map(|p| p.lambda2),
                "prophet_every": method.pac.as_ref().map(|p| p.prophet_every),
                "demos": method.demos,
            },
            "seed": args.seed,
            "steps": args.steps,
            "episodes": report.episodes,
            "updates": report.updates,
            "policy_updates": report.policy_updates,
            "policy_updates_per_1000_steps": report.policy_updates_per_1000_steps(args.steps),
            "steps_to_90": report.steps_to(0.9),
            "seconds": round3(elapsed),
            "cpu_seconds": cpu_seconds(),
            "steps_per_second": (args.steps as f64 / elapsed.as_secs_f64()).round(),
            "demonstrations": expert.as_ref().map(|e| e.summary.clone()),
            "prophet_initialisation": imitation.map(|r| json!({
                "transitions": r.transitions,
                "actor_loss_before": r.actor_loss_before,
                "actor_loss_after": r.actor_loss_after,
                "critic_loss_before": r.critic_loss_before,
                "critic_loss_after": r.critic_loss_after,
            })),
            "evaluation": evaluation_json(&report.final_evaluation),
            "deployed": deployed,
            "sweep": sweep_result,
            "checkpoint": dir.join(prophet_policy::checkpoint::WEIGHTS_FILE).display().to_string(),
            "curve_csv": dir.join("curve.csv").display().to_string(),
            "episodes_csv": dir.join("episodes.csv").display().to_string(),
            "curve_png": plot,
        })))
    }

    /// The learner: PAC kept as itself (its evaluation source is switched at the end), or a
    /// plain one.
    enum Built {
        Pac(Box<Pac>),
        Plain(Box<dyn Learner>),
    }

    impl Built {
        fn learner_mut(&mut self) -> &mut dyn Learner {
            match self {
                Built::Pac(p) => p.as_mut(),
                Built::Plain(l) => l.as_mut(),
            }
        }
    }

    fn evaluation_json(e: &Evaluation) -> Value {
        json!({
            "episodes": e.episodes,
            "reached": e.reached,
            "collided": e.collided,
            "success_rate": e.success_rate(),
            "mean_return": e.mean_return,
            "mean_length": e.mean_length,
        })
    }

    /// The checkpoint arrays with the prophet's actor as `actor.*` (the original's moves to
    /// `original.actor.*`).
    fn promote_prophet(
        arrays: Vec<prophet_policy::checkpoint::NamedArray>,
    ) -> Vec<prophet_policy::checkpoint::NamedArray> {
        arrays
            .into_iter()
            .map(|mut a| {
                if let Some(rest) = a.name.strip_prefix("prophet.actor.") {
                    a.name = format!("actor.{rest}");
                } else if a.name.starts_with("actor.") {
                    a.name = format!("original.{}", a.name);
                }
                a
            })
            .collect()
    }

    /// CPU time of this process so far (s): the sum over its threads of the time they ran
    /// (`/proc/self/task/*/schedstat`, nanoseconds); `null` where that is not readable.
    fn cpu_seconds() -> Value {
        let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
            return Value::Null;
        };
        let mut ns: u64 = 0;
        for task in tasks.flatten() {
            let Ok(text) = std::fs::read_to_string(task.path().join("schedstat")) else {
                return Value::Null;
            };
            match text
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok())
            {
                Some(v) => ns += v,
                None => return Value::Null,
            }
        }
        json!((ns as f64 / 1e6).round() / 1e3)
    }

    fn round3(d: Duration) -> f64 {
        (d.as_secs_f64() * 1000.0).round() / 1000.0
    }
}
