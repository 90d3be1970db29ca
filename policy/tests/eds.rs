//! EDS's data flow end to end on a toy environment: xGAIL's rollouts go to M_G, those that reach
//! the goal without collision move on to M_E, the generator learns from GAIL rewards of the
//! discriminator; checked against an independent log of everything the environment saw.

use std::cell::RefCell;
use std::rc::Rc;

use prophet_policy::eds::{
    gail_reward, Discriminator, EdsSettings, GailReward, Generator, XGail, XGailSettings,
};
use prophet_policy::memory::{Batch, FifoBank, Transition};
use prophet_policy::{Environment, Outcome, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One logged step: observation, action, reward, next observation, outcome.
type Logged = (Vec<f32>, Vec<f32>, f32, Vec<f32>, Outcome);

/// A point on a line: start 0, goal at x >= 1 (reached), wall at x <= -0.6 (collision), 12
/// steps at most; action `a` moves `0.25 a`. Observation `[x, t / 12]`.
#[derive(Debug)]
struct Line {
    x: f32,
    t: u32,
    log: Rc<RefCell<Vec<Logged>>>,
    last_obs: Vec<f32>,
}

impl Line {
    fn obs(&self) -> Vec<f32> {
        vec![self.x, self.t as f32 / 12.0]
    }
}

impl Environment for Line {
    fn observation_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self) -> Vec<f32> {
        self.x = 0.0;
        self.t = 0;
        self.last_obs = self.obs();
        self.last_obs.clone()
    }
    fn step(&mut self, action: &[f32]) -> Step {
        let a = action[0].clamp(-1.0, 1.0);
        self.x += 0.25 * a;
        self.t += 1;
        let outcome = if self.x >= 1.0 {
            Outcome::Reached
        } else if self.x <= -0.6 {
            Outcome::Collided
        } else if self.t >= 12 {
            Outcome::TimeLimit
        } else {
            Outcome::Running
        };
        let reward = -(1.0 - self.x).abs();
        let observation = self.obs();
        self.log.borrow_mut().push((
            self.last_obs.clone(),
            action.to_vec(),
            reward,
            observation.clone(),
            outcome,
        ));
        self.last_obs = observation.clone();
        Step {
            observation,
            reward,
            outcome,
        }
    }
}

/// Pushes right with probability `p`, left otherwise; keeps every batch it is updated with.
struct Scripted {
    rng: ChaCha8Rng,
    p: f64,
    updates: Vec<Batch>,
}

impl Generator for Scripted {
    fn act(&mut self, _obs: &[f32], action: &mut [f32]) {
        action[0] = if self.rng.random_bool(self.p) {
            1.0
        } else {
            -1.0
        };
    }
    fn update(&mut self, batch: &Batch) {
        self.updates.push(batch.clone());
    }
}

/// `D(s, a) = sigmoid(2 x + a)`; counts its updates and checks their labels' sources.
struct Fixed {
    updates: usize,
    expert_rows: usize,
}

fn d_of(obs: &[f32], action: &[f32]) -> f32 {
    1.0 / (1.0 + (-(2.0 * obs[0] + action[0])).exp())
}

impl Discriminator for Fixed {
    fn expert_probability(&self, batch: &Batch, out: &mut Vec<f32>) {
        out.clear();
        for i in 0..batch.len {
            out.push(d_of(
                &batch.obs[i * batch.obs_dim..(i + 1) * batch.obs_dim],
                &batch.action[i * batch.action_dim..(i + 1) * batch.action_dim],
            ));
        }
    }
    fn update(&mut self, expert: &Batch, generated: &Batch) -> f32 {
        self.updates += 1;
        self.expert_rows += expert.len;
        assert_eq!(expert.len, generated.len);
        0.25
    }
}

fn demonstration() -> Vec<Transition> {
    // Four steps right from 0 to 1, tagged by reward 100 so they can be told apart.
    (0..4)
        .map(|i| Transition {
            obs: vec![0.25 * i as f32, i as f32 / 12.0],
            action: vec![1.0],
            reward: 100.0,
            next_obs: vec![0.25 * (i + 1) as f32, (i + 1) as f32 / 12.0],
            terminated: i == 3,
            reached: i == 3,
        })
        .collect()
}

