//! Dual-memory sampling, eq. 9 of the paper: at training step `t` a batch of `N` rows holds
//!
//! ```text
//! B_L = floor(N/2 + t/T_s),  B_E = N - B_L    while 0 <= t < N T_s / 2
//! B_L = N,                   B_E = 0          once t >= N T_s / 2
//! ```
//!
//! rows drawn from the exploration memory `M_L` and the expert memory `M_E`: half and half at
//! the start, one row fewer from `M_E` every `T_s` steps, none from step `N T_s / 2` on (the
//! "increasingly unbiased" sampling: in the end the learner learns from its own data only).
//!
//! # When a bank is short (not in the paper; our rule)
//! - `M_E` holds fewer transitions than `B_E`: `M_E` gives at most as many rows as it holds
//!   (`B_E' = min(B_E, |M_E|)`) and `M_L` the rest, so that a handful of expert transitions is
//!   not repeated dozens of times in one batch. In particular an empty `M_E` gives nothing and
//!   the whole batch comes from `M_L`.
//! - `M_L` is empty (before the learner's first transition): the whole batch comes from `M_E`.
//! - Both empty: [`MemoryError::EmptyBank`].
//!
//! Within a bank rows are drawn uniformly with replacement ([`FifoBank::sample_into`]); the
//! batch holds the `M_L` rows first, then the `M_E` rows.
//!
//! `t` is the caller's training step counter (environment steps, one update per step in the
//! paper's loop); it is passed in, not counted here, so a learner that updates every k steps
//! still follows the paper's schedule in environment steps.

use rand::{Rng, RngCore};

use super::filter::{Episode, EpisodeRecorder};
use super::{EdsError, EdsSettings};
use crate::environment::Outcome;
use crate::memory::{Batch, FifoBank, MemoryError, ReplayMemory, Transition, TransitionRef};

/// How many rows of a batch come from each memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DualSplit {
    /// Rows from the exploration memory `M_L` (`B_L`).
    pub exploration: usize,
    /// Rows from the expert memory `M_E` (`B_E`).
    pub expert: usize,
}

/// The split of eq. 9 for a batch of `batch` rows at step `step` with `decay_steps` = `T_s`
/// (exact integer arithmetic: `B_L = floor((N T_s + 2 t) / (2 T_s))`).
///
/// # Panics
/// If `decay_steps` is 0 (rejected by [`EdsSettings::validate`]).
pub fn dual_split(step: u64, batch: usize, decay_steps: u64) -> DualSplit {
    assert!(decay_steps > 0, "T_s must be at least 1");
    let (t, n, ts) = (u128::from(step), batch as u128, u128::from(decay_steps));
    if 2 * t >= n * ts {
        return DualSplit {
            exploration: batch,
            expert: 0,
        };
    }
    // 2t < N T_s, so B_L = floor(N/2 + t/T_s) < N.
    let exploration = ((n * ts + 2 * t) / (2 * ts)) as usize;
    DualSplit {
        exploration,
        expert: batch - exploration,
    }
}

/// The exploration memory `M_L` and the expert memory `M_E` of EDS, with the successful-
/// trajectory filter between them.
#[derive(Debug, Clone)]
pub struct DualMemory {
    exploration: FifoBank,
    expert: FifoBank,
    recorder: EpisodeRecorder,
    decay_steps: u64,
    filter_successes: bool,
    /// Transitions the filter copied to `M_E`.
    filtered: u64,
    /// Successful episodes the filter copied.
    filtered_episodes: u64,
}

impl DualMemory {
    /// Empty memories with the capacities and `T_s` of `settings`.
    pub fn new(settings: &EdsSettings) -> Result<Self, EdsError> {
        settings.validate()?;
        Ok(DualMemory {
            exploration: FifoBank::new(settings.exploration_capacity)?,
            expert: FifoBank::new(settings.expert_capacity)?,
            recorder: EpisodeRecorder::new(),
            decay_steps: settings.decay_steps,
            filter_successes: settings.filter_successes,
            filtered: 0,
            filtered_episodes: 0,
        })
    }

    /// `M_L`.
    pub fn exploration(&self) -> &FifoBank {
        &self.exploration
    }

    /// `M_E`.
    pub fn expert(&self) -> &FifoBank {
        &self.expert
    }

    /// `M_E`, to add to it (demonstrations, xGAIL's promoted rollouts).
    pub fn expert_mut(&mut self) -> &mut FifoBank {
        &mut self.expert
    }

