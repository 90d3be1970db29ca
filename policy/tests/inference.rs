//! Backend-free actor inference against independent computations: a network small enough to
//! compute by hand, and nalgebra matrix products on seeded random weights; loading from
//! safetensors files written here with the safetensors crate directly; every load error.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{DMatrix, DVector};
use prophet_policy::inference::{Actor, Dense, InferenceError, Scratch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safetensors::tensor::TensorView;
use safetensors::Dtype;

/// Serialises `(name, shape, data)` tensors as a safetensors file's bytes.
fn safetensors_bytes(tensors: &[(String, Vec<usize>, Vec<f32>)]) -> Vec<u8> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, d)| d.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .zip(&bytes)
        .map(|((n, s, _), b)| {
            (
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
            )
        })
        .collect();
    safetensors::serialize(views, None::<HashMap<String, String>>).unwrap()
}

/// Seeded random layers of the given widths, PyTorch layout.
fn random_layers(widths: &[usize], seed: u64) -> Vec<(Vec<f32>, Vec<f32>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    widths
        .windows(2)
        .map(|w| {
            let scale = 1.0 / (w[0] as f32).sqrt();
            let weight = (0..w[0] * w[1])
                .map(|_| rng.random_range(-scale..scale))
                .collect();
            let bias = (0..w[1]).map(|_| rng.random_range(-0.1..0.1)).collect();
            (weight, bias)
        })
        .collect()
}

fn tensors(
    prefix: &str,
    widths: &[usize],
    layers: &[(Vec<f32>, Vec<f32>)],
) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let mut t = Vec::new();
    for (i, (w, b)) in layers.iter().enumerate() {
        t.push((
            format!("{prefix}{i}.weight"),
            vec![widths[i + 1], widths[i]],
            w.clone(),
        ));
        t.push((format!("{prefix}{i}.bias"), vec![widths[i + 1]], b.clone()));
    }
    t
}

/// The forward pass with nalgebra in f64: the independent reference.
fn reference(widths: &[usize], layers: &[(Vec<f32>, Vec<f32>)], x: &[f32]) -> Vec<f64> {
    let mut v = DVector::from_iterator(x.len(), x.iter().map(|&v| v as f64));
    for (i, (w, b)) in layers.iter().enumerate() {
        let m = DMatrix::from_row_iterator(widths[i + 1], widths[i], w.iter().map(|&v| v as f64));
        let bias = DVector::from_iterator(b.len(), b.iter().map(|&v| v as f64));
        v = m * v + bias;
        if i + 1 < layers.len() {
            v.apply(|z| *z = z.max(0.0));
        } else {
            v.apply(|z| *z = z.tanh());
        }
    }
    v.iter().copied().collect()
}

#[test]
fn a_hand_computed_network_gives_its_hand_computed_action() {
    // 2 inputs, 3 hidden (ReLU), 2 outputs (tanh).
    // hidden = relu([[1, -1], [0.5, 2], [-1, -1]] x + [0, -1, 0.5])
    // with x = (1, 2): [1 - 2, 0.5 + 4 - 1, -3 + 0.5] = [-1, 3.5, -2.5] -> [0, 3.5, 0]
    // out = tanh([[1, 0.2, 3], [-0.5, -0.1, 1]] h + [0.1, 0]) = tanh([0.8, -0.35])
    let l0 = Dense::from_rows(2, 3, &[1.0, -1.0, 0.5, 2.0, -1.0, -1.0], &[0.0, -1.0, 0.5]);
    let l1 = Dense::from_rows(3, 2, &[1.0, 0.2, 3.0, -0.5, -0.1, 1.0], &[0.1, 0.0]);
    let actor = Actor::new(vec![l0, l1]);
    let a = actor.act(&[1.0, 2.0]);
    assert!((a[0] - 0.8f32.tanh()).abs() < 1e-6, "{a:?}");
    assert!((a[1] - (-0.35f32).tanh()).abs() < 1e-6, "{a:?}");
    assert_eq!(actor.hidden(), vec![3]);
}

