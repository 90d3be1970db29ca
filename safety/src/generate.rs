//! Procedural UR10 scenes in the pinned `prophet.scene/1` format, with a witness of feasibility
//! beside each scene (`<name>.meta.json`, never inside the scene: unknown fields are errors there).
//!
//! The planner's benchmarks and tests and the policy's training both use these scenes; the code
//! sits in `safety/` because `policy/` must not depend on `planner/`.
//!
//! # Every scene
//! - Robot: the shipped UR10 (`scenes/robots/ur10/ur10.urdf`, chain `base_link -> tool0`, path
//!   written relative to the output folder) with a parallel gripper as three box attachments on
//!   `tool0`: a palm 0.06 x 0.11 x 0.07 m and two fingers 0.02 x 0.015 x 0.08 m whose inner
//!   faces are 0.065 m apart; the gripper is 0.15 m long and the TCP sits between the fingertip
//!   pads, 0.13 m along the tool z axis. The palm sits on the flange, so `[wrist_3_link,
//!   gripper_palm]` is an allowed pair.
//! - A table (box 1.9 x 1.6 x 0.05 m) whose top is the plane z = 0 on which the UR10 base stands
//!   (`[base_link_inertia, table]` is allowed: the base touches the table top).
//! - `settings.clearance` = [`GeneratorSettings::clearance`] (default 0.01 m).
//! - The start is a sampled configuration that keeps at least clearance + margin from everything
//!   (checked with [`CollisionWorld::is_valid`]).
//! - 1-3 pose goals, ranked grasp candidates of one grasp site with different approach
//!   directions. Each goal is the TCP pose of a witness configuration, an IK solution
//!   ([`UrIk`], nearest to the start) that keeps clearance + margin. Beside it the meta file keeps
//!   a witness path: start, then joint-linear to a pre-grasp pose backed off along the approach,
//!   then the approach itself as IK waypoints every [`GeneratorSettings::approach_step`] m; every
//!   sample of it (max joint step [`GeneratorSettings::path_step`]) keeps clearance + margin. A
//!   sampled witness, not a certificate: it shows that the start, the goals and a path between
//!   them exist.
//!
//! # Families
//! "Clutter" is the obstacles a family adds on top of its fixtures (the table, shelf, bin and
//! window boards). The paper (Table 6) names low, medium and high complexity without defining
//! them; our definition:
//!
//! | family         | fixtures                               | clutter | clutter size (largest extent) |
//! |----------------|----------------------------------------|---------|-------------------------------|
//! | `table_low`    | table                                  | 2-3     | 0.08-0.20 m                   |
//! | `table_medium` | table                                  | 5-7     | 0.10-0.30 m                   |
//! | `table_high`   | table                                  | 10-14   | 0.12-0.40 m                   |
//! | `shelf`        | table, 2-3 boards, 2 side walls, back  | 0-2     | 0.06-0.12 m                   |
//! | `bin`          | table, bin of 5 thin boxes             | 0-2     | 0.05-0.10 m                   |
//! | `window`       | table, wall of 4 boxes around an opening | 0     | -                             |
//!
//! - Table families: the grasp site lies 0.5-1.0 m from the base axis, within 1 rad of +x (the
//!   arm's front), 0.05-0.30 m above the table; candidates approach top-down, tilted 0.3-0.8 rad
//!   from vertical, or from the side. Clutter: boxes and upright cylinders standing on the table,
//!   spheres on or above it, horizontal capsules (bars) 0.15-0.7 m above it; placed within 0.45 m
//!   of the grasp site (70 %) or along the line from the start TCP to the site (30 %), at least
//!   0.3 m from the base axis.
//! - `shelf`: front face 0.6-0.8 m from the base, 0.8-1.0 m wide, 0.3-0.4 m deep, 2-3 boards
//!   0.30-0.38 m apart (the highest is the top), side walls and a back wall; goals inside a
//!   compartment, approached horizontally into the shelf (yaw and pitch within 0.25 / 0.15 rad).
//! - `bin`: 0.35-0.5 x 0.3-0.4 m inside, walls 0.15-0.25 m high and 0.01-0.02 m thick, 0.55-0.85 m
//!   from the base; goals inside below the rim, approached from above within 0.2 rad of vertical.
//! - `window`: a wall 0.04 m thick, 1.4 m wide and 1.1 m high, 0.45-0.65 m from the base, with a
//!   0.28-0.36 x 0.26-0.34 m opening centred 0.35-0.6 m above the table; goals 0.12-0.25 m behind
//!   the wall, reached through the opening.
//!
//! # Variants
//! [`Variant::Feasible`] is the default. [`Variant::GoalInCollision`] adds a sphere of radius
//! 0.06 m around each goal's TCP (the start stays valid), so that no IK solution of any goal is
//! collision-free; [`Variant::GoalUnreachable`] moves each goal 1.9-2.2 m from the shoulder, out
//! of the UR10's reach. Infeasible variants have no witnesses.
//!
//! # Determinism
//! All randomness comes from one `ChaCha8Rng` seeded with `seed` on stream `index`; equal
//! (family, seed, index, output folder, settings) give byte-identical files.

use std::f64::consts::FRAC_PI_2;
use std::fmt;
use std::path::{Component, Path, PathBuf};
use std::str::FromStr;

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use prophet_ik::{IkSolver, IkTolerances, UrIk};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::scene::{Scene, SceneError, SCENE_FORMAT};
use crate::shape::ShapeSpec;
use crate::world::{CollisionWorld, SafetyError};

/// The format tag of the meta files written beside generated scenes.
pub const META_FORMAT: &str = "prophet.scene-meta/1";

/// TCP offset of the shipped gripper along tool0's z axis (m): between the fingertip pads.
pub const GRIPPER_TCP_Z: f64 = 0.13;

/// Name of the table obstacle; its top is the plane z = 0.
pub const TABLE: &str = "table";

/// A scene family. See the module documentation for the definitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    TableLow,
    TableMedium,
    TableHigh,
    Shelf,
    Bin,
    Window,
}

impl Family {
    /// Every family, in documentation order.
    pub const ALL: [Family; 6] = [
        Family::TableLow,
        Family::TableMedium,
        Family::TableHigh,
        Family::Shelf,
        Family::Bin,
        Family::Window,
    ];