    /// Transitions and episodes the successful-trajectory filter copied to `M_E` so far.
    pub fn filtered(&self) -> (u64, u64) {
        (self.filtered, self.filtered_episodes)
    }

    /// Adds expert transitions (a demonstration) to `M_E`.
    pub fn add_expert(&mut self, transitions: &[Transition]) -> Result<(), MemoryError> {
        for t in transitions {
            self.expert.push_ref(t.as_ref())?;
        }
        Ok(())
    }

    /// Stores one of the learner's transitions in `M_L`, with the outcome the environment
    /// reported for it. When `outcome` ends the episode, the episode is returned and, if it
    /// reached the goal without collision and the filter is on, copied to `M_E`.
    pub fn record(
        &mut self,
        transition: Transition,
        outcome: Outcome,
    ) -> Result<Option<Episode>, MemoryError> {
        self.exploration.push_ref(transition.as_ref())?;
        let Some(episode) = self.recorder.record(transition, outcome) else {
            return Ok(None);
        };
        if self.filter_successes && episode.is_successful() {
            for t in &episode.transitions {
                self.expert.push_ref(t.as_ref())?;
            }
            self.filtered += episode.transitions.len() as u64;
            self.filtered_episodes += 1;
        }
        Ok(Some(episode))
    }

    /// Drops the recorded part of the episode under way (the caller reset the environment before
    /// the episode ended); its transitions stay in `M_L`.
    pub fn abandon_episode(&mut self) {
        self.recorder.abandon();
    }

    /// The split this memory uses for a batch of `batch` rows at step `step`: eq. 9, then the
    /// short-bank rules of the module documentation.
    pub fn split(&self, step: u64, batch: usize) -> DualSplit {
        let planned = dual_split(step, batch, self.decay_steps);
        if self.exploration.is_empty() {
            let expert = if self.expert.is_empty() { 0 } else { batch };
            return DualSplit {
                exploration: batch - expert,
                expert,
            };
        }
        let expert = planned.expert.min(self.expert.len());
        DualSplit {
            exploration: batch - expert,
            expert,
        }
    }

    /// Replaces the batch's rows by `batch_size` rows drawn by [`DualMemory::split`] at `step`
    /// (the `M_L` rows first) and returns the split used.
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        step: u64,
        batch_size: usize,
        batch: &mut Batch,
    ) -> Result<DualSplit, MemoryError> {
        let split = self.split(step, batch_size);
        if split.exploration > 0 {
            self.exploration
                .sample_into(rng, split.exploration, batch)?;
        } else {
            // Nothing from M_L: start from an empty batch shaped like M_E's rows.
            self.expert.sample_into(rng, 0, batch)?;
            if split.expert == 0 && batch_size > 0 {
                return Err(MemoryError::EmptyBank {
                    requested: batch_size,
                });
            }
        }
        self.expert.sample_append_into(rng, split.expert, batch)?;
        Ok(split)
    }
}

impl ReplayMemory for DualMemory {
    fn store(
        &mut self,
        transition: TransitionRef<'_>,
        outcome: Outcome,
    ) -> Result<(), MemoryError> {
        self.record(transition.to_transition(), outcome).map(|_| ())
    }

    fn draw(
        &self,
        rng: &mut dyn RngCore,
        step: u64,
        n: usize,
        batch: &mut Batch,
    ) -> Result<(), MemoryError> {
        self.sample_into(rng, step, n, batch).map(|_| ())
    }

