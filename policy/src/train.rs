//! The training loop (feature `train`): any [`Environment`], any [`Learner`], a FIFO replay
//! memory, periodic deterministic evaluation on a freshly built evaluation environment, and the
//! learning curve as CSV and PNG.
//!
//! One environment step, then (after `warmup_steps` of uniformly random actions) one gradient
//! update per step from a batch of the replay memory. Episodes end on termination (the
//! transition stored as terminal: no bootstrapping) or on truncation (stored as not terminal:
//! the learner bootstraps from the next observation).
//!
//! [`train`] uses a plain FIFO memory; [`train_with`] takes any [`ReplayMemory`], e.g. EDS's
//! dual memory (`--eds`: the batch split of eq. 9 at each environment step, the successful-
//! trajectory filter on each stored episode). [`MethodSettings`] names the paper's switches
//! (`--pac`, `--eds`, `--cor`, `--lambda2`, `--prophet-every`, `--demos`) as one validated value.
//!
//! # Outputs of `prophet train` (what an experiment runner reads)
//! - `curve.csv`, one line per evaluation ([`curve_csv`]): `step, episodes, updates,
//!   train_success, eval_success, eval_return, seconds` (`episodes` = training episodes ended
//!   by then, `train_success` over the last `success_window` of them).
//! - `episodes.csv`, one line per training episode in the order they ended ([`episodes_csv`]):
//!   `episode` (1-based index), `end_step` (the environment step that ended it), `length`,
//!   `outcome` (`reached`, `collided` or `time_limit`), `success` (1 when reached, else 0) and
//!   `return` (the undiscounted sum of its rewards). Success over episodes 1-500, 501-1000 and
//!   1001-2000 (the paper's Table 5) is the mean of `success` over those rows.
//! - The JSON summary (stdout) with, besides the final evaluation: `policy_updates` (actor
//!   gradient steps over every set, the prophet's included) and `policy_updates_per_1000_steps`
//!   (the paper's Table 6 "sample utilisation"), and `steps_to_90` (the first evaluation step
//!   whose evaluation success is at least 0.9; `null` when none was).

use std::collections::VecDeque;
use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::algo::pac::PacSettings;
use crate::algo::Learner;
use crate::eds::EdsSettings;
use crate::environment::{Environment, Outcome};
use crate::memory::{Batch, FifoBank, MemoryError, ReplayMemory, TransitionRef};

/// The paper's method switches: which of PAC, EDS and COR a run uses, and their numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MethodSettings {
    /// PAC (`--pac`): the prophet actor-critic over the base learner, with its settings
    /// (`--lambda2`, `--prophet-every`); `None` trains the base learner alone.
    pub pac: Option<PacSettings>,
    /// EDS (`--eds`): the dual memory with its settings; `None` uses one FIFO memory.
    pub eds: Option<EdsSettings>,
    /// COR (`--cor`); false pays the sparse baseline reward.
    pub cor: bool,
    /// Expert demonstrations to make (`--demos`, default 20, the paper's "a few"): they seed
    /// EDS's expert memory and initialise PAC's prophet. Used only with PAC or EDS; 0 makes
    /// none (EDS then starts with an empty expert memory, PAC with an uninitialised prophet).
    pub demos: usize,
}

impl Default for MethodSettings {
    fn default() -> Self {
        MethodSettings {
            pac: None,
            eds: None,
            cor: false,
            demos: 20,
        }
    }
}