    /// The name used on the command line and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Family::TableLow => "table_low",
            Family::TableMedium => "table_medium",
            Family::TableHigh => "table_high",
            Family::Shelf => "shelf",
            Family::Bin => "bin",
            Family::Window => "window",
        }
    }

    /// The inclusive range of clutter obstacles (obstacles beyond the fixtures).
    pub fn clutter_range(self) -> (usize, usize) {
        match self {
            Family::TableLow => (2, 3),
            Family::TableMedium => (5, 7),
            Family::TableHigh => (10, 14),
            Family::Shelf | Family::Bin => (0, 2),
            Family::Window => (0, 0),
        }
    }

    /// The range of the clutter's largest extent (m).
    fn clutter_size(self) -> (f64, f64) {
        match self {
            Family::TableLow => (0.08, 0.20),
            Family::TableMedium => (0.10, 0.30),
            Family::TableHigh => (0.12, 0.40),
            Family::Shelf => (0.06, 0.12),
            Family::Bin => (0.05, 0.10),
            Family::Window => (0.05, 0.10),
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Family {
    type Err = GenerateError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| GenerateError::UnknownFamily {
                name: s.to_string(),
            })
    }
}

/// Whether the generated problem is solvable, and if not, why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Start valid, every goal has a collision-free IK solution and a witness path.
    #[default]
    Feasible,
    /// Every goal's TCP lies inside an obstacle: no IK solution is collision-free.
    GoalInCollision,
    /// Every goal lies out of the arm's reach.
    GoalUnreachable,
}

/// How scenes are generated. Every field has a documented default; see [`validate`](Self::validate).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorSettings {
    /// The UR10 URDF (default: the shipped `scenes/robots/ur10/ur10.urdf` of this repository).
    pub urdf: PathBuf,
    /// `settings.clearance` written into every scene (m, default 0.01).
    pub clearance: f64,
    /// Extra distance beyond the clearance that the start, the witnesses and every witness-path
    /// sample keep (m, default 0.005), so that IK solutions near a witness stay valid.
    pub margin: f64,
    /// Largest joint step between checked samples of a witness path (rad, default 0.01).
    pub path_step: f64,
    /// Cartesian step between IK waypoints of the approach (m, default 0.02).
    pub approach_step: f64,
    /// Largest joint jump between consecutive approach waypoints before the approach counts as
    /// broken (a branch switch; rad, default 0.3).
    pub max_approach_jump: f64,
    /// Smallest Euclidean joint distance from the start to a goal witness (rad, default 0.5), so
    /// that no problem is trivial.
    pub min_goal_distance: f64,
    /// Most goals per scene (1-3, default 3); each scene draws 1..=max_goals.
    pub max_goals: usize,
    /// Scene attempts (fixtures, start and goals redrawn) before giving up (default 200).
    pub max_attempts: usize,
    /// Draws per clutter obstacle before the scene attempt is abandoned (default 100).
    pub obstacle_attempts: usize,
    /// Feasible (default) or one of the infeasible variants.
    pub variant: Variant,
}

impl Default for GeneratorSettings {
    fn default() -> Self {
        GeneratorSettings {
            urdf: default_urdf(),
            clearance: 0.01,
            margin: 0.005,
            path_step: 0.01,
            approach_step: 0.02,
            max_approach_jump: 0.3,
            min_goal_distance: 0.5,
            max_goals: 3,
            max_attempts: 200,
            obstacle_attempts: 100,
            variant: Variant::Feasible,
        }
    }
}

/// The shipped UR10 URDF of this repository.
pub fn default_urdf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/robots/ur10/ur10.urdf")
}

impl GeneratorSettings {
    /// Rejects non-finite, negative or zero values where they make no sense.
    pub fn validate(&self) -> Result<(), GenerateError> {
        let bad = |problem: String| Err(GenerateError::InvalidSettings { problem });
        for (name, v) in [("clearance", self.clearance), ("margin", self.margin)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        for (name, v) in [
            ("path_step", self.path_step),
            ("approach_step", self.approach_step),
            ("max_approach_jump", self.max_approach_jump),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        if !(self.min_goal_distance.is_finite() && self.min_goal_distance >= 0.0) {
            return bad(format!(
                "min_goal_distance must be finite and >= 0, got {}",
                self.min_goal_distance
            ));
        }
        if !(1..=3).contains(&self.max_goals) {
            return bad(format!(
                "max_goals must be 1, 2 or 3, got {}",
                self.max_goals
            ));
        }
        if self.max_attempts == 0 || self.obstacle_attempts == 0 {
            return bad("max_attempts and obstacle_attempts must be > 0".into());
        }
        Ok(())
    }
}

/// Why scenes could not be generated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GenerateError {
    #[error("invalid generator settings: {problem}")]
    InvalidSettings { problem: String },
    #[error("unknown scene family {name:?} (families: table_low, table_medium, table_high, shelf, bin, window)")]
    UnknownFamily { name: String },
    #[error("{family} scene {index} of seed {seed}: no valid scene after {attempts} attempts (last: {last})")]
    Exhausted {
        family: Family,
        seed: u64,
        index: u64,
        attempts: usize,
        last: String,
    },
    #[error("robot description: {0}")]
    Scene(#[from] SceneError),
    #[error("collision world: {0}")]
    World(#[from] SafetyError),
    #[error("inverse kinematics: {0}")]
    Ik(#[from] prophet_ik::IkError),
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
}

impl GenerateError {
    /// A short machine-readable name of the error kind.
    pub fn kind(&self) -> &'static str {
        match self {
            GenerateError::InvalidSettings { .. } => "invalid_settings",
            GenerateError::UnknownFamily { .. } => "unknown_family",
            GenerateError::Exhausted { .. } => "exhausted",
            GenerateError::Scene(e) => e.kind(),
            GenerateError::World(e) => e.kind(),
            GenerateError::Ik(e) => e.kind(),
            GenerateError::Io { .. } => "io",
        }
    }
}

// ---- the pinned scene format, as written ----

/// A scene file (`prophet.scene/1`); serialises to exactly the pinned fields.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneFile {
    pub format: String,
    pub name: String,
    pub robot: RobotFile,
    pub start: Vec<f64>,
    pub obstacles: Vec<ObjectFile>,
    pub goals: Vec<GoalFile>,
    pub settings: SettingsFile,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotFile {
    /// Relative to the scene file's folder, `/`-separated.
    pub urdf: String,
    pub base: String,
    pub tip: String,
    pub tcp: PoseFile,
    pub allowed_collisions: Vec<[String; 2]>,
    pub attachments: Vec<AttachmentFile>,
}

/// A pose: position (m) and orientation quaternion `[x, y, z, w]` (ROS order, w last).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseFile {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl PoseFile {
    pub fn from_isometry(p: &Isometry3<f64>) -> Self {
        let t = p.translation.vector;
        PoseFile {
            position: [t.x, t.y, t.z],
            orientation: prophet_ik::pose::quaternion_to_xyzw(&p.rotation),
        }
    }

    pub fn to_isometry(self) -> Isometry3<f64> {
        let [x, y, z] = self.position;
        let [qx, qy, qz, qw] = self.orientation;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz)),
        )
    }
}