    fn stored(&self) -> usize {
        self.exploration.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Eq. 9 in floating point, straight from the paper.
    fn reference(t: u64, n: usize, ts: u64) -> (usize, usize) {
        let (t, nf, tsf) = (t as f64, n as f64, ts as f64);
        if t >= nf * tsf / 2.0 {
            (n, 0)
        } else {
            let bl = (nf / 2.0 + t / tsf).floor() as usize;
            (bl, n - bl)
        }
    }

    #[test]
    fn eq9_splits_a_batch_of_256_at_chosen_steps() {
        // N = 256, T_s = 3000: half and half at t = 0, one expert row fewer every 3000 steps,
        // the last expert row just before t = N T_s / 2 = 384,000.
        let cases = [
            (0, 128, 128),
            (1, 128, 128),
            (2999, 128, 128),
            (3000, 129, 127),
            (3001, 129, 127),
            (11_000, 131, 125),
            (381_000, 255, 1),
            (383_999, 255, 1),
            (384_000, 256, 0),
            (384_001, 256, 0),
            (10_000_000, 256, 0),
            (u64::MAX, 256, 0),
        ];
        for (t, bl, be) in cases {
            let s = dual_split(t, 256, 3000);
            assert_eq!((s.exploration, s.expert), (bl, be), "t = {t}");
        }
    }

    #[test]
    fn eq9_matches_the_papers_formula_for_odd_and_small_batches() {
        for n in [1usize, 2, 3, 7, 64, 255] {
            for ts in [1u64, 2, 7, 3000] {
                let end = n as u64 * ts / 2 + 2 * ts;
                for t in (0..end).chain([end * 3]) {
                    let s = dual_split(t, n, ts);
                    assert_eq!(
                        (s.exploration, s.expert),
                        reference(t, n, ts),
                        "N = {n}, T_s = {ts}, t = {t}"
                    );
                    assert_eq!(s.exploration + s.expert, n);
                }
            }
        }
    }

    #[test]
    fn the_expert_share_never_grows_with_the_step() {
        let mut last = usize::MAX;
        for t in (0..400_000).step_by(250) {
            let s = dual_split(t, 256, 3000);
            assert!(s.expert <= last, "t = {t}");
            last = s.expert;
        }
        assert_eq!(last, 0);
    }

    fn transition(tag: f32, outcome: Outcome) -> Transition {
        Transition {
            obs: vec![tag, 0.0],
            action: vec![0.0],
            reward: 0.0,
            next_obs: vec![tag, 1.0],
            terminated: outcome.terminated(),
            reached: outcome == Outcome::Reached,
        }
    }

    fn memory() -> DualMemory {
        DualMemory::new(&EdsSettings {
            exploration_capacity: 1000,
            expert_capacity: 1000,
            ..EdsSettings::default()
        })
        .unwrap()
    }

    /// Tags: exploration rows carry obs[0] = 1, expert rows obs[0] = 2.
    fn fill(mem: &mut DualMemory, exploration: usize, expert: usize) {
        for _ in 0..exploration {
            mem.record(transition(1.0, Outcome::Running), Outcome::Running)
                .unwrap();
        }
        let demo: Vec<Transition> = (0..expert)
            .map(|_| transition(2.0, Outcome::Running))
            .collect();
        mem.add_expert(&demo).unwrap();
    }

    fn tags(batch: &Batch) -> Vec<u8> {
        (0..batch.len).map(|i| batch.obs[i * 2] as u8).collect()
    }

    #[test]
    fn a_dual_batch_holds_eq9s_rows_from_each_memory_exploration_first() {
        let mut mem = memory();
        fill(&mut mem, 500, 500);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut batch = Batch::default();
        for (t, bl) in [
            (0u64, 128usize),
            (3000, 129),
            (383_999, 255),
            (384_000, 256),
        ] {
            let split = mem.sample_into(&mut rng, t, 256, &mut batch).unwrap();
            assert_eq!(split, dual_split(t, 256, 3000));
            let tags = tags(&batch);
            assert_eq!(tags.len(), 256);
            assert!(tags[..bl].iter().all(|&x| x == 1), "t = {t}");
            assert!(tags[bl..].iter().all(|&x| x == 2), "t = {t}");
        }
    }

    #[test]
    fn an_expert_memory_smaller_than_its_share_gives_what_it_holds_and_exploration_the_rest() {
        let mut mem = memory();
        fill(&mut mem, 500, 40);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut batch = Batch::default();
        let split = mem.sample_into(&mut rng, 0, 256, &mut batch).unwrap();
        assert_eq!(
            split,
            DualSplit {
                exploration: 216,
                expert: 40
            }
        );
        let tags = tags(&batch);
        assert_eq!(tags.iter().filter(|&&x| x == 2).count(), 40);
        assert_eq!(tags.len(), 256);
    }

    #[test]
    fn an_empty_expert_memory_leaves_the_whole_batch_to_exploration() {
        let mut mem = memory();
        fill(&mut mem, 10, 0);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut batch = Batch::default();
        let split = mem.sample_into(&mut rng, 0, 64, &mut batch).unwrap();
        assert_eq!(
            split,
            DualSplit {
                exploration: 64,
                expert: 0
            }
        );
        assert!(tags(&batch).iter().all(|&x| x == 1));
    }

    #[test]
    fn an_empty_exploration_memory_leaves_the_whole_batch_to_the_experts_and_both_empty_is_an_error(
    ) {
        let mut mem = memory();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut batch = Batch::default();
        assert_eq!(
            mem.sample_into(&mut rng, 0, 8, &mut batch).unwrap_err(),
            MemoryError::EmptyBank { requested: 8 }
        );
        fill(&mut mem, 0, 3);
        let split = mem.sample_into(&mut rng, 0, 8, &mut batch).unwrap();
        assert_eq!(
            split,
            DualSplit {
                exploration: 0,
                expert: 8
            }
        );
        assert_eq!(tags(&batch), vec![2; 8]);
        assert_eq!((batch.obs_dim, batch.action_dim), (2, 1));
    }

    #[test]
    fn the_same_seed_and_step_draw_the_same_dual_batch() {
        let mut mem = memory();
        for i in 0..300 {
            mem.record(transition(i as f32, Outcome::Running), Outcome::Running)
                .unwrap();
        }
        mem.add_expert(
            &(0..50)
                .map(|i| transition(1000.0 + i as f32, Outcome::Running))
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut batch = Batch::default();
            mem.sample_into(&mut rng, 5000, 100, &mut batch).unwrap();
            batch
        };
        assert_eq!(draw(9), draw(9));
        assert_ne!(draw(9), draw(10));
    }

    #[test]
    fn the_filter_copies_successful_episodes_to_the_expert_memory_and_nothing_else() {
        let mut mem = memory();
        // Episode A: 3 steps, reached. B: 2 steps, collided. C: 2 steps, time limit.
        // D: 1 step, reached.
        let script: [(f32, Outcome); 8] = [
            (10.0, Outcome::Running),
            (11.0, Outcome::Running),
            (12.0, Outcome::Reached),
            (20.0, Outcome::Running),
            (21.0, Outcome::Collided),
            (30.0, Outcome::Running),
            (31.0, Outcome::TimeLimit),
            (40.0, Outcome::Reached),
        ];
        let mut ended = 0;
        for (tag, o) in script {
            if mem.record(transition(tag, o), o).unwrap().is_some() {
                ended += 1;
            }
        }
        assert_eq!(ended, 4);
        assert_eq!(mem.exploration().len(), 8);
        let expert: Vec<f32> = mem.expert().iter().map(|t| t.obs[0]).collect();
        assert_eq!(expert, [10.0, 11.0, 12.0, 40.0]);
        assert_eq!(mem.filtered(), (4, 2));
    }

    #[test]
    fn with_the_filter_off_the_expert_memory_keeps_only_demonstrations() {
        let mut mem = DualMemory::new(&EdsSettings {
            filter_successes: false,
            ..EdsSettings::default()
        })
        .unwrap();
        mem.record(transition(1.0, Outcome::Reached), Outcome::Reached)
            .unwrap();
        assert!(mem.expert().is_empty());
        assert_eq!(mem.filtered(), (0, 0));
    }

    #[test]
    fn the_dual_memory_as_a_replay_memory_filters_and_splits_like_its_own_methods() {
        let mut via_trait = memory();
        let mut direct = memory();
        let script = [
            Outcome::Running,
            Outcome::Reached,
            Outcome::Running,
            Outcome::Collided,
        ];
        for (i, o) in script.into_iter().enumerate() {
            let t = transition(i as f32, o);
            ReplayMemory::store(&mut via_trait, t.as_ref(), o).unwrap();
            direct.record(t, o).unwrap();
        }
        assert_eq!(via_trait.stored(), 4);
        assert_eq!(via_trait.expert().len(), 2);
        let (mut a, mut b) = (Batch::default(), Batch::default());
        let m: &dyn ReplayMemory = &via_trait;
        m.draw(&mut ChaCha8Rng::seed_from_u64(8), 0, 16, &mut a)
            .unwrap();
        direct
            .sample_into(&mut ChaCha8Rng::seed_from_u64(8), 0, 16, &mut b)
            .unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len, 16);
    }

    #[test]
    fn an_abandoned_episode_is_not_filtered_with_the_next_one() {
        let mut mem = memory();
        mem.record(transition(1.0, Outcome::Running), Outcome::Running)
            .unwrap();
        mem.abandon_episode();
        mem.record(transition(2.0, Outcome::Reached), Outcome::Reached)
            .unwrap();
        let expert: Vec<f32> = mem.expert().iter().map(|t| t.obs[0]).collect();
        assert_eq!(expert, [2.0]);
        assert_eq!(mem.exploration().len(), 2);
    }
}