impl MethodSettings {
    /// The variant's name in the paper's style: `td3`, `td3_pac`, `td3_eds`, `td3_cor`,
    /// `td3_pac_eds`, ..., and `td3_pec` for all three.
    pub fn variant_name(&self, algo: &str) -> String {
        let parts: Vec<&str> = [
            (self.pac.is_some(), "pac"),
            (self.eds.is_some(), "eds"),
            (self.cor, "cor"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect();
        match parts.len() {
            0 => algo.to_string(),
            3 => format!("{algo}_pec"),
            _ => format!("{algo}_{}", parts.join("_")),
        }
    }

    /// Demonstrations are made only for PAC or EDS.
    pub fn wants_demonstrations(&self) -> bool {
        self.demos > 0 && (self.pac.is_some() || self.eds.is_some())
    }

    pub fn validate(&self) -> Result<(), TrainError> {
        if let Some(pac) = &self.pac {
            pac.validate().map_err(|e| TrainError::Method {
                part: "pac",
                message: e.to_string(),
            })?;
        }
        if let Some(eds) = &self.eds {
            eds.validate().map_err(|e| TrainError::Method {
                part: "eds",
                message: e.to_string(),
            })?;
        }
        if self.demos > 10_000 {
            return Err(TrainError::InvalidSetting {
                name: "demos",
                reason: "at most 10,000 demonstrations",
            });
        }
        Ok(())
    }
}

/// How a training run goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainSettings {
    /// Environment steps in total.
    pub steps: u64,
    /// Mini-batch size (paper: N = 256).
    pub batch_size: usize,
    /// Steps of uniformly random actions before the learner acts and updates.
    pub warmup_steps: u64,
    /// Gradient updates per environment step once warm.
    pub updates_per_step: usize,
    /// Capacity of the FIFO replay memory.
    pub memory_capacity: usize,
    /// Evaluate every this many steps (and once at the end); 0 evaluates at the end only.
    pub eval_every: u64,
    /// Deterministic episodes per evaluation.
    pub eval_episodes: usize,
    /// The running training success rate is over this many last episodes.
    pub success_window: usize,
    /// Seeds the action noise, the warm-up actions and the batch draws.
    pub seed: u64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            steps: 100_000,
            batch_size: 256,
            warmup_steps: 1_000,
            updates_per_step: 1,
            memory_capacity: 1_000_000,
            eval_every: 5_000,
            eval_episodes: 20,
            success_window: 100,
            seed: 0,
        }
    }
}

impl TrainSettings {
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |name: &'static str, reason: &'static str| {
            Err(TrainError::InvalidSetting { name, reason })
        };
        if self.steps == 0 {
            return bad("steps", "must be at least 1");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be at least 1");
        }
        if self.memory_capacity == 0 {
            return bad("memory_capacity", "must be at least 1");
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be at least 1");
        }
        if self.success_window == 0 {
            return bad("success_window", "must be at least 1");
        }
        Ok(())
    }
}

/// Why a training run could not start or went wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    #[error("training setting {name}: {reason}")]
    InvalidSetting {
        name: &'static str,
        reason: &'static str,
    },
    #[error(
        "the environment has observation_dim {env_obs} / action_dim {env_action}, \
         the learner {learner_obs} / {learner_action}"
    )]
    DimensionMismatch {
        env_obs: usize,
        env_action: usize,
        learner_obs: usize,
        learner_action: usize,
    },
    #[error("replay memory: {0}")]
    Memory(#[from] MemoryError),
    #[error("{path}: {message}")]
    Output { path: String, message: String },
    #[error("{part}: {message}")]
    Method { part: &'static str, message: String },
}

impl TrainError {
    pub fn kind(&self) -> &'static str {
        match self {
            TrainError::InvalidSetting { .. } => "invalid_setting",
            TrainError::DimensionMismatch { .. } => "dimension_mismatch",
            TrainError::Memory(_) => "memory",
            TrainError::Output { .. } => "output",
            TrainError::Method { .. } => "invalid_method_setting",
        }
    }
}

/// The result of deterministic evaluation episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub episodes: usize,
    pub reached: usize,
    pub collided: usize,
    pub mean_return: f64,
    pub mean_length: f64,
}

impl Evaluation {
    pub fn success_rate(&self) -> f64 {
        self.reached as f64 / self.episodes.max(1) as f64
    }
}

/// One row of the learning curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub step: u64,
    pub episodes: u64,
    pub updates: u64,
    /// Success over the last `success_window` training episodes (0 before the first ends).
    pub train_success: f64,
    pub eval_success: f64,
    pub eval_return: f64,
    pub seconds: f64,
}

/// One training episode, in the order episodes ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// 1-based.
    pub episode: u64,
    /// The environment step that ended it.
    pub end_step: u64,
    pub length: u64,
    pub outcome: Outcome,
    /// Undiscounted sum of its rewards.
    pub episode_return: f64,
}

/// What the loop reports on every step (for progress bars and logs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub step: u64,
    pub episodes: u64,
    pub updates: u64,
    pub train_success: f64,
    /// The evaluation made on this step, if any.
    pub evaluation: Option<Evaluation>,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    pub curve: Vec<CurvePoint>,
    /// Every training episode that ended, in order.
    pub episode_log: Vec<EpisodeRecord>,
    pub episodes: u64,
    pub updates: u64,
    /// Actor gradient steps over every set (see [`crate::algo::UpdateStats::policy_updates`]).
    pub policy_updates: u64,
    pub seconds: f64,
    /// The last evaluation (at the final step).
    pub final_evaluation: Evaluation,
}

