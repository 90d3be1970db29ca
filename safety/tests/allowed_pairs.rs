//! The sampled allowed-collision set skips the exact distance of samples whose bounding spheres
//! or capsules are already farther apart than `never_close_distance`, and decides the rest with
//! prophet's own narrow phase (GJK's yes or no for contact, the certified lower bound for
//! "closer than"). This checks that it comes out exactly as the definition computed with parry's
//! exact distance on every sample, on the five shipped robots.

use std::collections::HashSet;

use nalgebra::Isometry3;
use parry3d_f64::query;
use prophet_ik::RobotModel;
use prophet_safety::collision_model::{
    closer_than_never_close, compute_allowed_link_pairs, link_bodies, Body, RobotBody,
    SelfCollisionSettings,
};
use prophet_safety::shape::to_pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn repo(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path)
}

/// The definition: adjacent links, and pairs that over the sample are always in contact or
/// never within `never_close_distance`, every sample measured exactly (the same draws as the
/// library: the non-adjacent pairs in order, the k-th drawing from stream k of the seed, a
/// pair's sample ending once it came close and was not always in contact).
fn by_definition(
    chain: &prophet_ik::Chain,
    bodies: &[RobotBody],
    settings: &SelfCollisionSettings,
) -> HashSet<(usize, usize)> {
    let links = chain.links();
    let with_geometry: Vec<usize> = (0..links.len())
        .filter(|&i| bodies.iter().any(|b| b.owner == Body::Link(i)))
        .collect();
    let mut allowed = HashSet::new();
    let mut stream = 0;
    let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
    for (ai, &a) in with_geometry.iter().enumerate() {
        for &b in &with_geometry[ai + 1..] {
            let (fa, fb) = (links[a].frame, links[b].frame);
            if fa.abs_diff(fb) <= 1 {
                allowed.insert((a, b));
                continue;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
            rng.set_stream(stream);
            stream += 1;
            let (lo, hi) = (fa.min(fb), fa.max(fb));
            let mut q = vec![0.0; chain.dof()];
            let (mut min_d, mut always) = (f64::INFINITY, true);
            for _ in 0..settings.samples {
                for (k, qk) in q.iter_mut().enumerate().take(hi).skip(lo) {
                    // One turn for a joint turning a turn or more, its limits otherwise.
                    let j = &chain.joints()[k];
                    let (l0, l1) = if j.motion == prophet_ik::Motion::Rotation
                        && j.limits.upper - j.limits.lower >= std::f64::consts::TAU
                    {
                        (-std::f64::consts::PI, std::f64::consts::PI)
                    } else {
                        (j.limits.lower, j.limits.upper)
                    };
                    *qk = if l1 > l0 {
                        rng.random_range(l0..l1)
                    } else {
                        l0
                    };
                }
                chain.joint_frames_into(&q, &mut frames);
                let mut d = f64::INFINITY;
                for x in bodies.iter().filter(|x| x.owner == Body::Link(a)) {
                    for y in bodies.iter().filter(|y| y.owner == Body::Link(b)) {
                        let px = to_pose(&(frames[x.frame] * x.local));
                        let py = to_pose(&(frames[y.frame] * y.local));
                        let dist = query::distance(&px, x.shape.as_ref(), &py, y.shape.as_ref())
                            .map(|r| r.distance)
                            .unwrap_or(0.0);
                        d = d.min(dist);
                    }
                }
                min_d = min_d.min(d);
                always &= d <= 0.0;
                if !always && min_d <= settings.never_close_distance {
                    break;
                }
            }
            if always || min_d > settings.never_close_distance {
                allowed.insert((a, b));
            }
        }
    }
    allowed
}

#[test]
fn the_allowed_pairs_of_every_shipped_robot_are_the_sampled_definition_less_pairs_found_close() {
    let (mut sampled_allowed, mut checked, mut refined) = (0, 0, 0);
    for (urdf, base, tip) in [
        ("scenes/robots/ur10/ur10.urdf", "base_link", "tool0"),
        ("scenes/robots/ur5/ur5.urdf", "base_link", "tool0"),
        (
            "scenes/robots/panda/panda.urdf",
            "panda_link0",
            "panda_hand_tcp",
        ),
        (
            "scenes/robots/fetch/fetch.urdf",
            "base_link",
            "gripper_link",
        ),
        ("scenes/robots/lift_arm/lift_arm.urdf", "base_link", "tool0"),
    ] {
        let model = RobotModel::from_urdf_file(repo(urdf)).unwrap();
        let chain = model.chain(base, tip).unwrap();
        let bodies = link_bodies(&chain).unwrap();
        for (seed, never_close_distance) in [(7, 0.02), (8, 0.05)] {
            let settings = SelfCollisionSettings {
                samples: 2_000,
                never_close_distance,
                seed,
            };
            let fast = compute_allowed_link_pairs(&chain, &bodies, &settings);
            let exact = by_definition(&chain, &bodies, &settings);
            // The library allows what the sample allows, but for the pairs its descent finds
            // a configuration within the distance for: checked at that configuration by
            // parry's exact distance.
            assert!(fast.is_subset(&exact), "{urdf}, seed {seed}");
            for &(a, b) in exact.difference(&fast) {
                let q = closer_than_never_close(&chain, &bodies, (a, b), &settings)
                    .unwrap_or_else(|| panic!("{urdf}: pair {a}-{b} dropped without a witness"));
                let d = exact_distance(&chain, &bodies, (a, b), &q);
                assert!(
                    d <= never_close_distance + 1e-9,
                    "{urdf}: pair {a}-{b} at {q:?}: {d} m"
                );
                refined += 1;
            }
            let adjacent = |&(a, b): &(usize, usize)| {
                chain.links()[a].frame.abs_diff(chain.links()[b].frame) <= 1
            };
            sampled_allowed += fast.iter().filter(|p| !adjacent(p)).count();
            checked += fast.len();
        }
    }
    // The sample decided something: some non-adjacent pairs were allowed by it, and the
    // descent overruled it on some.
    assert!(
        sampled_allowed > 0 && checked > sampled_allowed && refined > 0,
        "{sampled_allowed} / {checked}, {refined} refined"
    );
}

/// parry's exact distance between the bodies of links `a` and `b` at `q`.
fn exact_distance(
    chain: &prophet_ik::Chain,
    bodies: &[RobotBody],
    (a, b): (usize, usize),
    q: &[f64],
) -> f64 {
    let mut frames = vec![Isometry3::identity(); chain.dof() + 1];
    chain.joint_frames_into(q, &mut frames);
    let mut d = f64::INFINITY;
    for x in bodies.iter().filter(|x| x.owner == Body::Link(a)) {
        for y in bodies.iter().filter(|y| y.owner == Body::Link(b)) {
            let px = to_pose(&(frames[x.frame] * x.local));
            let py = to_pose(&(frames[y.frame] * y.local));
            let r = query::distance(&px, x.shape.as_ref(), &py, y.shape.as_ref()).unwrap();
            d = d.min(r.distance);
        }
    }
    d
}

/// The Panda's base (its `_sc` collision copy) and link 4 touch with joints 2-4 at their limits.
/// Uniform samples rarely get within 2 cm of that corner (session 9's sample, with other draws,
/// never did, and the pair was never checked); the descent from the corners finds the contact.
#[test]
fn the_pandas_base_and_link_4_are_checked_they_touch_at_the_joint_limits() {
    let model = RobotModel::from_urdf_file(repo("scenes/robots/panda/panda.urdf")).unwrap();
    let chain = model.chain("panda_link0", "panda_hand_tcp").unwrap();
    let bodies = link_bodies(&chain).unwrap();
    checked_and_touching(&chain, &bodies, ("panda_link0_sc", "panda_link4"));
}

/// Asserts that the pair of links named is checked under the default settings and that the
/// descent finds a configuration within the joint limits where parry puts them in contact;
/// returns it.
fn checked_and_touching(
    chain: &prophet_ik::Chain,
    bodies: &[RobotBody],
    (a, b): (&str, &str),
) -> Vec<f64> {
    let index = |name: &str| chain.links().iter().position(|l| l.name == name).unwrap();
    let pair = (index(a), index(b));
    let settings = SelfCollisionSettings::default();
    let allowed = compute_allowed_link_pairs(chain, bodies, &settings);
    assert!(!allowed.contains(&pair), "{a}-{b} allowed");
    let touching = SelfCollisionSettings {
        never_close_distance: 0.0,
        ..settings
    };
    let q = closer_than_never_close(chain, bodies, pair, &touching).expect("a contact");
    for (j, x) in chain.joints().iter().zip(&q) {
        assert!(j.limits.lower <= *x && *x <= j.limits.upper, "{q:?}");
    }
    assert!(exact_distance(chain, bodies, pair, &q) <= 1e-9, "{q:?}");
    q
}

/// A three-box arm: a base bar from `base_x - 0.25` to `base_x + 0.25` along x, a post turning
/// about z in [-0.5, 0.5] rad, and a 0.3 m link on a joint about y in `[lower, upper]` rad
/// (straight up at 0, down at pi); the base and the link are frames 0 and 2.
fn folding_arm(base_x: f64, lower: f64, upper: f64) -> RobotModel {
    let urdf = format!(
        r#"<robot name="folding">
      <link name="base"><collision><origin xyz="{base_x} 0 0"/><geometry><box size="0.5 0.1 0.1"/></geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
      <link name="l1"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.05 0.05 0.1"/></geometry></collision></link>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
        <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/></joint>
      <link name="l2"><collision><origin xyz="0 0 0.15"/><geometry><box size="0.05 0.05 0.3"/></geometry></collision></link>
    </robot>"#
    );
    RobotModel::from_urdf_str(&urdf, None).unwrap()
}

/// A joint whose limits lie beyond one turn from zero ([3.3, 4.5] rad) is sampled within its
/// limits, and the descent stays within them. Its last link dips into the base near 3.3 rad
/// and swings clear of it towards 4.5 rad: held at 3.3 (the limits clamped to one turn) the
/// pair would have been "always in contact", and never checked.
#[test]
fn joints_with_limits_beyond_one_turn_are_searched_within_them() {
    let model = folding_arm(-0.25, 3.3, 4.5);
    let chain = model.chain("base", "l2").unwrap();
    let bodies = link_bodies(&chain).unwrap();
    let q = checked_and_touching(&chain, &bodies, ("base", "l2"));
    assert!((3.3..=4.5).contains(&q[1]), "{q:?}");
}

/// A joint of less than a turn whose range straddles pi ([0.5, 5.8] rad, as the Kinova Jaco2's
/// [0.82, 5.46]) is sampled over all of it. The arm's last link reaches down into the base only
/// beyond pi (about 3.4-3.7 rad): within [0.5, pi], the range clamped to one turn either side
/// of zero, it stays 7.5 cm clear, so the pair would be "never close" and never checked (the
/// Jaco2's base against its links 4 and 5, found by session 10's coal check).
#[test]
fn a_joint_whose_range_straddles_pi_is_sampled_over_all_of_it() {
    let model = folding_arm(-0.35, 0.5, 5.8);
    let chain = model.chain("base", "l2").unwrap();
    let bodies = link_bodies(&chain).unwrap();
    let q = checked_and_touching(&chain, &bodies, ("base", "l2"));
    assert!(q[1] > std::f64::consts::PI, "{q:?}");
}
