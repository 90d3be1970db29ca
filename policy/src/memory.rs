//! Replay memory: FIFO transition banks and the flat mini-batches the learners read.
//!
//! A [`FifoBank`] keeps the newest `capacity` transitions in flat, row-major ring storage
//! (one `Vec<f32>` per field), so sampling copies contiguous rows and never allocates once the
//! bank is full. The dimensions of observations and actions are fixed by the first pushed
//! transition; later transitions must match them.
//!
//! A [`Batch`] holds `len` rows of every field as flat row-major `Vec<f32>`s (`obs` is
//! `len * obs_dim` long, row `i` at `obs[i * obs_dim..(i + 1) * obs_dim]`), with `terminated`
//! and `reached` as 0.0 / 1.0 so that they enter the learners' tensors directly. A batch can be
//! drawn from two banks (EDS, eq. 9 of the paper): [`FifoBank::sample_into`] replaces the
//! batch's rows, [`FifoBank::sample_append_into`] adds rows after the ones already there.
//!
//! Sampling is uniform **with replacement**: each row is an independent uniform draw of an index
//! in `0..len`, from the caller's seeded generator, so the same seed and the same bank give the
//! same batch. With replacement keeps a draw O(n) and lets a bank smaller than the batch (early in
//! training, or a small expert memory) still fill it.

use rand::{Rng, RngCore};

use crate::environment::Outcome;

/// One environment transition, as the learners and the memories exchange it.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Observation before the action (normalised, as the environment returns it).
    pub obs: Vec<f32>,
    /// The executed action, each component in `[-1, 1]`.
    pub action: Vec<f32>,
    pub reward: f32,
    /// Observation after the action.
    pub next_obs: Vec<f32>,
    /// The episode ended in the task's own terms (goal reached or collision): no bootstrapping
    /// from `next_obs`. A time-limit truncation is *not* terminated.
    pub terminated: bool,
    /// The TCP reached the goal on this step (`d_t = 1` of the paper; masks PAC's L2).
    pub reached: bool,
}

impl Transition {
    /// The transition's fields, borrowed.
    pub fn as_ref(&self) -> TransitionRef<'_> {
        TransitionRef {
            obs: &self.obs,
            action: &self.action,
            reward: self.reward,
            next_obs: &self.next_obs,
            terminated: self.terminated,
            reached: self.reached,
        }
    }
}

/// What a training loop needs of its replay memory, so that it can switch between the plain
/// [`FifoBank`] and EDS's [`DualMemory`](crate::eds::DualMemory) (`--eds`) without knowing
/// which it holds.
pub trait ReplayMemory: std::fmt::Debug {
    /// Stores one of the learner's transitions with the outcome the environment reported for
    /// it (the dual memory uses the outcome to find the episode's end for its filter).
    fn store(&mut self, transition: TransitionRef<'_>, outcome: Outcome)
        -> Result<(), MemoryError>;
    /// Replaces the batch's rows by `n` rows for training step `step` (environment steps so
    /// far; the plain bank ignores it, the dual memory splits by eq. 9).
    fn draw(
        &self,
        rng: &mut dyn RngCore,
        step: u64,
        n: usize,
        batch: &mut Batch,
    ) -> Result<(), MemoryError>;
    /// Transitions of the learner's own held (`M_L` for the dual memory).
    fn stored(&self) -> usize;
}

impl ReplayMemory for FifoBank {
    fn store(
        &mut self,
        transition: TransitionRef<'_>,
        _outcome: Outcome,
    ) -> Result<(), MemoryError> {
        self.push_ref(transition)
    }

    fn draw(
        &self,
        rng: &mut dyn RngCore,
        _step: u64,
        n: usize,
        batch: &mut Batch,
    ) -> Result<(), MemoryError> {
        self.sample_into(rng, n, batch)
    }

    fn stored(&self) -> usize {
        self.len
    }
}

/// A transition borrowed from a bank's storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionRef<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub reached: bool,
}

impl TransitionRef<'_> {
    pub fn to_transition(&self) -> Transition {
        Transition {
            obs: self.obs.to_vec(),
            action: self.action.to_vec(),
            reward: self.reward,
            next_obs: self.next_obs.to_vec(),
            terminated: self.terminated,
            reached: self.reached,
        }
    }
}

