//! Links that hang from the end effector on joints the chain does not drive (gripper fingers)
//! collide as everything their joints' ranges can make of them: against analytic distances on a
//! hand with one prismatic and one revolute finger (boxes), and on the shipped Panda.

use nalgebra::{Point3, Vector3};
use prophet_safety::scene::Scene;
use prophet_safety::CollisionWorld;

/// A one-joint arm whose palm (no geometry of its own) carries a finger on a prismatic joint
/// along x (stroke 0 to 0.05 m, a 1 cm cube) and a knuckle on a revolute joint about z (0 to
/// 90 degrees, a 1 cm cube 0.1 m from the axis, 0.2 m up). Base at z = 1.
const URDF: &str = r#"<robot name="hand">
  <link name="base"/>
  <link name="palm"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="palm"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <link name="finger"><collision><geometry><box size="0.01 0.01 0.01"/></geometry></collision></link>
  <joint name="slide" type="prismatic"><parent link="palm"/><child link="finger"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.05" velocity="1" effort="1"/></joint>
  <link name="knuckle"><collision><origin xyz="0.1 0 0.2"/><geometry><box size="0.01 0.01 0.01"/></geometry></collision></link>
  <joint name="curl" type="revolute"><parent link="palm"/><child link="knuckle"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="1.5707963267948966" velocity="1" effort="1"/></joint>
</robot>"#;

fn world_with_sphere(center: [f64; 3], radius: f64) -> CollisionWorld {
    // A folder per call: the tests run side by side.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let dir = std::env::temp_dir().join(format!("prophet-fingers-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("hand.urdf"), URDF).unwrap();
    let text = format!(
        r#"{{"format": "prophet.scene/1", "name": "fingers",
            "robot": {{"urdf": "hand.urdf", "base": "base", "tip": "palm",
                       "base_pose": {{"position": [0, 0, 1], "orientation": [0, 0, 0, 1]}}}},
            "start": [0.0],
            "obstacles": [{{"name": "ball", "pose": {{"position": {center:?}, "orientation": [0, 0, 0, 1]}},
                            "sphere": {{"radius": {radius}}}}}],
            "goals": [{{"joints": [0.0]}}]}}"#
    );
    let scene = Scene::from_str(&text, &dir.join("scene.json")).unwrap();
    CollisionWorld::from_scene(&scene).unwrap()
}

/// Distance from `p` to an axis-aligned box of half size `h` centred at `c`.
fn box_distance(p: Vector3<f64>, c: Vector3<f64>, h: f64) -> f64 {
    let d = (p - c).abs().add_scalar(-h);
    let outside = d.map(|x| x.max(0.0)).norm();
    outside + d.max().min(0.0)
}

#[test]
fn a_prismatic_finger_collides_anywhere_on_its_stroke_and_its_distance_is_exact_beyond_it() {
    // Open at 3 cm the finger is where the ball is; closed (the URDF's zero) it is not.
    let w = world_with_sphere([0.03, 0.0, 1.0], 0.004);
    let c = w.clearance(&[0.0]);
    assert!(c.distance <= 0.0, "{c:?}");
    assert_eq!(w.name(c.a), "finger");
    // Beyond the stroke's end the swept body is exact: the box at 5 cm, 2 cm from the ball.
    for (x, y) in [(0.08, 0.0), (0.07, 0.03), (-0.03, 0.0)] {
        let w = world_with_sphere([x, y, 1.0], 0.005);
        let exact = (0..=5000)
            .map(|k| {
                let s = 0.05 * k as f64 / 5000.0;
                box_distance(Vector3::new(x, y, 1.0), Vector3::new(s, 0.0, 1.0), 0.005)
            })
            .fold(f64::INFINITY, f64::min)
            - 0.005;
        let c = w.clearance(&[0.0]);
        assert_eq!(w.name(c.a), "finger", "{c:?}");
        assert!(
            (c.distance - exact).abs() < 1e-9,
            "({x}, {y}): {} vs {exact}",
            c.distance
        );
    }
}

