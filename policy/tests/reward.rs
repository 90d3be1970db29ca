//! COR (paper eq. 10-15, with the corrections of issue 5) and the sparse baseline: every
//! endpoint and range the issue states, the clamping, r_step's values and the total against a
//! hand computation.

use prophet_policy::reward::{CorSettings, RewardInputs, RewardSettings, SparseSettings};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// The printed eq. 12 without any clamping (independent of the library's code path).
fn r_att_raw(c2: f64, m1: f64, m2: f64) -> f64 {
    (1.0 - 4.0 * m1 / c2) * m2.powi(2) - (1.0 / c2 + c2 - 4.0 * m1) * m2 + 1.0
}

#[test]
fn the_defaults_are_the_papers_weights() {
    let c = CorSettings::default();
    assert_eq!(
        (c.k1, c.k2, c.k3, c.c1, c.c2, c.phi, c.n_step),
        (1.0, 0.05, 0.1, 0.05, 1.6, 0.97, 300)
    );
    // The terminal terms are ours, not the paper's (see the module doc of reward.rs).
    assert_eq!(
        (c.collision_penalty, c.terminal_discount, c.success_bonus),
        (1.0, 0.97, 5.0)
    );
    assert!(c.validate().is_ok());
    assert!(matches!(RewardSettings::default(), RewardSettings::Cor(d) if d == c));
}

#[test]
fn r_att_passes_zero_one_and_c2_zero_for_every_m1() {
    let c = CorSettings::default();
    for i in 0..=80 {
        let m1 = i as f64 * 0.01; // 0 .. c2/2
        assert!(close(c.r_att(m1, 0.0), 1.0, 1e-12), "m1 = {m1}");
        assert!(close(c.r_att(m1, c.c2), 0.0, 1e-12), "m1 = {m1}");
    }
}

#[test]
fn r_att_is_clamped_where_the_printed_curve_dips_below_zero() {
    let c = CorSettings::default();
    // The issue's example: about -0.24 at m1 = 0, m2 = 1.11.
    let raw = r_att_raw(c.c2, 0.0, 1.11);
    assert!((-0.25..-0.23).contains(&raw), "raw = {raw}");
    assert_eq!(c.r_att(0.0, 1.11), 0.0);
    // Seeded property: always within [0, 1] over the domain, and equal to the raw curve where
    // that lies within [0, 1].
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20_000 {
        let m1 = rng.random_range(0.0..=c.c2 / 2.0);
        let m2 = rng.random_range(0.0..=c.c2);
        let r = c.r_att(m1, m2);
        assert!((0.0..=1.0).contains(&r));
        let raw = r_att_raw(c.c2, m1, m2);
        assert!(close(r, raw.clamp(0.0, 1.0), 1e-12));
    }
}