/// Why a memory operation could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MemoryError {
    #[error("a replay bank needs a capacity of at least one transition")]
    ZeroCapacity,
    #[error("{field} has {found} components, the bank holds {expected}")]
    DimensionMismatch {
        field: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{field} component {index} is not finite ({value})")]
    NonFinite {
        field: &'static str,
        index: usize,
        value: f32,
    },
    #[error("cannot sample {requested} transitions from an empty bank")]
    EmptyBank { requested: usize },
    #[error(
        "the batch holds rows of obs_dim {batch_obs_dim} / action_dim {batch_action_dim}, \
         the bank obs_dim {bank_obs_dim} / action_dim {bank_action_dim}"
    )]
    BatchDimensionMismatch {
        batch_obs_dim: usize,
        batch_action_dim: usize,
        bank_obs_dim: usize,
        bank_action_dim: usize,
    },
}

impl MemoryError {
    /// A stable machine-readable name of the error's kind.
    pub fn kind(&self) -> &'static str {
        match self {
            MemoryError::ZeroCapacity => "zero_capacity",
            MemoryError::DimensionMismatch { .. } => "dimension_mismatch",
            MemoryError::NonFinite { .. } => "non_finite",
            MemoryError::EmptyBank { .. } => "empty_bank",
            MemoryError::BatchDimensionMismatch { .. } => "batch_dimension_mismatch",
        }
    }
}

/// A mini-batch of transitions as flat row-major arrays.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// `len * obs_dim` values.
    pub obs: Vec<f32>,
    /// `len * action_dim` values.
    pub action: Vec<f32>,
    /// `len` values.
    pub reward: Vec<f32>,
    /// `len * obs_dim` values.
    pub next_obs: Vec<f32>,
    /// `len` values, 1.0 where the transition terminated (reached or collided), else 0.0.
    pub terminated: Vec<f32>,
    /// `len` values, 1.0 where the TCP reached the goal (`d_t`), else 0.0.
    pub reached: Vec<f32>,
    /// Number of rows.
    pub len: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
}

impl Batch {
    /// An empty batch for rows of the given dimensions.
    pub fn new(obs_dim: usize, action_dim: usize) -> Self {
        Batch {
            obs_dim,
            action_dim,
            ..Batch::default()
        }
    }

