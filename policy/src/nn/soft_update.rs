//! Target networks and their soft (Polyak) update, `target <- tau * online + (1 - tau) * target`.

use tch::{nn::VarStore, Tensor};

/// The pairs of parameters of an online network and its target, matched by name once.
#[derive(Debug)]
pub struct SoftUpdate {
    pairs: Vec<(Tensor, Tensor)>,
}

impl SoftUpdate {
    /// Copies `online` into `target` (same parameter names and shapes) and keeps the pairs for
    /// later updates.
    ///
    /// Panics if the two stores do not hold the same parameters: they are built by the same
    /// constructor, so a mismatch is a programming error.
    pub fn new(online: &VarStore, target: &VarStore) -> SoftUpdate {
        let online_vars = online.variables();
        let mut target_vars: Vec<(String, Tensor)> = target.variables().into_iter().collect();
        assert_eq!(
            online_vars.len(),
            target_vars.len(),
            "target and online networks differ"
        );
        target_vars.sort_by(|a, b| a.0.cmp(&b.0));
        let pairs = target_vars
            .into_iter()
            .map(|(name, t)| {
                let o = online_vars
                    .get(&name)
                    .unwrap_or_else(|| panic!("the online network has no parameter {name}"))
                    .shallow_clone();
                assert_eq!(o.size(), t.size(), "parameter {name} differs in shape");
                (o, t)
            })
            .collect();
        let update = SoftUpdate { pairs };
        update.update(1.0);
        update
    }

    /// Moves every target parameter a fraction `tau` of the way to its online value
    /// (`tau = 1` copies).
    pub fn update(&self, tau: f64) {
        tch::no_grad(|| {
            for (online, target) in &self.pairs {
                let mut target = target.shallow_clone();
                let _ = target.lerp_(online, tau);
            }
        });
    }
}