/// Splits the environment's log into episodes, independently of the library's recorder.
fn logged_episodes(log: &[Logged]) -> (Vec<Vec<Transition>>, Vec<Outcome>) {
    let mut episodes = Vec::new();
    let mut outcomes = Vec::new();
    let mut current = Vec::new();
    for (obs, action, reward, next_obs, outcome) in log {
        current.push(Transition {
            obs: obs.clone(),
            action: action.clone(),
            reward: *reward,
            next_obs: next_obs.clone(),
            terminated: matches!(outcome, Outcome::Reached | Outcome::Collided),
            reached: *outcome == Outcome::Reached,
        });
        if *outcome != Outcome::Running {
            episodes.push(std::mem::take(&mut current));
            outcomes.push(*outcome);
        }
    }
    (episodes, outcomes)
}

fn settings(rollout_steps: usize) -> EdsSettings {
    EdsSettings {
        generated_capacity: 10_000,
        xgail: XGailSettings {
            rollout_steps,
            discriminator_batch: 16,
            generator_batch: 8,
            generator_updates: 3,
            reward: GailReward::LogitDifference,
        },
        ..EdsSettings::default()
    }
}

#[test]
fn xgail_stores_every_rollout_in_mg_and_moves_exactly_the_successful_episodes_to_me() {
    let log = Rc::new(RefCell::new(Vec::new()));
    let mut env = Line {
        x: 0.0,
        t: 0,
        log: log.clone(),
        last_obs: vec![],
    };
    let mut generator = Scripted {
        rng: ChaCha8Rng::seed_from_u64(21),
        p: 0.7,
        updates: vec![],
    };
    let mut discriminator = Fixed {
        updates: 0,
        expert_rows: 0,
    };
    let mut expert = FifoBank::new(10_000).unwrap();
    for t in demonstration() {
        expert.push(t).unwrap();
    }
    // Rounds of 5 steps: episodes (up to 12 steps) run across rounds.
    let mut xgail = XGail::new(&settings(5)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut promoted = 0;
    let mut successes = 0;
    for _ in 0..40 {
        let report = xgail
            .round(
                &mut env,
                &mut discriminator,
                &mut generator,
                &mut expert,
                &mut rng,
            )
            .unwrap();
        assert_eq!(report.steps, 5);
        assert_eq!(report.generator_updates, 3);
        assert_eq!(report.discriminator_loss, Some(0.25));
        promoted += report.promoted;
        successes += report.successes;
    }

    let log = log.borrow();
    assert_eq!(log.len(), 200);
    // M_G: every step, in order.
    let generated: Vec<Transition> = xgail
        .generated()
        .iter()
        .map(|t| t.to_transition())
        .collect();
    let (episodes, outcomes) = logged_episodes(&log);
    let all: Vec<Transition> = episodes.iter().flatten().cloned().collect();
    assert_eq!(&generated[..all.len()], all.as_slice());
    assert_eq!(generated.len(), 200);

    // M_E: the demonstration, then every reached episode in order, nothing else.
    let mut reference = demonstration();
    let mut reached = 0;
    for (episode, outcome) in episodes.iter().zip(&outcomes) {
        if *outcome == Outcome::Reached {
            reference.extend(episode.iter().cloned());
            reached += 1;
        }
    }
    let held: Vec<Transition> = expert.iter().map(|t| t.to_transition()).collect();
    assert_eq!(held, reference);
    assert!(
        reached >= 3,
        "the script should reach the goal several times, got {reached}"
    );
    assert!(
        outcomes.iter().any(|o| *o != Outcome::Reached),
        "the script should also fail sometimes: {outcomes:?}"
    );
    assert_eq!(successes, reached);
    assert_eq!(promoted, reference.len() - 4);
    assert_eq!(xgail.promoted(), promoted as u64);
    // Promoted transitions keep the environment's reward, not a GAIL reward.
    for t in &held[4..] {
        assert_eq!(t.reward, -(1.0 - t.next_obs[0]).abs());
    }
    assert_eq!(discriminator.updates, 40);
    assert_eq!(discriminator.expert_rows, 40 * 16);
}

#[test]
fn the_generator_learns_from_the_gail_reward_of_each_generated_pair() {
    let log = Rc::new(RefCell::new(Vec::new()));
    let mut env = Line {
        x: 0.0,
        t: 0,
        log: log.clone(),
        last_obs: vec![],
    };
    let mut generator = Scripted {
        rng: ChaCha8Rng::seed_from_u64(5),
        p: 0.5,
        updates: vec![],
    };
    let mut discriminator = Fixed {
        updates: 0,
        expert_rows: 0,
    };
    let mut expert = FifoBank::new(100).unwrap();
    for t in demonstration() {
        expert.push(t).unwrap();
    }
    let mut xgail = XGail::new(&settings(30)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let report = xgail
        .round(
            &mut env,
            &mut discriminator,
            &mut generator,
            &mut expert,
            &mut rng,
        )
        .unwrap();
    assert_eq!(generator.updates.len(), 3);
    let mut sum = 0.0f64;
    for batch in &generator.updates {
        assert_eq!(batch.len, 8);
        for i in 0..batch.len {
            let row = batch.row(i).unwrap();
            let expected = gail_reward(GailReward::LogitDifference, d_of(row.obs, row.action));
            assert!((row.reward - expected).abs() < 1e-6, "row {i}");
            // The pair itself comes from M_G (the environment logged it).
            assert!(log
                .borrow()
                .iter()
                .any(|(o, a, ..)| o.as_slice() == row.obs && a.as_slice() == row.action));
            sum += f64::from(row.reward);
        }
    }
    let mean = (sum / 24.0) as f32;
    assert!((report.mean_gail_reward.unwrap() - mean).abs() < 1e-5);
}

#[test]
fn without_expert_data_the_discriminator_and_generator_wait() {
    let log = Rc::new(RefCell::new(Vec::new()));
    let mut env = Line {
        x: 0.0,
        t: 0,
        log,
        last_obs: vec![],
    };
    // Always left: every episode collides, nothing is promoted, M_E stays empty.
    let mut generator = Scripted {
        rng: ChaCha8Rng::seed_from_u64(0),
        p: 0.0,
        updates: vec![],
    };
    let mut discriminator = Fixed {
        updates: 0,
        expert_rows: 0,
    };
    let mut expert = FifoBank::new(100).unwrap();
    let mut xgail = XGail::new(&settings(10)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let report = xgail
        .round(
            &mut env,
            &mut discriminator,
            &mut generator,
            &mut expert,
            &mut rng,
        )
        .unwrap();
    // 0.25 per step left: collision at x = -0.75 after 3 steps; 10 steps = 3 episodes + 1 step.
    assert_eq!(report.episodes, 3);
    assert_eq!(report.successes, 0);
    assert_eq!(report.discriminator_loss, None);
    assert_eq!(report.generator_updates, 0);
    assert!(expert.is_empty());
    assert_eq!(xgail.generated().len(), 10);
    assert_eq!(discriminator.updates, 0);
}

#[test]
fn with_a_learning_discriminator_the_gail_reward_comes_to_favour_the_experts_actions() {
    use prophet_policy::eds::LogisticDiscriminator;
    let log = Rc::new(RefCell::new(Vec::new()));
    let mut env = Line {
        x: 0.0,
        t: 0,
        log,
        last_obs: vec![],
    };
    // Half right, half left: generated pairs carry both actions, the expert only +1.
    let mut generator = Scripted {
        rng: ChaCha8Rng::seed_from_u64(8),
        p: 0.5,
        updates: vec![],
    };
    let mut discriminator = LogisticDiscriminator::new(2, 1);
    let mut expert = FifoBank::new(10_000).unwrap();
    for t in demonstration() {
        expert.push(t).unwrap();
    }
    let mut xgail = XGail::new(&settings(20)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut losses = Vec::new();
    for _ in 0..100 {
        let report = xgail
            .round(
                &mut env,
                &mut discriminator,
                &mut generator,
                &mut expert,
                &mut rng,
            )
            .unwrap();
        losses.push(report.discriminator_loss.unwrap());
    }
    assert!((losses[0] - std::f32::consts::LN_2).abs() < 1e-6);
    let late = losses[90..].iter().sum::<f32>() / 10.0;
    assert!(late < losses[0] * 0.9, "{} -> {late}", losses[0]);
    let pair = |a: f32| {
        let mut b = Batch::new(2, 1);
        b.push_row(prophet_policy::memory::TransitionRef {
            obs: &[0.25, 1.0 / 12.0],
            action: &[a],
            reward: 0.0,
            next_obs: &[0.5, 2.0 / 12.0],
            terminated: false,
            reached: false,
        })
        .unwrap();
        let mut p = Vec::new();
        discriminator.expert_probability(&b, &mut p);
        gail_reward(GailReward::LogitDifference, p[0])
    };
    assert!(
        pair(1.0) > 0.0 && pair(-1.0) < 0.0,
        "{} {}",
        pair(1.0),
        pair(-1.0)
    );
}