    /// An empty batch with room for `rows` rows without reallocating.
    pub fn with_capacity(obs_dim: usize, action_dim: usize, rows: usize) -> Self {
        Batch {
            obs: Vec::with_capacity(rows * obs_dim),
            action: Vec::with_capacity(rows * action_dim),
            reward: Vec::with_capacity(rows),
            next_obs: Vec::with_capacity(rows * obs_dim),
            terminated: Vec::with_capacity(rows),
            reached: Vec::with_capacity(rows),
            len: 0,
            obs_dim,
            action_dim,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Removes every row and sets the row dimensions (keeps the allocations).
    pub fn reset(&mut self, obs_dim: usize, action_dim: usize) {
        self.obs.clear();
        self.action.clear();
        self.reward.clear();
        self.next_obs.clear();
        self.terminated.clear();
        self.reached.clear();
        self.len = 0;
        self.obs_dim = obs_dim;
        self.action_dim = action_dim;
    }

    /// Row `i` of the batch, or `None` past the end.
    pub fn row(&self, i: usize) -> Option<TransitionRef<'_>> {
        if i >= self.len {
            return None;
        }
        let (o, a) = (self.obs_dim, self.action_dim);
        Some(TransitionRef {
            obs: &self.obs[i * o..(i + 1) * o],
            action: &self.action[i * a..(i + 1) * a],
            reward: self.reward[i],
            next_obs: &self.next_obs[i * o..(i + 1) * o],
            terminated: self.terminated[i] != 0.0,
            reached: self.reached[i] != 0.0,
        })
    }

    /// Appends one row (dimensions must match the batch's).
    pub fn push_row(&mut self, t: TransitionRef<'_>) -> Result<(), MemoryError> {
        if t.obs.len() != self.obs_dim
            || t.next_obs.len() != self.obs_dim
            || t.action.len() != self.action_dim
        {
            return Err(MemoryError::BatchDimensionMismatch {
                batch_obs_dim: self.obs_dim,
                batch_action_dim: self.action_dim,
                bank_obs_dim: t.obs.len(),
                bank_action_dim: t.action.len(),
            });
        }
        self.push_row_unchecked(t);
        Ok(())
    }

    fn push_row_unchecked(&mut self, t: TransitionRef<'_>) {
        self.obs.extend_from_slice(t.obs);
        self.action.extend_from_slice(t.action);
        self.reward.push(t.reward);
        self.next_obs.extend_from_slice(t.next_obs);
        self.terminated.push(f32::from(u8::from(t.terminated)));
        self.reached.push(f32::from(u8::from(t.reached)));
        self.len += 1;
    }
}

/// A first-in-first-out transition bank: once `capacity` transitions are held, each push evicts
/// the oldest one.
#[derive(Debug, Clone)]
pub struct FifoBank {
    capacity: usize,
    /// Fixed by the first push.
    dims: Option<(usize, usize)>,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    reached: Vec<bool>,
    /// Number of transitions held (at most `capacity`).
    len: usize,
    /// Storage slot the next push writes (the oldest transition once the bank is full).
    head: usize,
    /// Transitions ever pushed (including evicted ones).
    pushed: u64,
}

impl FifoBank {
    /// An empty bank keeping at most `capacity` transitions.
    pub fn new(capacity: usize) -> Result<Self, MemoryError> {
        if capacity == 0 {
            return Err(MemoryError::ZeroCapacity);
        }
        Ok(FifoBank {
            capacity,
            dims: None,
            obs: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            reached: Vec::new(),
            len: 0,
            head: 0,
            pushed: 0,
        })
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Transitions ever pushed, evicted ones included.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// `(obs_dim, action_dim)`, once a transition has been pushed.
    pub fn dims(&self) -> Option<(usize, usize)> {
        self.dims
    }

    /// Stores a transition, evicting the oldest one if the bank is full.
    ///
    /// Errors (and stores nothing) when a field's length differs from the bank's dimensions
    /// (set by the first push) or a value is not finite.
    pub fn push(&mut self, t: Transition) -> Result<(), MemoryError> {
        self.push_ref(t.as_ref())
    }

    /// [`FifoBank::push`] from borrowed fields (copies them).
    pub fn push_ref(&mut self, t: TransitionRef<'_>) -> Result<(), MemoryError> {
        let (obs_dim, action_dim) = self.dims.unwrap_or((t.obs.len(), t.action.len()));
        check_len("obs", obs_dim, t.obs.len())?;
        check_len("next_obs", obs_dim, t.next_obs.len())?;
        check_len("action", action_dim, t.action.len())?;
        check_finite("obs", t.obs)?;
        check_finite("next_obs", t.next_obs)?;
        check_finite("action", t.action)?;
        check_finite("reward", &[t.reward])?;
        self.dims = Some((obs_dim, action_dim));

        if self.len < self.capacity {
            // Still growing: storage is in push order, head == len.
            self.obs.extend_from_slice(t.obs);
            self.action.extend_from_slice(t.action);
            self.reward.push(t.reward);
            self.next_obs.extend_from_slice(t.next_obs);
            self.terminated.push(t.terminated);
            self.reached.push(t.reached);
            self.len += 1;
        } else {
            let i = self.head;
            self.obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(t.obs);
            self.action[i * action_dim..(i + 1) * action_dim].copy_from_slice(t.action);
            self.reward[i] = t.reward;
            self.next_obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(t.next_obs);
            self.terminated[i] = t.terminated;
            self.reached[i] = t.reached;
        }
        self.head = (self.head + 1) % self.capacity;
        self.pushed += 1;
        Ok(())
    }

    /// The `i`-th transition held, oldest first (`get(0)` is the next one evicted), or `None`
    /// past the end.
    pub fn get(&self, i: usize) -> Option<TransitionRef<'_>> {
        if i >= self.len {
            return None;
        }
        let slot = if self.len < self.capacity {
            i
        } else {
            (self.head + i) % self.capacity
        };
        Some(self.slot(slot))
    }

    /// The transitions held, oldest first.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = TransitionRef<'_>> + '_ {
        (0..self.len).map(move |i| self.get(i).expect("index below len"))
    }

    /// Removes every transition (keeps the capacity and the dimensions).
    pub fn clear(&mut self) {
        self.obs.clear();
        self.action.clear();
        self.reward.clear();
        self.next_obs.clear();
        self.terminated.clear();
        self.reached.clear();
        self.len = 0;
        self.head = 0;
    }