/// A primitive shape in URDF conventions (cylinders and capsules along local z, full lengths).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeFile {
    Box { size: [f64; 3] },
    Sphere { radius: f64 },
    Cylinder { radius: f64, length: f64 },
    Capsule { radius: f64, length: f64 },
}

impl ShapeFile {
    pub fn to_spec(self) -> ShapeSpec {
        match self {
            ShapeFile::Box { size } => ShapeSpec::Box { size },
            ShapeFile::Sphere { radius } => ShapeSpec::Sphere { radius },
            ShapeFile::Cylinder { radius, length } => ShapeSpec::Cylinder { radius, length },
            ShapeFile::Capsule { radius, length } => ShapeSpec::Capsule { radius, length },
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectFile {
    pub name: String,
    pub pose: PoseFile,
    #[serde(flatten)]
    pub shape: ShapeFile,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttachmentFile {
    pub name: String,
    pub link: String,
    pub pose: PoseFile,
    #[serde(flatten)]
    pub shape: ShapeFile,
}

/// A pose goal for the TCP (generated scenes have pose goals only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalFile {
    pub pose: PoseFile,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingsFile {
    pub clearance: f64,
}

// ---- the meta file ----

/// What the generator knows about a scene: where it came from and why it is feasible.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneMeta {
    /// [`META_FORMAT`].
    pub format: String,
    /// File name of the scene this describes.
    pub scene: String,
    pub family: Family,
    pub variant: Variant,
    pub seed: u64,
    pub index: u64,
    /// Obstacles that are fixtures (table, shelf, bin, window boards): the first ones.
    pub fixtures: usize,
    /// Clutter obstacles (after the fixtures).
    pub clutter: usize,
    /// The distance (m) that the start, witnesses and witness-path samples keep: clearance + margin.
    pub checked_margin: f64,
    /// Largest joint step (rad) between checked witness-path samples.
    pub path_step: f64,
    /// One per goal, same order (empty for infeasible variants).
    pub witnesses: Vec<GoalWitness>,
}

/// A configuration that reaches a goal without collision, and a path to it from the start.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalWitness {
    pub goal: usize,
    /// Its TCP pose is the goal pose.
    pub joints: Vec<f64>,
    /// Waypoints from the start to `joints` (first = start, last = `joints`); the joint-linear
    /// segments between them are collision-free at `checked_margin` every `path_step`.
    pub path: Vec<Vec<f64>>,
}

/// A generated scene and its meta description.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    pub scene: SceneFile,
    pub meta: SceneMeta,
}

impl Generated {
    /// The scene file text: pretty JSON with a final newline.
    pub fn scene_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(&self.scene).expect("scene serialises");
        s.push('\n');
        s
    }

    /// The meta file text: pretty JSON with a final newline.
    pub fn meta_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(&self.meta).expect("meta serialises");
        s.push('\n');
        s
    }
}

/// The file stem of scene `index` of a family: `<family>_<NNNN>`.
pub fn scene_stem(family: Family, index: u64) -> String {
    format!("{}_{index:04}", family.name())
}

/// Generates scene `index` of `family` from `seed`, for a scene file that will be written into
/// `out_dir` (the URDF path is written relative to it).
///
/// # Returns
/// The scene and its meta, or [`GenerateError::Exhausted`] when no valid scene was found within
/// `settings.max_attempts` (not seen with the default settings).
pub fn generate(
    family: Family,
    seed: u64,
    index: u64,
    out_dir: &Path,
    settings: &GeneratorSettings,
) -> Result<Generated, GenerateError> {
    settings.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let name = scene_stem(family, index);
    let urdf = relative_path(&settings.urdf, out_dir).map_err(|message| GenerateError::Io {
        path: settings.urdf.clone(),
        message,
    })?;
    let robot = robot_file(urdf);
    let mut last = String::new();
    for _ in 0..settings.max_attempts {
        match attempt(family, &name, &robot, out_dir, settings, &mut rng)? {
            Ok((scene, witnesses, fixtures, clutter)) => {
                let meta = SceneMeta {
                    format: META_FORMAT.to_string(),
                    scene: format!("{name}.json"),
                    family,
                    variant: settings.variant,
                    seed,
                    index,
                    fixtures,
                    clutter,
                    checked_margin: settings.clearance + settings.margin,
                    path_step: settings.path_step,
                    witnesses,
                };
                return Ok(Generated { scene, meta });
            }
            Err(reason) => last = reason,
        }
    }
    Err(GenerateError::Exhausted {
        family,
        seed,
        index,
        attempts: settings.max_attempts,
        last,
    })
}