impl TrainReport {
    /// Policy updates per thousand environment steps (Table 6's sample utilisation).
    pub fn policy_updates_per_1000_steps(&self, steps: u64) -> f64 {
        self.policy_updates as f64 * 1000.0 / steps.max(1) as f64
    }

    /// The first evaluation step with an evaluation success of at least `level`.
    pub fn steps_to(&self, level: f64) -> Option<u64> {
        self.curve
            .iter()
            .find(|p| p.eval_success >= level)
            .map(|p| p.step)
    }
}

/// How one episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    /// Reached, Collided or TimeLimit.
    pub outcome: Outcome,
    /// The sum of the episode's rewards.
    pub total_return: f64,
    /// Its steps.
    pub length: u64,
}

/// Steps `env` from the observation `obs` (of a reset) with `act` until the episode ends.
pub fn run_episode(
    env: &mut dyn Environment,
    mut obs: Vec<f32>,
    act: &mut dyn FnMut(&[f32]) -> Vec<f32>,
) -> EpisodeEnd {
    let (mut total_return, mut length) = (0.0, 0u64);
    loop {
        let step = env.step(&act(&obs));
        total_return += f64::from(step.reward);
        length += 1;
        obs = step.observation;
        if step.outcome != Outcome::Running {
            return EpisodeEnd {
                outcome: step.outcome,
                total_return,
                length,
            };
        }
    }
}

/// Runs `episodes` deterministic episodes of `learner` in `env`.
pub fn evaluate(
    learner: &dyn Learner,
    env: &mut dyn Environment,
    episodes: usize,
    rng: &mut ChaCha8Rng,
) -> Evaluation {
    let (mut reached, mut collided, mut total_return, mut total_length) = (0, 0, 0.0, 0u64);
    for _ in 0..episodes {
        let obs = env.reset();
        let episode = run_episode(env, obs, &mut |o| learner.act(o, false, rng));
        total_return += episode.total_return;
        total_length += episode.length;
        match episode.outcome {
            Outcome::Reached => reached += 1,
            Outcome::Collided => collided += 1,
            Outcome::Running | Outcome::TimeLimit => {}
        }
    }
    Evaluation {
        episodes,
        reached,
        collided,
        mean_return: total_return / episodes.max(1) as f64,
        mean_length: total_length as f64 / episodes.max(1) as f64,
    }
}

/// Trains `learner` in `env` for `settings.steps` steps.
///
/// `make_eval_env` builds the evaluation environment afresh for each evaluation, so that every
/// evaluation meets the same held-out episodes. `observer` sees every step.
pub fn train(
    learner: &mut dyn Learner,
    env: &mut dyn Environment,
    make_eval_env: &mut dyn FnMut() -> Box<dyn Environment>,
    settings: &TrainSettings,
    observer: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    settings.validate()?;
    let mut memory = FifoBank::new(settings.memory_capacity)?;
    train_with(learner, env, make_eval_env, settings, &mut memory, observer)
}