    fn slot(&self, slot: usize) -> TransitionRef<'_> {
        let (o, a) = self
            .dims
            .expect("a bank holding transitions has dimensions");
        TransitionRef {
            obs: &self.obs[slot * o..(slot + 1) * o],
            action: &self.action[slot * a..(slot + 1) * a],
            reward: self.reward[slot],
            next_obs: &self.next_obs[slot * o..(slot + 1) * o],
            terminated: self.terminated[slot],
            reached: self.reached[slot],
        }
    }

    /// Replaces the batch's rows by `n` transitions drawn uniformly **with replacement** from
    /// this bank with `rng`, and sets the batch's dimensions to the bank's.
    ///
    /// `n = 0` leaves an empty batch (also from an empty bank); `n > 0` from an empty bank is
    /// [`MemoryError::EmptyBank`].
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        n: usize,
        batch: &mut Batch,
    ) -> Result<(), MemoryError> {
        if n > 0 && self.is_empty() {
            return Err(MemoryError::EmptyBank { requested: n });
        }
        let (o, a) = self.dims.unwrap_or((batch.obs_dim, batch.action_dim));
        batch.reset(o, a);
        self.sample_append_into(rng, n, batch)
    }

    /// Appends `n` transitions drawn uniformly with replacement from this bank after the rows the
    /// batch already holds (to draw one batch from two banks). The batch's dimensions must match
    /// the bank's unless the batch is empty, in which case it takes the bank's.
    pub fn sample_append_into<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        n: usize,
        batch: &mut Batch,
    ) -> Result<(), MemoryError> {
        if n == 0 {
            return Ok(());
        }
        let Some((o, a)) = self.dims.filter(|_| !self.is_empty()) else {
            return Err(MemoryError::EmptyBank { requested: n });
        };
        if batch.is_empty() {
            batch.reset(o, a);
        } else if (batch.obs_dim, batch.action_dim) != (o, a) {
            return Err(MemoryError::BatchDimensionMismatch {
                batch_obs_dim: batch.obs_dim,
                batch_action_dim: batch.action_dim,
                bank_obs_dim: o,
                bank_action_dim: a,
            });
        }
        batch.obs.reserve(n * o);
        batch.next_obs.reserve(n * o);
        batch.action.reserve(n * a);
        for _ in 0..n {
            // Storage slots and positions are a bijection, so a uniform slot is a uniform
            // transition.
            let slot = rng.random_range(0..self.len);
            batch.push_row_unchecked(self.slot(slot));
        }
        Ok(())
    }
}

fn check_len(field: &'static str, expected: usize, found: usize) -> Result<(), MemoryError> {
    if expected == found {
        Ok(())
    } else {
        Err(MemoryError::DimensionMismatch {
            field,
            expected,
            found,
        })
    }
}