/// Writes scenes `0..count` of `family` from `seed` into `out_dir` (created if missing) as
/// `<family>_<NNNN>.json` with `<family>_<NNNN>.meta.json` beside each, using the default
/// [`GeneratorSettings`]. Returns the scene paths in index order.
pub fn write_scenes(
    family: Family,
    count: usize,
    seed: u64,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, GenerateError> {
    write_scenes_with(family, count, seed, out_dir, &GeneratorSettings::default())
}

/// The most scenes one [`write_scenes`] call writes (two files each).
pub const MAX_SCENES: usize = 100_000;

/// [`write_scenes`] with explicit settings. Scenes are generated on all cores; the files do not
/// depend on the thread count.
pub fn write_scenes_with(
    family: Family,
    count: usize,
    seed: u64,
    out_dir: &Path,
    settings: &GeneratorSettings,
) -> Result<Vec<PathBuf>, GenerateError> {
    settings.validate()?;
    if count > MAX_SCENES {
        return Err(GenerateError::InvalidSettings {
            problem: format!("count {count} is more than the maximum {MAX_SCENES} scenes per call"),
        });
    }
    std::fs::create_dir_all(out_dir).map_err(|e| GenerateError::Io {
        path: out_dir.to_path_buf(),
        message: format!("cannot create the output folder: {e}"),
    })?;
    let indices: Vec<usize> = (0..count).collect();
    let results = crate::parallel::par_map(&indices, |&i| {
        write_one(family, seed, i as u64, out_dir, settings)
    });
    results.into_iter().collect()
}

fn write_one(
    family: Family,
    seed: u64,
    index: u64,
    out_dir: &Path,
    settings: &GeneratorSettings,
) -> Result<PathBuf, GenerateError> {
    let g = generate(family, seed, index, out_dir, settings)?;
    let stem = scene_stem(family, index);
    let path = out_dir.join(format!("{stem}.json"));
    let meta = out_dir.join(format!("{stem}.meta.json"));
    for (p, text) in [(&path, g.scene_json()), (&meta, g.meta_json())] {
        std::fs::write(p, text).map_err(|e| GenerateError::Io {
            path: p.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(path)
}

// ---- robot and gripper ----

fn identity_pose(position: [f64; 3]) -> PoseFile {
    PoseFile {
        position,
        orientation: [0.0, 0.0, 0.0, 1.0],
    }
}

/// The UR10 with its parallel gripper (see the module documentation).
fn robot_file(urdf: String) -> RobotFile {
    let finger = |name: &str, y: f64| AttachmentFile {
        name: name.to_string(),
        link: "tool0".to_string(),
        pose: identity_pose([0.0, y, 0.11]),
        shape: ShapeFile::Box {
            size: [0.02, 0.015, 0.08],
        },
    };
    RobotFile {
        urdf,
        base: "base_link".to_string(),
        tip: "tool0".to_string(),
        tcp: identity_pose([0.0, 0.0, GRIPPER_TCP_Z]),
        allowed_collisions: vec![
            ["base_link_inertia".to_string(), TABLE.to_string()],
            ["wrist_3_link".to_string(), "gripper_palm".to_string()],
        ],
        attachments: vec![
            AttachmentFile {
                name: "gripper_palm".to_string(),
                link: "tool0".to_string(),
                pose: identity_pose([0.0, 0.0, 0.035]),
                shape: ShapeFile::Box {
                    size: [0.06, 0.11, 0.07],
                },
            },
            finger("gripper_finger_left", 0.04),
            finger("gripper_finger_right", -0.04),
        ],
    }
}

fn table() -> ObjectFile {
    ObjectFile {
        name: TABLE.to_string(),
        pose: identity_pose([0.5, 0.0, -0.025]),
        shape: ShapeFile::Box {
            size: [1.9, 1.6, 0.05],
        },
    }
}

// ---- one attempt ----

/// What one attempt produces: the scene, the witnesses, the fixture and clutter counts.
type Attempt = (SceneFile, Vec<GoalWitness>, usize, usize);

/// State of one attempt: the world grows obstacle by obstacle.
struct Builder<'a> {
    settings: &'a GeneratorSettings,
    world: CollisionWorld,
    ik: UrIk,
    obstacles: Vec<ObjectFile>,
    margin: f64,
}

impl Builder<'_> {
    fn add(&mut self, o: ObjectFile) -> Result<(), GenerateError> {
        self.world
            .add_obstacle(&o.name, o.pose.to_isometry(), &o.shape.to_spec())?;
        self.obstacles.push(o);
        Ok(())
    }

    fn remove_last(&mut self) -> Result<(), GenerateError> {
        let o = self.obstacles.pop().expect("an obstacle to remove");
        self.world.remove_obstacle(&o.name)?;
        Ok(())
    }

    fn valid(&self, q: &[f64]) -> bool {
        self.world.is_valid(q, self.margin)
    }

    /// Whether every sample of the joint-linear path through `waypoints` is valid.
    fn path_valid(&self, waypoints: &[Vec<f64>]) -> bool {
        waypoints.windows(2).all(|w| {
            let steps = segment_steps(&w[0], &w[1], self.settings.path_step);
            (0..=steps).all(|k| {
                let t = k as f64 / steps as f64;
                let q: Vec<f64> = w[0]
                    .iter()
                    .zip(&w[1])
                    .map(|(a, b)| a + t * (b - a))
                    .collect();
                self.valid(&q)
            })
        })
    }
}

/// Number of equal steps so that no joint moves more than `step` in one.
pub fn segment_steps(a: &[f64], b: &[f64], step: f64) -> usize {
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    ((d / step).ceil() as usize).max(1)
}

/// The family's fixtures and goal site.
struct Layout {
    fixtures: Vec<ObjectFile>,
    /// Candidate grasp frames of one site: TCP pose and back-off distance along -approach (m).
    candidates: Vec<(Isometry3<f64>, f64)>,
    /// Where the clutter of shelf and bin stands (table clutter is placed around the site).
    region: Option<Region>,
}

/// A rectangle on a supporting surface: `frame`'s z = 0 plane is the surface, items stand
/// within `x` and `y` (m, in that frame).
#[derive(Debug, Clone, Copy)]
struct Region {
    frame: Isometry3<f64>,
    x: (f64, f64),
    y: (f64, f64),
}

fn attempt(
    family: Family,
    name: &str,
    robot: &RobotFile,
    out_dir: &Path,
    settings: &GeneratorSettings,
    rng: &mut ChaCha8Rng,
) -> Result<Result<Attempt, String>, GenerateError> {
    let home = vec![0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];
    let mut file = SceneFile {
        format: SCENE_FORMAT.to_string(),
        name: name.to_string(),
        robot: robot.clone(),
        start: home.clone(),
        obstacles: vec![table()],
        goals: vec![],
        settings: SettingsFile {
            clearance: settings.clearance,
        },
    };
    // The robot and the table, loaded through the real loader (one joint goal to satisfy it).
    let text = serde_json::to_string(&file)
        .expect("scene serialises")
        .replace(
            "\"goals\":[]",
            &format!("\"goals\":[{{\"joints\":{home:?}}}]"),
        );
    let scene = Scene::from_str(&text, &out_dir.join(format!("{name}.json")))?;
    let world = CollisionWorld::from_scene(&scene)?;
    let ik = UrIk::new(scene.chain.clone(), IkTolerances::default())?;
    let mut b = Builder {
        settings,
        world,
        ik,
        obstacles: vec![table()],
        margin: settings.clearance + settings.margin,
    };

    let layout = layout(family, rng);
    let region = layout.region;
    for o in layout.fixtures {
        b.add(o)?;
    }
    let fixtures = b.obstacles.len();

    // Start.
    let Some(start) = (0..200).find_map(|_| {
        let q = sample_start(rng);
        (b.world.chain().tcp_pose(&q).translation.z > 0.15 && b.valid(&q)).then_some(q)
    }) else {
        return Ok(Err("no valid start among 200 draws".into()));
    };

    // Goals: witnesses first, so that clutter can be rejected against them.
    let wanted = rng.random_range(1..=settings.max_goals);
    let mut candidates = layout.candidates;
    shuffle(&mut candidates, rng);
    let mut goals: Vec<(Isometry3<f64>, GoalWitness)> = Vec::new();
    for (pose, backoff) in candidates {
        if goals.len() == wanted {
            break;
        }
        if let Some(w) = witness(&b, &start, &pose, backoff)? {
            goals.push((pose, w));
        }
    }
    if goals.is_empty() {
        return Ok(Err("no goal candidate with a witness".into()));
    }
    for (i, (_, w)) in goals.iter_mut().enumerate() {
        w.goal = i;
    }

    // Clutter.
    let (lo, hi) = family.clutter_range();
    let count = rng.random_range(lo..=hi);
    let site = goals[0].0.translation.vector;
    let start_tcp = b.world.chain().tcp_pose(&start).translation.vector;
    for k in 0..count {
        let mut placed = false;
        for _ in 0..settings.obstacle_attempts {
            let o = sample_clutter(family, k, region.as_ref(), &site, &start_tcp, rng);
            b.add(o)?;
            if b.valid(&start) && goals.iter().all(|(_, w)| b.path_valid(&w.path)) {
                placed = true;
                break;
            }
            b.remove_last()?;
        }
        if !placed {
            return Ok(Err(format!("clutter obstacle {k} could not be placed")));
        }
    }

    // Variants.
    let mut witnesses: Vec<GoalWitness> = goals.iter().map(|(_, w)| w.clone()).collect();
    let mut poses: Vec<Isometry3<f64>> = goals.iter().map(|(p, _)| *p).collect();
    match settings.variant {
        Variant::Feasible => {}
        Variant::GoalInCollision => {
            for (i, p) in poses.iter().enumerate() {
                let t = p.translation.vector;
                b.add(ObjectFile {
                    name: format!("blocker_{i}"),
                    pose: identity_pose([t.x, t.y, t.z]),
                    shape: ShapeFile::Sphere { radius: 0.06 },
                })?;
            }
            if !b.valid(&start) {
                return Ok(Err("a goal blocker touches the start".into()));
            }
            witnesses.clear();
        }
        Variant::GoalUnreachable => {
            let shoulder = Vector3::new(0.0, 0.0, 0.1273);
            for p in &mut poses {
                let d = p.translation.vector - shoulder;
                let horizontal = Vector3::new(d.x, d.y, 0.0);
                let dir = if horizontal.norm() > 1e-6 {
                    horizontal.normalize()
                } else {
                    Vector3::x()
                };
                let r = rng.random_range(1.9..2.2);
                p.translation.vector = shoulder + dir * r + Vector3::new(0.0, 0.0, d.z.max(0.05));
            }
            witnesses.clear();
        }
    }

    file.start = start;
    file.obstacles = b.obstacles;
    file.goals = poses
        .iter()
        .map(|p| GoalFile {
            pose: PoseFile::from_isometry(p),
        })
        .collect();
    let clutter = file.obstacles.len()
        - fixtures
        - match settings.variant {
            Variant::GoalInCollision => file.goals.len(),
            _ => 0,
        };
    Ok(Ok((file, witnesses, fixtures, clutter)))
}

/// A witness for a goal pose: the valid IK solution nearest to the start whose approach and
/// path from the start are valid, or `None`.
fn witness(
    b: &Builder<'_>,
    start: &[f64],
    pose: &Isometry3<f64>,
    backoff: f64,
) -> Result<Option<GoalWitness>, GenerateError> {
    let solutions = match b.ik.solve(pose, Some(start)) {
        Ok(s) => s,
        Err(prophet_ik::IkError::Unreachable { .. }) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let approach = pose.rotation * Vector3::z();
    for q in solutions.iter() {
        let dist = q
            .iter()
            .zip(start)
            .map(|(a, s)| (a - s) * (a - s))
            .sum::<f64>()
            .sqrt();
        if dist < b.settings.min_goal_distance || !b.valid(q) {
            continue;
        }
        // Walk back along the approach, each waypoint the IK solution nearest the previous one.
        let steps = (backoff / b.settings.approach_step).ceil().max(1.0) as usize;
        let mut back = vec![q.to_vec()];
        let mut ok = true;
        for k in 1..=steps {
            let d = backoff * k as f64 / steps as f64;
            let target = Isometry3::from_parts(
                Translation3::from(pose.translation.vector - approach * d),
                pose.rotation,
            );
            let prev = back.last().expect("a waypoint");
            let next = match b.ik.solve(&target, Some(prev)) {
                Ok(s) if !s.is_empty() => s.get(0).to_vec(),
                _ => {
                    ok = false;
                    break;
                }
            };
            let jump = next
                .iter()
                .zip(prev)
                .map(|(a, p)| (a - p).abs())
                .fold(0.0, f64::max);
            if jump > b.settings.max_approach_jump {
                ok = false;
                break;
            }
            back.push(next);
        }
        if !ok {
            continue;
        }
        let mut path = vec![start.to_vec()];
        path.extend(back.into_iter().rev());
        if b.path_valid(&path) {
            return Ok(Some(GoalWitness {
                goal: 0,
                joints: q.to_vec(),
                path,
            }));
        }
    }
    Ok(None)
}

// ---- sampling ----

fn shuffle<T>(v: &mut [T], rng: &mut ChaCha8Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// Rounds to 0.1 mm (obstacle dimensions and positions, for readable files).
fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

/// Rounds to 1 mm (heights of standing objects, so that half of it is exact at 0.1 mm and the
/// object's bottom stays on its surface after rounding).
fn mm(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// The world position of a point given in `frame`.
fn place(frame: &Isometry3<f64>, local: Vector3<f64>) -> Vector3<f64> {
    (frame * nalgebra::Point3::from(local)).coords
}

fn yaw(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

/// An object posed at `position` with `rotation`, dimensions rounded.
fn object(
    name: String,
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    shape: ShapeFile,
) -> ObjectFile {
    let shape = match shape {
        ShapeFile::Box { size } => ShapeFile::Box { size: size.map(r4) },
        ShapeFile::Sphere { radius } => ShapeFile::Sphere { radius: r4(radius) },
        ShapeFile::Cylinder { radius, length } => ShapeFile::Cylinder {
            radius: r4(radius),
            length: r4(length),
        },
        ShapeFile::Capsule { radius, length } => ShapeFile::Capsule {
            radius: r4(radius),
            length: r4(length),
        },
    };
    ObjectFile {
        name,
        pose: PoseFile {
            position: [r4(position.x), r4(position.y), r4(position.z)],
            orientation: prophet_ik::pose::quaternion_to_xyzw(&rotation),
        },
        shape,
    }
}

/// A TCP orientation whose z axis is `approach`, rolled by `roll` about it.
/// Three grasp candidates at `site` approached roughly along `inward` (horizontal): yaw within
/// `max_yaw` and pitch within 0.15 rad of it, roll 0 or pi/2 (+- 0.2 rad); each with the back-off
/// distance `back` of its witness path.
fn horizontal_candidates(
    rng: &mut ChaCha8Rng,
    site: &nalgebra::Point3<f64>,
    inward: &Vector3<f64>,
    max_yaw: f64,
    back: f64,
) -> Vec<(Isometry3<f64>, f64)> {
    (0..3)
        .map(|_| {
            let a = UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                rng.random_range(-max_yaw..max_yaw),
            ) * UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(inward.cross(&Vector3::z())),
                rng.random_range(-0.15..0.15),
            ) * inward;
            let roll =
                if rng.random_bool(0.5) { 0.0 } else { FRAC_PI_2 } + rng.random_range(-0.2..0.2);
            (
                Isometry3::from_parts(
                    Translation3::from(site.coords),
                    frame_from_approach(a, roll),
                ),
                back,
            )
        })
        .collect()
}

fn frame_from_approach(approach: Vector3<f64>, roll: f64) -> UnitQuaternion<f64> {
    let z = approach.normalize();
    let reference = if z.z.abs() > 0.9 {
        Vector3::x()
    } else {
        Vector3::z()
    };
    let x0 = reference.cross(&z).normalize();
    let y0 = z.cross(&x0);
    let (s, c) = roll.sin_cos();
    let x = x0 * c + y0 * s;
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z]))
}

/// A start configuration: elbow up, tool roughly down or forward, anywhere in front.
fn sample_start(rng: &mut ChaCha8Rng) -> Vec<f64> {
    vec![
        rng.random_range(-1.5..1.5),
        rng.random_range(-2.6..-0.6),
        rng.random_range(0.5..2.6),
        rng.random_range(-2.5..-0.6),
        -FRAC_PI_2 + rng.random_range(-1.0..1.0),
        rng.random_range(-3.1..3.1),
    ]
}

fn layout(family: Family, rng: &mut ChaCha8Rng) -> Layout {
    match family {
        Family::TableLow | Family::TableMedium | Family::TableHigh => table_layout(rng),
        Family::Shelf => shelf_layout(rng),
        Family::Bin => bin_layout(rng),
        Family::Window => window_layout(rng),
    }
}

fn table_layout(rng: &mut ChaCha8Rng) -> Layout {
    let (r, th) = (rng.random_range(0.5..1.0), rng.random_range(-1.0..1.0));
    let site = Vector3::new(
        r * f64::cos(th),
        r * f64::sin(th),
        rng.random_range(0.05..0.30),
    );
    let radial = Vector3::new(th.cos(), th.sin(), 0.0);
    let pose = |a: Vector3<f64>, roll: f64| {
        Isometry3::from_parts(Translation3::from(site), frame_from_approach(a, roll))
    };
    let mut candidates = Vec::new();
    for _ in 0..2 {
        candidates.push((pose(-Vector3::z(), rng.random_range(-3.1..3.1)), 0.12));
        let t: f64 = rng.random_range(0.3..0.8);
        let a = radial * t.sin() - Vector3::z() * t.cos();
        candidates.push((pose(a, rng.random_range(-3.1..3.1)), 0.12));
        let side = yaw(rng.random_range(-0.4..0.4)) * radial;
        let roll = if rng.random_bool(0.5) { 0.0 } else { FRAC_PI_2 } + rng.random_range(-0.2..0.2);
        candidates.push((pose(side, roll), 0.12));
    }
    Layout {
        fixtures: vec![],
        candidates,
        region: None,
    }
}

fn shelf_layout(rng: &mut ChaCha8Rng) -> Layout {
    let d = mm(rng.random_range(0.6..0.8));
    let th: f64 = rng.random_range(-0.6..0.6);
    let width = mm(rng.random_range(0.8..1.0));
    let depth = mm(rng.random_range(0.3..0.4));
    let boards = rng.random_range(2..=3usize);
    let z0 = mm(rng.random_range(0.05..0.25));
    let gap = mm(rng.random_range(0.30..0.38));
    let thick = 0.02;
    let height = z0 + gap * (boards - 1) as f64 + thick / 2.0;
    let frame = Isometry3::from_parts(Translation3::new(d * th.cos(), d * th.sin(), 0.0), yaw(th));
    let put = |name: String, local: Vector3<f64>, shape: ShapeFile| {
        object(name, place(&frame, local), frame.rotation, shape)
    };
    let mut fixtures = Vec::new();
    for i in 0..boards {
        fixtures.push(put(
            format!("shelf_board_{i}"),
            Vector3::new(depth / 2.0, 0.0, z0 + gap * i as f64),
            ShapeFile::Box {
                size: [depth, width, thick],
            },
        ));
    }
    for (side, y) in [("left", 1.0), ("right", -1.0)] {
        fixtures.push(put(
            format!("shelf_side_{side}"),
            Vector3::new(depth / 2.0, y * (width / 2.0 + thick / 2.0), height / 2.0),
            ShapeFile::Box {
                size: [depth, thick, height],
            },
        ));
    }
    fixtures.push(put(
        "shelf_back".to_string(),
        Vector3::new(depth + 0.005, 0.0, height / 2.0),
        ShapeFile::Box {
            size: [0.01, width + 2.0 * thick, height],
        },
    ));
    let compartment = rng.random_range(0..boards - 1);
    let lateral = rng.random_range(-(width / 2.0 - 0.15)..(width / 2.0 - 0.15));
    let inside = rng.random_range(0.08..(depth - 0.12).max(0.09));
    let above = rng.random_range(0.08..0.14);
    let site_local = Vector3::new(
        inside,
        lateral,
        z0 + gap * compartment as f64 + thick / 2.0 + above,
    );
    let site = frame * nalgebra::Point3::from(site_local);
    let region = Region {
        frame: frame * Translation3::new(0.0, 0.0, z0 + gap * compartment as f64 + thick / 2.0),
        x: (0.05, depth - 0.05),
        y: (-(width / 2.0 - 0.05), width / 2.0 - 0.05),
    };
    let inward = frame.rotation * Vector3::x();
    let candidates = horizontal_candidates(rng, &site, &inward, 0.25, inside + 0.12);
    Layout {
        fixtures,
        candidates,
        region: Some(region),
    }
}

fn bin_layout(rng: &mut ChaCha8Rng) -> Layout {
    let (r, th): (f64, f64) = (rng.random_range(0.55..0.85), rng.random_range(-0.8..0.8));
    let yaw_angle = th + rng.random_range(-0.3..0.3);
    let (len, wid) = (
        mm(rng.random_range(0.35..0.5)),
        mm(rng.random_range(0.3..0.4)),
    );
    let wall = mm(rng.random_range(0.15..0.25));
    let t = mm(rng.random_range(0.01..0.02));
    let frame = Isometry3::from_parts(
        Translation3::new(r * th.cos(), r * th.sin(), 0.0),
        yaw(yaw_angle),
    );
    let put = |name: &str, local: Vector3<f64>, size: [f64; 3]| {
        object(
            name.to_string(),
            place(&frame, local),
            frame.rotation,
            ShapeFile::Box { size },
        )
    };
    let fixtures = vec![
        put(
            "bin_bottom",
            Vector3::new(0.0, 0.0, t / 2.0),
            [len + 2.0 * t, wid + 2.0 * t, t],
        ),
        put(
            "bin_wall_far",
            Vector3::new(len / 2.0 + t / 2.0, 0.0, wall / 2.0),
            [t, wid + 2.0 * t, wall],
        ),
        put(
            "bin_wall_near",
            Vector3::new(-len / 2.0 - t / 2.0, 0.0, wall / 2.0),
            [t, wid + 2.0 * t, wall],
        ),
        put(
            "bin_wall_left",
            Vector3::new(0.0, wid / 2.0 + t / 2.0, wall / 2.0),
            [len, t, wall],
        ),
        put(
            "bin_wall_right",
            Vector3::new(0.0, -wid / 2.0 - t / 2.0, wall / 2.0),
            [len, t, wall],
        ),
    ];
    let local = Vector3::new(
        rng.random_range(-(len / 2.0 - 0.09)..(len / 2.0 - 0.09)),
        rng.random_range(-(wid / 2.0 - 0.09)..(wid / 2.0 - 0.09)),
        t + rng.random_range(0.04..0.10),
    );
    let site = frame * nalgebra::Point3::from(local);
    let mut candidates = Vec::new();
    for _ in 0..3 {
        let tilt: f64 = rng.random_range(0.0..0.2);
        let dir = rng.random_range(-3.1..3.1);
        let a = Vector3::new(
            tilt.sin() * f64::cos(dir),
            tilt.sin() * f64::sin(dir),
            -tilt.cos(),
        );
        let backoff = (wall + 0.1 - site.z) / tilt.cos();
        candidates.push((
            Isometry3::from_parts(
                Translation3::from(site.coords),
                frame_from_approach(a, rng.random_range(-3.1..3.1)),
            ),
            backoff,
        ));
    }
    let region = Region {
        frame: frame * Translation3::new(0.0, 0.0, t),
        x: (-len / 2.0 + 0.04, len / 2.0 - 0.04),
        y: (-wid / 2.0 + 0.04, wid / 2.0 - 0.04),
    };
    Layout {
        fixtures,
        candidates,
        region: Some(region),
    }
}

fn window_layout(rng: &mut ChaCha8Rng) -> Layout {
    let d = rng.random_range(0.45..0.65);
    let th: f64 = rng.random_range(-0.5..0.5);
    let (w, h) = (
        mm(rng.random_range(0.28..0.36)),
        2.0 * mm(0.5 * rng.random_range(0.26..0.34)),
    );
    let zc = mm(rng.random_range(0.35..0.6));
    let (thick, wall_w, wall_h) = (0.04, 1.4, 1.1);
    let frame = Isometry3::from_parts(Translation3::new(d * th.cos(), d * th.sin(), 0.0), yaw(th));
    let put = |name: &str, y: f64, z: f64, sy: f64, sz: f64| {
        object(
            name.to_string(),
            place(&frame, Vector3::new(thick / 2.0, y, z)),
            frame.rotation,
            ShapeFile::Box {
                size: [thick, sy, sz],
            },
        )
    };
    let side_w = (wall_w - w) / 2.0;
    let fixtures = vec![
        put(
            "window_left",
            w / 2.0 + side_w / 2.0,
            wall_h / 2.0,
            side_w,
            wall_h,
        ),
        put(
            "window_right",
            -w / 2.0 - side_w / 2.0,
            wall_h / 2.0,
            side_w,
            wall_h,
        ),
        put("window_below", 0.0, (zc - h / 2.0) / 2.0, w, zc - h / 2.0),
        put(
            "window_above",
            0.0,
            (zc + h / 2.0 + wall_h) / 2.0,
            w,
            wall_h - zc - h / 2.0,
        ),
    ];
    let behind = rng.random_range(0.12..0.25);
    let site_local = Vector3::new(
        thick + behind,
        rng.random_range(-(w / 2.0 - 0.1)..(w / 2.0 - 0.1)),
        zc + rng.random_range(-(h / 2.0 - 0.1)..(h / 2.0 - 0.1)),
    );
    let site = frame * nalgebra::Point3::from(site_local);
    let inward = frame.rotation * Vector3::x();
    let candidates = horizontal_candidates(rng, &site, &inward, 0.15, thick + behind + 0.1);
    Layout {
        fixtures,
        candidates,
        region: None,
    }
}

/// Clutter obstacle `k` of a family (see the module documentation for the distributions).
fn sample_clutter(
    family: Family,
    k: usize,
    region: Option<&Region>,
    site: &Vector3<f64>,
    start_tcp: &Vector3<f64>,
    rng: &mut ChaCha8Rng,
) -> ObjectFile {
    let (smin, smax) = family.clutter_size();
    let size = rng.random_range(smin..smax);
    let name = format!("clutter_{k}");
    if let Some(region) = region {
        // Small boxes standing on the shelf board or the bin floor.
        let h = mm(size * rng.random_range(0.5..1.0));
        let local = Vector3::new(
            rng.random_range(region.x.0..region.x.1),
            rng.random_range(region.y.0..region.y.1),
            h / 2.0,
        );
        return object(
            name,
            place(&region.frame, local),
            region.frame.rotation * yaw(rng.random_range(-3.1..3.1)),
            ShapeFile::Box {
                size: [size, size * rng.random_range(0.5..1.0), h],
            },
        );
    }
    let horizontal = loop {
        let c = if rng.random_bool(0.7) {
            let (r, a) = (rng.random_range(0.08..0.45), rng.random_range(-3.1..3.1));
            Vector3::new(site.x + r * f64::cos(a), site.y + r * f64::sin(a), 0.0)
        } else {
            let t = rng.random_range(0.1..0.9);
            let p = start_tcp + (site - start_tcp) * t;
            Vector3::new(
                p.x + rng.random_range(-0.15..0.15),
                p.y + rng.random_range(-0.15..0.15),
                0.0,
            )
        };
        if c.norm() >= 0.3 {
            break c;
        }
    };
    let spin = yaw(rng.random_range(-3.1..3.1));
    match rng.random_range(0..100) {
        0..40 => {
            let h = mm(size * rng.random_range(0.4..1.0));
            let (sx, sy) = (
                size * rng.random_range(0.4..1.0),
                size * rng.random_range(0.4..1.0),
            );
            object(
                name,
                horizontal + Vector3::new(0.0, 0.0, h / 2.0),
                spin,
                ShapeFile::Box { size: [sx, sy, h] },
            )
        }
        40..70 => {
            let l = mm(size);
            let r = 0.5 * size * rng.random_range(0.2..0.5);
            object(
                name,
                horizontal + Vector3::new(0.0, 0.0, l / 2.0),
                spin,
                ShapeFile::Cylinder {
                    radius: r,
                    length: l,
                },
            )
        }
        70..85 => {
            let r = 0.5 * mm(size);
            let z = if rng.random_bool(0.5) {
                r
            } else {
                rng.random_range(r..0.6)
            };
            object(
                name,
                horizontal + Vector3::new(0.0, 0.0, z),
                spin,
                ShapeFile::Sphere { radius: r },
            )
        }
        _ => {
            let r = rng.random_range(0.015..0.04);
            let l = (size * 2.0).max(0.1);
            let z = rng.random_range(0.15..0.7);
            // Horizontal: the capsule's local z turned into the horizontal plane.
            let rotation = spin * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
            object(
                name,
                horizontal + Vector3::new(0.0, 0.0, z),
                rotation,
                ShapeFile::Capsule {
                    radius: r,
                    length: l,
                },
            )
        }
    }
}

// ---- paths ----

/// `target` relative to the folder `from_dir`, `/`-separated. Both are made absolute first
/// (canonical where they exist), so `..` and symbolic links resolve.
pub fn relative_path(target: &Path, from_dir: &Path) -> Result<String, String> {
    let absolute = |p: &Path| -> Result<PathBuf, String> {
        match p.canonicalize() {
            Ok(c) => Ok(c),
            Err(_) => {
                let a = std::path::absolute(p).map_err(|e| e.to_string())?;
                // Canonicalise the longest existing ancestor, then append the rest lexically.
                let mut existing = a.as_path();
                let mut rest = Vec::new();
                while !existing.exists() {
                    rest.push(existing.file_name().map(|n| n.to_os_string()));
                    existing = match existing.parent() {
                        Some(p) => p,
                        None => break,
                    };
                }
                let mut out = existing
                    .canonicalize()
                    .unwrap_or_else(|_| existing.to_path_buf());
                for n in rest.into_iter().rev() {
                    match n {
                        Some(n) if n == ".." => {
                            out.pop();
                        }
                        Some(n) => out.push(n),
                        None => {}
                    }
                }
                Ok(out)
            }
        }
    };
    let t = target
        .canonicalize()
        .map_err(|e| format!("cannot resolve {}: {e}", target.display()))?;
    let f = absolute(from_dir)?;
    let tc: Vec<Component<'_>> = t.components().collect();
    let fc: Vec<Component<'_>> = f.components().collect();
    let common = tc.iter().zip(&fc).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_string(); fc.len() - common];
    parts.extend(
        tc[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    Ok(parts.join("/"))
}