#[test]
fn random_networks_match_nalgebra_products() {
    // Widths that are and are not multiples of the 32-output block.
    for (k, widths) in [
        vec![64, 256, 256, 6],
        vec![7, 5, 3],
        vec![10, 33, 17, 1],
        vec![3, 2],
    ]
    .into_iter()
    .enumerate()
    {
        let layers = random_layers(&widths, 100 + k as u64);
        let bytes = safetensors_bytes(&tensors("actor.", &widths, &layers));
        let actor = Actor::from_safetensors(&bytes, "actor.", Path::new("mem")).unwrap();
        assert_eq!(actor.observation_dim(), widths[0]);
        assert_eq!(actor.action_dim(), *widths.last().unwrap());
        let mut rng = ChaCha8Rng::seed_from_u64(k as u64);
        for _ in 0..200 {
            let x: Vec<f32> = (0..widths[0])
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let a = actor.act(&x);
            let mut portable = vec![0.0f32; actor.action_dim()];
            actor.act_portable_with(&x, &mut portable, &mut Scratch::default());
            let r = reference(&widths, &layers, &x);
            for ((ai, pi), ri) in a.iter().zip(&portable).zip(&r) {
                assert!(
                    (*ai as f64 - ri).abs() < 1e-5,
                    "widths {widths:?}: {ai} vs {ri}"
                );
                assert!(
                    (*pi as f64 - ri).abs() < 1e-5,
                    "widths {widths:?}, portable: {pi} vs {ri}"
                );
                assert!((-1.0..=1.0).contains(ai));
            }
        }
    }
}

#[test]
fn the_dispatched_forward_pass_agrees_with_the_portable_one() {
    // On a CPU with AVX2 and FMA, `act_with` runs the fused multiply-add build and
    // `act_portable_with` the baseline one: the same sums in the same order, rounded once
    // instead of twice per term. Elsewhere both are the baseline build and agree exactly.
    // Weights scaled up (uniform in +-3/sqrt(in)) so that the hidden activations are large and
    // the outputs not all saturated by tanh.
    for (k, widths) in [vec![64, 256, 256, 6], vec![10, 33, 17, 1]]
        .into_iter()
        .enumerate()
    {
        let mut layers = random_layers(&widths, 300 + k as u64);
        for (w, _) in &mut layers {
            w.iter_mut().for_each(|v| *v *= 3.0);
        }
        let bytes = safetensors_bytes(&tensors("actor.", &widths, &layers));
        let actor = Actor::from_safetensors(&bytes, "actor.", Path::new("mem")).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(400 + k as u64);
        let (mut scratch, mut portable_scratch) = (Scratch::default(), Scratch::default());
        let mut dispatched = vec![0.0f32; actor.action_dim()];
        let mut portable = vec![0.0f32; actor.action_dim()];
        let mut unsaturated = 0;
        for _ in 0..500 {
            let x: Vec<f32> = (0..widths[0])
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            actor.act_with(&x, &mut dispatched, &mut scratch);
            actor.act_portable_with(&x, &mut portable, &mut portable_scratch);
            for (d, p) in dispatched.iter().zip(&portable) {
                assert!((d - p).abs() < 1e-5, "widths {widths:?}: {d} vs {p}");
                if p.abs() < 0.9 {
                    unsaturated += 1;
                }
            }
        }
        // The comparison is informative only where tanh does not flatten the differences.
        assert!(
            unsaturated > 50,
            "widths {widths:?}: {unsaturated} unsaturated outputs"
        );
    }
}

#[test]
fn other_prefixes_in_the_same_file_are_separate_networks() {
    let actor_widths = [4, 8, 2];
    let prophet_widths = [4, 6, 6, 2];
    let a = random_layers(&actor_widths, 1);
    let p = random_layers(&prophet_widths, 2);
    let mut t = tensors("actor.", &actor_widths, &a);
    t.extend(tensors("prophet.actor.", &prophet_widths, &p));
    t.extend(tensors(
        "critic.0.",
        &[6, 8, 1],
        &random_layers(&[6, 8, 1], 3),
    ));
    let bytes = safetensors_bytes(&t);
    let actor = Actor::from_safetensors(&bytes, "actor.", Path::new("mem")).unwrap();
    let prophet = Actor::from_safetensors(&bytes, "prophet.actor.", Path::new("mem")).unwrap();
    assert_eq!(actor.hidden(), vec![8]);
    assert_eq!(prophet.hidden(), vec![6, 6]);
    let x = [0.3, -0.2, 0.9, 0.0];
    let ra = reference(&actor_widths, &a, &x);
    let rp = reference(&prophet_widths, &p, &x);
    for (v, r) in actor.act(&x).iter().zip(&ra) {
        assert!((*v as f64 - r).abs() < 1e-5);
    }
    for (v, r) in prophet.act(&x).iter().zip(&rp) {
        assert!((*v as f64 - r).abs() < 1e-5);
    }
}