fn check_finite(field: &'static str, values: &[f32]) -> Result<(), MemoryError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(MemoryError::NonFinite {
            field,
            index,
            value: values[index],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A transition whose every value encodes `id`, so rows can be traced through storage.
    fn tagged(id: u32) -> Transition {
        let x = id as f32;
        Transition {
            obs: vec![x, x + 0.25, x + 0.5],
            action: vec![-x, x * 0.5],
            reward: x * 10.0,
            next_obs: vec![x + 1.0, x + 1.25, x + 1.5],
            terminated: id.is_multiple_of(3),
            reached: id.is_multiple_of(6),
        }
    }

    fn id_of(t: TransitionRef<'_>) -> u32 {
        t.obs[0] as u32
    }

    #[test]
    fn a_full_bank_evicts_its_oldest_transitions_first() {
        let mut bank = FifoBank::new(4).unwrap();
        for id in 0..10 {
            bank.push(tagged(id)).unwrap();
            let held: Vec<u32> = bank.iter().map(id_of).collect();
            // Reference: the last min(id + 1, 4) pushes, in push order.
            let first = (id + 1).saturating_sub(4);
            let expected: Vec<u32> = (first..=id).collect();
            assert_eq!(held, expected, "after pushing {id}");
        }
        assert_eq!(bank.len(), 4);
        assert_eq!(bank.capacity(), 4);
        assert_eq!(bank.pushed(), 10);
        assert_eq!(bank.get(0).unwrap().to_transition(), tagged(6));
        assert_eq!(bank.get(3).unwrap().to_transition(), tagged(9));
        assert!(bank.get(4).is_none());
    }

    #[test]
    fn a_bank_holds_what_a_bounded_queue_holds_under_random_pushes_and_clears() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        for case in 0..200 {
            let capacity = rng.random_range(1..20);
            let mut bank = FifoBank::new(capacity).unwrap();
            let mut reference = std::collections::VecDeque::new();
            let mut id = 0;
            for _ in 0..rng.random_range(0..100) {
                if rng.random_bool(0.03) {
                    bank.clear();
                    reference.clear();
                    continue;
                }
                bank.push(tagged(id)).unwrap();
                reference.push_back(tagged(id));
                if reference.len() > capacity {
                    reference.pop_front();
                }
                id += 1;
            }
            let held: Vec<Transition> = bank.iter().map(|t| t.to_transition()).collect();
            assert_eq!(held, Vec::from(reference.clone()), "case {case}");
            assert_eq!(bank.len(), reference.len());
            if !bank.is_empty() {
                let mut batch = Batch::default();
                bank.sample_into(&mut rng, 50, &mut batch).unwrap();
                for i in 0..batch.len {
                    let row = batch.row(i).unwrap().to_transition();
                    assert!(reference.contains(&row), "case {case}");
                }
            }
        }
    }

    #[test]
    fn the_plain_bank_as_a_replay_memory_stores_and_draws_like_its_own_methods() {
        let mut via_trait = FifoBank::new(8).unwrap();
        let mut direct = FifoBank::new(8).unwrap();
        for id in 0..12 {
            let t = tagged(id);
            ReplayMemory::store(&mut via_trait, t.as_ref(), Outcome::Running).unwrap();
            direct.push(t).unwrap();
        }
        assert_eq!(via_trait.stored(), 8);
        let mut a = Batch::default();
        let mut b = Batch::default();
        let memory: &dyn ReplayMemory = &via_trait;
        memory
            .draw(&mut ChaCha8Rng::seed_from_u64(1), 12_345, 30, &mut a)
            .unwrap();
        direct
            .sample_into(&mut ChaCha8Rng::seed_from_u64(1), 30, &mut b)
            .unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn a_bank_of_capacity_zero_is_refused() {
        assert_eq!(FifoBank::new(0).unwrap_err().kind(), "zero_capacity");
    }

    #[test]
    fn transitions_of_another_dimension_or_not_finite_are_refused_and_not_stored() {
        let mut bank = FifoBank::new(8).unwrap();
        bank.push(tagged(1)).unwrap();
        let mut short = tagged(2);
        short.obs.pop();
        assert_eq!(
            bank.push(short).unwrap_err(),
            MemoryError::DimensionMismatch {
                field: "obs",
                expected: 3,
                found: 2
            }
        );
        let mut wide = tagged(2);
        wide.action.push(0.0);
        assert_eq!(bank.push(wide).unwrap_err().kind(), "dimension_mismatch");
        let mut nan = tagged(2);
        nan.next_obs[1] = f32::NAN;
        assert_eq!(bank.push(nan).unwrap_err().kind(), "non_finite");
        let mut inf = tagged(2);
        inf.reward = f32::INFINITY;
        assert_eq!(bank.push(inf).unwrap_err().kind(), "non_finite");
        assert_eq!(bank.len(), 1);
    }

    #[test]
    fn the_same_seed_draws_the_same_batch_and_another_seed_another() {
        let mut bank = FifoBank::new(100).unwrap();
        for id in 0..250 {
            bank.push(tagged(id)).unwrap();
        }
        let draw = |seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut batch = Batch::default();
            bank.sample_into(&mut rng, 64, &mut batch).unwrap();
            batch
        };
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7).obs, draw(8).obs);
        // Only held transitions are drawn.
        let b = draw(7);
        assert!((0..b.len).all(|i| (150..250).contains(&id_of(b.row(i).unwrap()))));
    }

    #[test]
    fn a_batch_lays_out_each_drawn_transition_as_one_row_of_every_field() {
        let mut bank = FifoBank::new(5).unwrap();
        for id in 0..7 {
            bank.push(tagged(id)).unwrap();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut batch = Batch::default();
        bank.sample_into(&mut rng, 40, &mut batch).unwrap();
        assert_eq!((batch.len, batch.obs_dim, batch.action_dim), (40, 3, 2));
        assert_eq!(batch.obs.len(), 40 * 3);
        assert_eq!(batch.next_obs.len(), 40 * 3);
        assert_eq!(batch.action.len(), 40 * 2);
        assert_eq!(batch.reward.len(), 40);
        assert_eq!(batch.terminated.len(), 40);
        assert_eq!(batch.reached.len(), 40);
        for i in 0..batch.len {
            let id = batch.obs[i * 3] as u32;
            let t = tagged(id);
            assert_eq!(&batch.obs[i * 3..i * 3 + 3], t.obs.as_slice());
            assert_eq!(&batch.action[i * 2..i * 2 + 2], t.action.as_slice());
            assert_eq!(&batch.next_obs[i * 3..i * 3 + 3], t.next_obs.as_slice());
            assert_eq!(batch.reward[i], t.reward);
            assert_eq!(batch.terminated[i], if t.terminated { 1.0 } else { 0.0 });
            assert_eq!(batch.reached[i], if t.reached { 1.0 } else { 0.0 });
            assert!((2..7).contains(&id));
        }
    }

    #[test]
    fn uniform_draws_with_replacement_visit_every_transition_about_equally() {
        let mut bank = FifoBank::new(10).unwrap();
        for id in 0..10 {
            bank.push(tagged(id)).unwrap();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut batch = Batch::default();
        bank.sample_into(&mut rng, 20_000, &mut batch).unwrap();
        let mut counts = [0usize; 10];
        for i in 0..batch.len {
            counts[id_of(batch.row(i).unwrap()) as usize] += 1;
        }
        // Binomial(20000, 0.1): sd ~ 42; 6 sd either side.
        for (id, &c) in counts.iter().enumerate() {
            assert!(
                (1750..=2250).contains(&c),
                "transition {id} drawn {c} times"
            );
        }
        // With replacement: a bank of 10 fills a batch of 20 000.
        assert_eq!(batch.len, 20_000);
    }

    #[test]
    fn a_batch_drawn_from_two_banks_holds_the_first_banks_rows_then_the_seconds() {
        let mut first = FifoBank::new(10).unwrap();
        let mut second = FifoBank::new(10).unwrap();
        for id in 0..10 {
            first.push(tagged(id)).unwrap();
            second.push(tagged(100 + id)).unwrap();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut batch = Batch::default();
        first.sample_into(&mut rng, 6, &mut batch).unwrap();
        second.sample_append_into(&mut rng, 4, &mut batch).unwrap();
        assert_eq!(batch.len, 10);
        let ids: Vec<u32> = (0..10).map(|i| id_of(batch.row(i).unwrap())).collect();
        assert!(ids[..6].iter().all(|&id| id < 10), "{ids:?}");
        assert!(ids[6..].iter().all(|&id| id >= 100), "{ids:?}");
        // sample_into replaces, it does not append.
        first.sample_into(&mut rng, 3, &mut batch).unwrap();
        assert_eq!(batch.len, 3);
    }

    #[test]
    fn sampling_an_empty_bank_is_an_error_unless_nothing_is_asked() {
        let bank = FifoBank::new(3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::new(3, 2);
        assert_eq!(
            bank.sample_into(&mut rng, 1, &mut batch).unwrap_err(),
            MemoryError::EmptyBank { requested: 1 }
        );
        bank.sample_into(&mut rng, 0, &mut batch).unwrap();
        assert!(batch.is_empty());
        assert_eq!((batch.obs_dim, batch.action_dim), (3, 2));
    }

    #[test]
    fn appending_rows_of_other_dimensions_is_refused() {
        let mut a = FifoBank::new(3).unwrap();
        a.push(tagged(1)).unwrap();
        let mut b = FifoBank::new(3).unwrap();
        b.push(Transition {
            obs: vec![0.0; 4],
            action: vec![0.0; 2],
            reward: 0.0,
            next_obs: vec![0.0; 4],
            terminated: false,
            reached: false,
        })
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        a.sample_into(&mut rng, 2, &mut batch).unwrap();
        assert_eq!(
            b.sample_append_into(&mut rng, 2, &mut batch)
                .unwrap_err()
                .kind(),
            "batch_dimension_mismatch"
        );
        assert_eq!(batch.len, 2);
    }
}