#[test]
fn r_att_needs_no_clamp_when_c2_is_one() {
    let c = CorSettings {
        c2: 1.0,
        c1: 0.05,
        ..CorSettings::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..20_000 {
        let m1 = rng.random_range(0.0..=0.5);
        let m2 = rng.random_range(0.0..=1.0);
        let raw = r_att_raw(1.0, m1, m2);
        assert!(
            (-1e-12..=1.0 + 1e-12).contains(&raw),
            "raw {raw} at {m1}, {m2}"
        );
        assert!(close(c.r_att(m1, m2), raw, 1e-12));
    }
}

#[test]
fn corrected_r_rep_passes_zero_minus_one_and_c1_zero_for_every_m2() {
    let c = CorSettings::default();
    for i in 0..=160 {
        let m2 = i as f64 * 0.01; // 0 .. c2
        assert!(close(c.r_rep(0.0, m2), -1.0, 1e-12), "m2 = {m2}");
        assert!(close(c.r_rep(c.c1, m2), 0.0, 1e-12), "m2 = {m2}");
    }
}

#[test]
fn the_printed_r_rep_would_miss_c1_zero() {
    // The reason for the correction: with c2^-1 in the first factor, r_rep(c1) != 0.
    let c = CorSettings::default();
    let m2 = 0.8;
    let printed =
        (1.0 - 2.0 * m2 / c.c2) * c.c1.powi(2) + (1.0 / c.c1 - c.c1 + 2.0 * m2) * c.c1 - 1.0;
    assert!(printed.abs() > 0.07, "printed = {printed}");
    assert!(close(c.r_rep(c.c1, m2), 0.0, 1e-12));
}

#[test]
fn r_rep_stays_in_minus_one_zero_and_vanishes_beyond_c1() {
    let c = CorSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..20_000 {
        let m1 = rng.random_range(0.0..=c.c2 / 2.0);
        let m2 = rng.random_range(0.0..=c.c2);
        let r = c.r_rep(m1, m2);
        assert!(
            (-1.0 - 1e-12..=1e-12).contains(&r),
            "r_rep {r} at {m1}, {m2}"
        );
        if m1 > c.c1 {
            assert_eq!(r, 0.0);
        }
    }
    // Increasing in m1 on [0, c1] (farther from obstacles is better).
    for j in 0..=16 {
        let m2 = j as f64 * 0.1;
        let mut prev = -1.0 - 1e-12;
        for i in 0..=50 {
            let r = c.r_rep(i as f64 * 0.001, m2);
            assert!(
                r >= prev,
                "not increasing at m1 = {}, m2 = {m2}",
                i as f64 * 0.001
            );
            prev = r;
        }
    }
}

#[test]
fn distances_outside_the_domain_are_clamped_to_it() {
    let c = CorSettings::default();
    // A penetrating arm (m1 < 0) counts as touching: m1 = 0.
    assert_eq!(c.r_rep(-0.02, 0.3), c.r_rep(0.0, 0.3));
    assert_eq!(c.r_att(-0.02, 0.3), c.r_att(0.0, 0.3));
    assert!(close(c.r_rep(-0.02, 0.3), -1.0, 1e-12));
    // A TCP beyond the goal's range: m2 = c2.
    assert_eq!(c.r_att(0.1, 5.0), c.r_att(0.1, c.c2));
    assert!(close(c.r_att(0.1, 5.0), 0.0, 1e-12));
    // m1 beyond c2/2 is c2/2.
    assert_eq!(c.r_att(3.0, 0.4), c.r_att(c.c2 / 2.0, 0.4));
}

#[test]
fn r_step_runs_from_just_below_half_to_minus_half() {
    let c = CorSettings::default();
    assert!(close(c.r_step(0), 0.5 - 1.0 / 300.0, 1e-15));
    assert!(close(c.r_step(149), 0.0, 1e-15));
    assert!(close(c.r_step(299), -0.5, 1e-15));
    for t in 0..300 {
        let r = c.r_step(t);
        assert!((-0.5..=0.5).contains(&r));
        assert!(close(r, 0.5 - (t as f64 + 1.0) / 300.0, 1e-15));
    }
    // Over a whole episode of N_step steps the sum is -1/2 (the paper says "0": it is
    // -(N+1)/2 + N/2 exactly).
    let sum: f64 = (0..300).map(|t| c.r_step(t)).sum();
    assert!(close(sum, -0.5, 1e-9), "sum = {sum}");
}

#[test]
fn r_pose_is_zero_at_the_goal_and_weights_the_rotation_angle_by_phi() {
    let c = CorSettings::default();
    assert_eq!(c.r_pose(0.0, 0.0), 0.0);
    assert!(close(c.r_pose(0.3, 0.0), -0.3, 1e-15));
    assert!(close(c.r_pose(0.0, 1.0), -0.97, 1e-15));
}

#[test]
fn the_total_matches_a_hand_computation() {
    let c = CorSettings::default();
    let inputs = RewardInputs {
        position_error: 0.5,
        rotation_error: 0.2,
        min_obstacle_distance: 0.03,
        t_step: 9,
        reached: false,
        collided: false,
    };
    // r_pose = -0.5 - 0.97 * 0.2 = -0.694
    // r_att  = 0.925 * 0.25 - 2.105 * 0.5 + 1 = 0.17875
    // r_rep  = -19 * 0.0009 + 20.95 * 0.03 - 1 = -0.3886
    // r_step = -10 / 300 + 0.5
    let expected = -0.694 + 0.05 * (0.17875 - 0.3886) + 0.1 * (0.5 - 10.0 / 300.0);
    assert!(close(c.r_att(0.03, 0.5), 0.17875, 1e-12));
    assert!(close(c.r_rep(0.03, 0.5), -0.3886, 1e-12));
    assert!(close(c.reward(&inputs), expected, 1e-12));
    assert!(close(
        RewardSettings::Cor(c).reward(&inputs),
        expected,
        1e-12
    ));
}

#[test]
fn the_sparse_reward_pays_the_bonus_and_the_penalty_only() {
    let s = SparseSettings::default();
    let mut inputs = RewardInputs {
        position_error: 0.5,
        rotation_error: 0.2,
        min_obstacle_distance: 0.03,
        t_step: 9,
        reached: false,
        collided: false,
    };
    assert_eq!(s.reward(&inputs), 0.0);
    inputs.reached = true;
    assert_eq!(s.reward(&inputs), 1.0);
    inputs.reached = false;
    inputs.collided = true;
    assert_eq!(s.reward(&inputs), -1.0);
    let with_step = SparseSettings {
        step_penalty: 0.01,
        ..s
    };
    assert!(close(with_step.reward(&inputs), -1.01, 1e-15));
}

#[test]
fn bad_reward_settings_are_rejected_with_the_field_named() {
    let bad = CorSettings {
        c1: 0.0,
        ..CorSettings::default()
    };
    let e = bad.validate().unwrap_err();
    assert!(e.to_string().contains("c1"));
    assert_eq!(e.kind(), "invalid_reward_settings");
    assert!(CorSettings {
        c1: 1.0,
        ..CorSettings::default()
    }
    .validate()
    .is_err());
    assert!(CorSettings {
        k2: f64::NAN,
        ..CorSettings::default()
    }
    .validate()
    .is_err());
    assert!(CorSettings {
        n_step: 0,
        ..CorSettings::default()
    }
    .validate()
    .is_err());
    assert!(SparseSettings {
        success_bonus: f64::INFINITY,
        ..SparseSettings::default()
    }
    .validate()
    .is_err());
}

#[test]
fn reward_settings_round_trip_through_json() {
    for r in [
        RewardSettings::Cor(CorSettings {
            k2: 0.1,
            ..CorSettings::default()
        }),
        RewardSettings::Sparse(SparseSettings::default()),
    ] {
        let text = serde_json::to_string(&r).unwrap();
        let back: RewardSettings = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
    }
    let partial: RewardSettings = serde_json::from_str(r#"{"kind":"cor","k1":2.0}"#).unwrap();
    assert!(matches!(partial, RewardSettings::Cor(c) if c.k1 == 2.0 && c.k2 == 0.05));
}

/// The paper's eq. 15 alone: COR without the terminal terms.
fn paper_only() -> CorSettings {
    CorSettings {
        collision_penalty: 0.0,
        terminal_discount: 0.0,
        success_bonus: 0.0,
        ..CorSettings::default()
    }
}

fn random_inputs(rng: &mut ChaCha8Rng) -> RewardInputs {
    RewardInputs {
        position_error: rng.random_range(0.0..2.5),
        rotation_error: rng.random_range(0.0..std::f64::consts::PI),
        min_obstacle_distance: rng.random_range(-0.05..1.0),
        t_step: rng.random_range(0..300),
        reached: false,
        collided: false,
    }
}

/// `sum_{k=0}^{n-1} gamma^k r_k` written out, the reference for the returns below.
fn discounted(rewards: &[f64], gamma: f64) -> f64 {
    rewards
        .iter()
        .enumerate()
        .map(|(k, r)| gamma.powi(k as i32) * r)
        .sum()
}

#[test]
fn without_the_terminal_terms_cor_is_eq_15_on_every_step() {
    let c = paper_only();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..2_000 {
        let mut inputs = random_inputs(&mut rng);
        let plain = c.shaped(&inputs);
        inputs.collided = true;
        assert_eq!(c.reward(&inputs), plain);
        inputs.collided = false;
        inputs.reached = true;
        assert_eq!(c.reward(&inputs), plain);
    }
}

#[test]
fn with_eq_15_alone_an_early_collision_beats_holding_the_same_state() {
    // The property the terminal terms remove: the per-step rewards are negative far from the
    // goal, so ending the episode by a collision on step 0 pays more than holding still.
    let c = paper_only();
    let state = RewardInputs {
        position_error: 0.8,
        rotation_error: 1.0,
        min_obstacle_distance: 0.3,
        t_step: 0,
        reached: false,
        collided: false,
    };
    let hold: Vec<f64> = (0..300)
        .map(|t| c.shaped(&RewardInputs { t_step: t, ..state }))
        .collect();
    let collide = c.reward(&RewardInputs {
        collided: true,
        ..state
    });
    assert!(collide > discounted(&hold, 0.97) + 10.0);
}

#[test]
fn a_colliding_step_pays_what_holding_the_state_to_n_step_would_minus_the_penalty() {
    let c = CorSettings::default();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for _ in 0..500 {
        let state = random_inputs(&mut rng);
        // Holding the colliding configuration from step t to N_step - 1, discounted to step t.
        let hold: Vec<f64> = (state.t_step..c.n_step)
            .map(|t| c.shaped(&RewardInputs { t_step: t, ..state }))
            .collect();
        let collide = c.reward(&RewardInputs {
            collided: true,
            ..state
        });
        let expected = discounted(&hold, c.terminal_discount) - c.collision_penalty;
        assert!(
            close(collide, expected, 1e-9),
            "{collide} vs {expected} at {state:?}"
        );
        // So a collision never pays more than holding still (zero actions) until the limit.
        assert!(collide < discounted(&hold, c.terminal_discount));
    }
    // On the last step there is nothing to continue: eq. 15 minus the penalty.
    let last = RewardInputs {
        t_step: c.n_step - 1,
        collided: true,
        ..random_inputs(&mut rng)
    };
    assert!(close(
        c.reward(&last),
        c.shaped(&last) - c.collision_penalty,
        1e-12
    ));
}

#[test]
fn reaching_pays_the_bonus_which_beats_hovering_outside_the_tolerance_forever() {
    let c = CorSettings::default();
    let near = RewardInputs {
        position_error: 0.0,
        rotation_error: 0.0,
        min_obstacle_distance: 1.0,
        t_step: 0,
        reached: false,
        collided: false,
    };
    // The best eq.-15 step there is (at the goal, far from obstacles, on step 0) is positive.
    let best = c.shaped(&near);
    assert!(close(best, 0.05 + 0.1 * (0.5 - 1.0 / 300.0), 1e-12));
    // Hovering for ever at that reward pays less than the bonus.
    let hover = best / (1.0 - c.terminal_discount);
    let reach = c.reward(&RewardInputs {
        reached: true,
        ..near
    });
    assert!(close(reach, best + c.success_bonus, 1e-12));
    assert!(c.success_bonus > hover, "{} vs {hover}", c.success_bonus);
}

#[test]
fn bad_terminal_terms_are_rejected_with_the_field_named() {
    for (bad, name) in [
        (
            CorSettings {
                terminal_discount: 1.0,
                ..CorSettings::default()
            },
            "terminal_discount",
        ),
        (
            CorSettings {
                terminal_discount: -0.1,
                ..CorSettings::default()
            },
            "terminal_discount",
        ),
        (
            CorSettings {
                collision_penalty: f64::NAN,
                ..CorSettings::default()
            },
            "collision_penalty",
        ),
        (
            CorSettings {
                success_bonus: f64::INFINITY,
                ..CorSettings::default()
            },
            "success_bonus",
        ),
    ] {
        let e = bad.validate().unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
}