#[test]
fn a_checkpoint_directory_loads_with_its_manifest() {
    let dir = std::env::temp_dir().join(format!("prophet-inference-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let widths = [64, 32, 32, 6];
    let layers = random_layers(&widths, 9);
    std::fs::write(
        dir.join("policy.safetensors"),
        safetensors_bytes(&tensors("actor.", &widths, &layers)),
    )
    .unwrap();
    let env = serde_json::to_value(prophet_policy::env::EnvConfig::default()).unwrap();
    let manifest = serde_json::json!({
        "observation_dim": 64, "action_dim": 6, "hidden": [32, 32], "env": env,
        "algo": "td3", "seed": 4, "steps": 1000, "extra": "ignored"
    });
    std::fs::write(dir.join("policy.json"), manifest.to_string()).unwrap();
    let (actor, m) = Actor::load(&dir).unwrap();
    assert_eq!(
        (m.observation_dim, m.action_dim, m.seed, m.steps),
        (64, 6, 4, 1000)
    );
    assert_eq!(m.algo, "td3");
    assert_eq!(m.env, Some(prophet_policy::env::EnvConfig::default()));
    let x = vec![0.1f32; 64];
    let r = reference(&widths, &layers, &x);
    for (v, r) in actor.act(&x).iter().zip(&r) {
        assert!((*v as f64 - r).abs() < 1e-5);
    }
    // The file path works as well as the directory.
    assert_eq!(
        Actor::load(&dir.join("policy.safetensors")).unwrap().0,
        actor
    );

    // A manifest that disagrees with the weights is rejected.
    let wrong = serde_json::json!({
        "observation_dim": 64, "action_dim": 6, "hidden": [32, 16], "env": null,
        "algo": "td3", "seed": 4, "steps": 1000
    });
    std::fs::write(dir.join("policy.json"), wrong.to_string()).unwrap();
    let e = Actor::load(&dir).unwrap_err();
    assert_eq!(e.kind(), "manifest_mismatch");
    assert!(e.to_string().contains("hidden"));
    std::fs::remove_file(dir.join("policy.json")).unwrap();
    assert_eq!(Actor::load(&dir).unwrap_err().kind(), "io");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn malformed_weights_are_rejected_with_the_tensor_named() {
    let load = |t: Vec<(String, Vec<usize>, Vec<f32>)>| -> InferenceError {
        Actor::from_safetensors(&safetensors_bytes(&t), "actor.", Path::new("mem")).unwrap_err()
    };
    let widths = [4, 3, 2];
    let good = tensors("actor.", &widths, &random_layers(&widths, 5));
    // No actor at all.
    let e = load(tensors("critic.", &widths, &random_layers(&widths, 5)));
    assert_eq!(e.kind(), "missing_tensor");
    assert!(e.to_string().contains("actor.0.weight"));
    // A missing bias.
    let mut t = good.clone();
    t.retain(|(n, _, _)| n != "actor.1.bias");
    let e = load(t);
    assert_eq!(e.kind(), "missing_tensor");
    assert!(e.to_string().contains("actor.1.bias"));
    // Widths that do not chain.
    let mut t = good.clone();
    t[2] = ("actor.1.weight".into(), vec![2, 4], vec![0.0; 8]);
    let e = load(t);
    assert_eq!(e.kind(), "shape");
    assert!(e.to_string().contains("actor.1.weight"));
    // A bias of the wrong length.
    let mut t = good.clone();
    t[1] = ("actor.0.bias".into(), vec![2], vec![0.0; 2]);
    assert_eq!(load(t).kind(), "shape");
    // A NaN weight.
    let mut t = good.clone();
    t[0].2[5] = f32::NAN;
    let e = load(t);
    assert_eq!(e.kind(), "not_finite");
    assert!(e.to_string().contains("actor.0.weight"));
    // Not safetensors.
    let e =
        Actor::from_safetensors(b"not a file", "actor.", Path::new("x.safetensors")).unwrap_err();
    assert_eq!(e.kind(), "safetensors");
}