/// [`train`] with a given replay memory (`settings.memory_capacity` is then unused): e.g.
/// EDS's [`DualMemory`](crate::eds::DualMemory), seeded with demonstrations beforehand.
pub fn train_with(
    learner: &mut dyn Learner,
    env: &mut dyn Environment,
    make_eval_env: &mut dyn FnMut() -> Box<dyn Environment>,
    settings: &TrainSettings,
    memory: &mut dyn ReplayMemory,
    observer: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    settings.validate()?;
    let (obs_dim, action_dim) = (env.observation_dim(), env.action_dim());
    if (obs_dim, action_dim) != (learner.observation_dim(), learner.action_dim()) {
        return Err(TrainError::DimensionMismatch {
            env_obs: obs_dim,
            env_action: action_dim,
            learner_obs: learner.observation_dim(),
            learner_action: learner.action_dim(),
        });
    }
    let started = Instant::now();
    // Separate streams, so that changing how often one is drawn leaves the others alone.
    let mut act_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    act_rng.set_stream(1);
    let mut batch_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    batch_rng.set_stream(2);
    let mut update_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    update_rng.set_stream(3);
    let mut eval_rng = ChaCha8Rng::seed_from_u64(settings.seed);
    eval_rng.set_stream(4);

    let mut batch = Batch::with_capacity(obs_dim, action_dim, settings.batch_size);
    let mut window: VecDeque<bool> = VecDeque::with_capacity(settings.success_window);
    let (mut episodes, mut updates, mut policy_updates) = (0u64, 0u64, 0u64);
    let mut episode_log = Vec::new();
    let (mut episode_return, mut episode_length) = (0.0f64, 0u64);
    let mut curve = Vec::new();
    let mut final_evaluation = None;
    let mut obs = env.reset();
    for step in 1..=settings.steps {
        let action: Vec<f32> = if step <= settings.warmup_steps {
            (0..action_dim)
                .map(|_| act_rng.random_range(-1.0f32..=1.0))
                .collect()
        } else {
            learner.act(&obs, true, &mut act_rng)
        };
        let result = env.step(&action);
        memory.store(
            TransitionRef {
                obs: &obs,
                action: &action,
                reward: result.reward,
                next_obs: &result.observation,
                terminated: result.outcome.terminated(),
                reached: result.outcome == Outcome::Reached,
            },
            result.outcome,
        )?;
        episode_return += f64::from(result.reward);
        episode_length += 1;
        if result.outcome.done() {
            episodes += 1;
            episode_log.push(EpisodeRecord {
                episode: episodes,
                end_step: step,
                length: episode_length,
                outcome: result.outcome,
                episode_return,
            });
            (episode_return, episode_length) = (0.0, 0);
            if window.len() == settings.success_window {
                window.pop_front();
            }
            window.push_back(result.outcome == Outcome::Reached);
            obs = env.reset();
        } else {
            obs = result.observation;
        }
        if step > settings.warmup_steps {
            for _ in 0..settings.updates_per_step {
                memory.draw(&mut batch_rng, step, settings.batch_size, &mut batch)?;
                let stats = learner.update(&batch, &mut update_rng);
                updates += 1;
                policy_updates += u64::from(stats.policy_updates);
            }
        }
        let train_success = if window.is_empty() {
            0.0
        } else {
            window.iter().filter(|&&s| s).count() as f64 / window.len() as f64
        };
        let due =
            step == settings.steps || (settings.eval_every > 0 && step % settings.eval_every == 0);
        let evaluation = due.then(|| {
            let mut eval_env = make_eval_env();
            evaluate(
                &*learner,
                eval_env.as_mut(),
                settings.eval_episodes,
                &mut eval_rng,
            )
        });
        if let Some(e) = evaluation {
            curve.push(CurvePoint {
                step,
                episodes,
                updates,
                train_success,
                eval_success: e.success_rate(),
                eval_return: e.mean_return,
                seconds: started.elapsed().as_secs_f64(),
            });
            final_evaluation = Some(e);
        }
        observer(&Progress {
            step,
            episodes,
            updates,
            train_success,
            evaluation,
        });
    }
    Ok(TrainReport {
        curve,
        episode_log,
        episodes,
        updates,
        policy_updates,
        seconds: started.elapsed().as_secs_f64(),
        final_evaluation: final_evaluation.expect("the last step evaluates"),
    })
}

/// A policy run alone on every feasible goal of every scene of an environment (see
/// [`evaluate_every_goal`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalSweep {
    pub scenes: usize,
    /// Scenes none of whose goals has a collision-free IK configuration (no feasible goal).
    pub scenes_without_feasible_goal: usize,
    /// Feasible goals: one deterministic episode each.
    pub goals: usize,
    pub reached: usize,
    pub collided: usize,
    pub time_limit: usize,
    /// Of `goals`, those with no certified straight line from the start
    /// ([`crate::env::LoadedScene::straight_line`]): the only ones the planner runs the policy on.
    #[serde(default)]
    pub goals_without_straight_line: usize,
    /// Of `reached`, those among `goals_without_straight_line`.
    #[serde(default)]
    pub reached_without_straight_line: usize,
}

impl GoalSweep {
    /// Reached without collision, over the feasible goals.
    pub fn success_rate(&self) -> f64 {
        self.reached as f64 / self.goals.max(1) as f64
    }

    /// Reached without collision, over the feasible goals with no certified straight line.
    pub fn success_rate_without_straight_line(&self) -> f64 {
        self.reached_without_straight_line as f64 / self.goals_without_straight_line.max(1) as f64
    }
}

