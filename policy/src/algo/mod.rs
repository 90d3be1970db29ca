//! Off-policy actor-critic learners on tch (feature `train`): DDPG, TD3 and SAC.
//!
//! Each learner is an [`ActorCritic`]: an actor, critics, their target networks and optimisers,
//! exposing the pieces of an update (the bootstrapped target, a critic step against any weighted
//! set of targets, an actor step) as well as the whole update ([`Learner::update`]). PAC
//! (`pac.rs`) composes two `ActorCritic` sets of the same algorithm out of those pieces: it
//! selects actions by the summed critics and couples each set's critic to the other's target.
//!
//! Every random draw (initial weights, exploration noise, TD3's target smoothing, SAC's
//! reparameterisation noise) comes from the caller's seeded [`ChaCha8Rng`], never from
//! libtorch's process-wide generator, so a run is reproduced by its seed.

pub mod actor;
pub mod batch;
pub mod critic;
pub mod deterministic;
pub mod imitation;
pub mod learner;
pub mod noise;
pub mod pac;
pub mod sac;
pub mod settings;

pub use batch::BatchTensors;
pub use deterministic::Deterministic;
pub use learner::{build, build_actor_critic, ActorCritic, CriticTarget, Learner, UpdateStats};
pub use sac::Sac;
pub use settings::{Algo, LearnerError, LearnerSettings};

pub use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;