#[test]
fn a_revolute_finger_collides_anywhere_in_its_range_and_its_distance_is_a_close_lower_bound() {
    let at = |angle: f64, r: f64| {
        let p = Point3::new(r * angle.cos(), r * angle.sin(), 1.2);
        [p.x, p.y, p.z]
    };
    // Turned by 45 degrees the knuckle is where the ball is.
    let w = world_with_sphere(at(std::f64::consts::FRAC_PI_4, 0.1), 0.003);
    let c = w.clearance(&[0.0]);
    assert!(c.distance <= 0.0, "{c:?}");
    assert_eq!(w.name(c.a), "knuckle");
    // Outside the range: never farther than the exact distance (the body contains the swept
    // box), and within the circumscription's allowance of it: radius 0.108 m times
    // (1 / cos(pi / 16) - 1) = 2.1 mm.
    for (angle, r) in [
        (-0.3, 0.1),
        (1.9, 0.12),
        (-std::f64::consts::FRAC_PI_2, 0.1),
    ] {
        let center = at(angle, r);
        let w = world_with_sphere(center, 0.005);
        let p = Vector3::from(center);
        let exact = (0..=20_000)
            .map(|k| {
                let t = std::f64::consts::FRAC_PI_2 * k as f64 / 20_000.0;
                // The ball in the knuckle's frame turned back by t: the box is axis-aligned there.
                let back = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -t);
                let local = back * (p - Vector3::new(0.0, 0.0, 1.0));
                box_distance(local, Vector3::new(0.1, 0.0, 0.2), 0.005)
            })
            .fold(f64::INFINITY, f64::min)
            - 0.005;
        let c = w.clearance(&[0.0]);
        assert_eq!(w.name(c.a), "knuckle", "{c:?}");
        assert!(
            c.distance <= exact + 1e-9,
            "{angle}: {} > exact {exact}",
            c.distance
        );
        assert!(
            c.distance >= exact - 2.2e-3,
            "{angle}: {} << exact {exact}",
            c.distance
        );
    }
}

#[test]
fn the_pandas_fingers_are_checked_open_and_closed_and_share_the_hands_allowed_pairs() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use prophet_safety::shape::ShapeSpec;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/panda/panda_table_post.json");
    let scene = Scene::from_file(&path).unwrap();
    let mut world = CollisionWorld::from_scene(&scene).unwrap();
    let q = &scene.start;
    let before = world.clearance(q);
    assert!(before.distance > 0.0, "{before:?}");
    // The hand and its fingers never count against each other.
    let hand_group = [
        "panda_hand",
        "panda_hand_sc",
        "panda_leftfinger",
        "panda_rightfinger",
    ];
    assert!(
        !(hand_group.contains(&world.name(before.a)) && hand_group.contains(&world.name(before.b))),
        "{before:?}"
    );
    // A 3 mm ball in the left finger's tip box (URDF: y 0 to 15.2 mm, z 36 to 54.5 mm in the
    // finger's frame) opened by 3 cm along the finger's +y: 2 cm clear of the closed finger.
    let frames = world.chain().frames(q);
    let left = frames.links[world.chain().link_index("panda_leftfinger").unwrap()];
    let probe = left * nalgebra::Point3::new(0.0, 0.038, 0.045);
    world
        .add_obstacle(
            "probe",
            Isometry3::from_parts(Translation3::from(probe.coords), UnitQuaternion::identity()),
            &ShapeSpec::Sphere { radius: 0.003 },
        )
        .unwrap();
    // (It is inside Franka's own safety capsule of the hand too, `panda_hand_sc`, which covers
    // most of the fingers' travel: the finger's pair is looked at on its own.)
    let mut pairs = Vec::new();
    world.active_pairs(q, 0.05, &mut pairs);
    let finger = pairs
        .iter()
        .find(|p| {
            world.name(p.witness.a) == "panda_leftfinger" && world.name(p.witness.b) == "probe"
        })
        .expect("the left finger's pair with the probe is active");
    assert!(finger.witness.distance <= 0.0, "{:?}", finger.witness);
    // The right finger opens the other way: 2 cm and more from it.
    assert!(pairs
        .iter()
        .filter(|p| world.name(p.witness.a) == "panda_rightfinger")
        .all(|p| p.witness.distance > 0.02));
}