/// Runs `act` alone (no repair, no fallback) from each scene's start to every feasible goal
/// (a goal with a collision-free IK configuration: the environment's usable goals) of every
/// scene of `env`, one episode each, in scene and goal order. Collision is the environment's
/// (each step's configuration), not the planner's certification of the segments between steps.
pub fn evaluate_every_goal(
    env: &mut crate::env::Env,
    act: &mut dyn FnMut(&[f32]) -> Vec<f32>,
) -> Result<GoalSweep, crate::env::EnvError> {
    use crate::env::{EnvError, SceneSource};
    let scenes = match &env.config().scenes {
        SceneSource::Files { paths } => paths.len(),
        SceneSource::Generated { count, .. } => *count,
    };
    let mut sweep = GoalSweep {
        scenes,
        ..GoalSweep::default()
    };
    for index in 0..scenes {
        match env.reset_to(index, 0) {
            Ok(_) => {}
            Err(EnvError::NoReachableGoal { .. }) => {
                sweep.scenes_without_feasible_goal += 1;
                continue;
            }
            Err(e) => return Err(e),
        }
        for goal in 0..env.scene().goals.len() {
            let obs = env.reset_to(index, goal)?;
            let hard = !env.scene().straight_line[goal];
            sweep.goals += 1;
            sweep.goals_without_straight_line += usize::from(hard);
            match run_episode(&mut *env, obs, act).outcome {
                Outcome::Reached => {
                    sweep.reached += 1;
                    sweep.reached_without_straight_line += usize::from(hard);
                }
                Outcome::Collided => sweep.collided += 1,
                Outcome::Running | Outcome::TimeLimit => sweep.time_limit += 1,
            }
        }
    }
    Ok(sweep)
}

/// The learning curve as CSV: a header line, then one line per evaluation.
pub fn curve_csv(curve: &[CurvePoint]) -> String {
    let mut out =
        String::from("step,episodes,updates,train_success,eval_success,eval_return,seconds\n");
    for p in curve {
        out.push_str(&format!(
            "{},{},{},{:.4},{:.4},{:.4},{:.3}\n",
            p.step,
            p.episodes,
            p.updates,
            p.train_success,
            p.eval_success,
            p.eval_return,
            p.seconds
        ));
    }
    out
}

/// The episode log as CSV (see the module doc): `episode,end_step,length,outcome,success,return`.
pub fn episodes_csv(log: &[EpisodeRecord]) -> String {
    let mut out = String::from("episode,end_step,length,outcome,success,return\n");
    for e in log {
        let outcome = match e.outcome {
            Outcome::Reached => "reached",
            Outcome::Collided => "collided",
            Outcome::TimeLimit => "time_limit",
            Outcome::Running => "running",
        };
        out.push_str(&format!(
            "{},{},{},{outcome},{},{:.4}\n",
            e.episode,
            e.end_step,
            e.length,
            u8::from(e.outcome == Outcome::Reached),
            e.episode_return
        ));
    }
    out
}

/// Writes [`episodes_csv`] to `path`.
pub fn write_episodes_csv(log: &[EpisodeRecord], path: &Path) -> Result<(), TrainError> {
    std::fs::write(path, episodes_csv(log)).map_err(|e| TrainError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Writes [`curve_csv`] to `path`.
pub fn write_curve_csv(curve: &[CurvePoint], path: &Path) -> Result<(), TrainError> {
    std::fs::write(path, curve_csv(curve)).map_err(|e| TrainError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Plots evaluation and training success against steps as a PNG (800 x 500).
///
/// Text needs a system sans-serif font (plotters' `ttf` backend, through fontconfig).
pub fn plot_curve(curve: &[CurvePoint], title: &str, path: &Path) -> Result<(), TrainError> {
    use plotters::prelude::*;
    let output = |e: &dyn std::fmt::Display| TrainError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| output(&e))?;
    let max_step = curve.iter().map(|p| p.step).max().unwrap_or(1).max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0u64..max_step, 0f64..1.0f64)
        .map_err(|e| output(&e))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("success rate")
        .draw()
        .map_err(|e| output(&e))?;
    let series = [
        (
            "evaluation success",
            BLUE,
            curve
                .iter()
                .map(|p| (p.step, p.eval_success))
                .collect::<Vec<_>>(),
        ),
        (
            "training success (window)",
            RED,
            curve.iter().map(|p| (p.step, p.train_success)).collect(),
        ),
    ];
    for (label, color, points) in series {
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(|e| output(&e))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| output(&e))?;
    root.present().map_err(|e| output(&e))?;
    Ok(())
}
