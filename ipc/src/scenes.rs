//! [`SceneRegistry`]: the scenes a server loaded, by name, each an immutable snapshot behind an
//! `Arc`. An update builds a new snapshot from the current one and swaps it in, all or none, so
//! a request sees the scene either wholly before or wholly after an update (requests in flight
//! keep the snapshot they started with).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};

use prophet_safety::scene::{Scene, SceneError};
use prophet_safety::{CollisionWorld, SafetyError};

use crate::decode::{RequestError, Update};
use crate::messages::NAME_LEN;

/// One scene as loaded: the file's start, goals and clearance, and its collision world.
#[derive(Debug)]
pub struct SceneSnapshot {
    pub scene: Scene,
    pub world: CollisionWorld,
    /// 0 as loaded, +1 per applied update request.
    pub revision: u64,
    /// The request (its id and updates) that made this snapshot from the previous one; `None`
    /// as loaded.
    pub made_by: Option<(u64, Vec<Update>)>,
}

/// Why scenes could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{file}: {source}")]
    World {
        file: PathBuf,
        #[source]
        source: SafetyError,
    },
    #[error("{dir}: cannot list the folder: {message}")]
    Folder { dir: PathBuf, message: String },
    #[error("{dir}: no scene files (*.json other than *.meta.json / *.traj.json)")]
    NoScenes { dir: PathBuf },
    #[error("two scenes are named {name:?}: {first} and {second}")]
    DuplicateName {
        name: String,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("{file}: scene name {name:?} is longer than {NAME_LEN} bytes")]
    NameTooLong { file: PathBuf, name: String },
}

impl LoadError {
    /// A short machine-readable name.
    pub fn kind(&self) -> &'static str {
        match self {
            LoadError::Scene(e) => e.kind(),
            LoadError::World { source, .. } => source.kind(),
            LoadError::Folder { .. } => "unreadable_folder",
            LoadError::NoScenes { .. } => "no_scenes",
            LoadError::DuplicateName { .. } => "duplicate_scene_name",
            LoadError::NameTooLong { .. } => "scene_name_too_long",
        }
    }
}

/// The loaded scenes, by name.
#[derive(Debug, Default)]
pub struct SceneRegistry {
    scenes: RwLock<BTreeMap<String, Arc<SceneSnapshot>>>,
    /// Serialises updates (readers never wait for it).
    writer: Mutex<()>,
}

impl SceneRegistry {
    /// Loads a scene file, or every scene file of a folder (`*.json` except `*.meta.json` and
    /// `*.traj.json`), sorted by file name.
    pub fn load(path: &Path) -> Result<SceneRegistry, LoadError> {
        let files = if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| LoadError::Folder {
                    dir: path.to_path_buf(),
                    message: e.to_string(),
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    n.ends_with(".json") && !n.ends_with(".meta.json") && !n.ends_with(".traj.json")
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(LoadError::NoScenes {
                    dir: path.to_path_buf(),
                });
            }
            files
        } else {
            vec![path.to_path_buf()]
        };
        let registry = SceneRegistry::default();
        for f in files {
            let scene = Scene::from_file(&f)?;
            let world = CollisionWorld::from_scene(&scene).map_err(|source| LoadError::World {
                file: f.clone(),
                source,
            })?;
            registry.insert(scene, world)?;
        }
        Ok(registry)
    }

    /// Adds a scene under its `name`.
    pub fn insert(&self, scene: Scene, world: CollisionWorld) -> Result<(), LoadError> {
        if scene.name.len() > NAME_LEN {
            return Err(LoadError::NameTooLong {
                file: scene.path.clone(),
                name: scene.name.clone(),
            });
        }
        let mut map = self.scenes.write().expect("scene registry lock");
        if let Some(old) = map.get(&scene.name) {
            return Err(LoadError::DuplicateName {
                name: scene.name.clone(),
                first: old.scene.path.clone(),
                second: scene.path.clone(),
            });
        }
        map.insert(
            scene.name.clone(),
            Arc::new(SceneSnapshot {
                scene,
                world,
                revision: 0,
                made_by: None,
            }),
        );
        Ok(())
    }

    /// The current snapshot of a scene.
    pub fn get(&self, name: &str) -> Option<Arc<SceneSnapshot>> {
        self.scenes
            .read()
            .expect("scene registry lock")
            .get(name)
            .cloned()
    }

    pub fn names(&self) -> Vec<String> {
        self.scenes
            .read()
            .expect("scene registry lock")
            .keys()
            .cloned()
            .collect()
    }

    pub fn len(&self) -> usize {
        self.scenes.read().expect("scene registry lock").len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Applies `updates` (of request `id`) in order to a copy of the scene and swaps it in; on
    /// the first failing update nothing is applied. Returns the new snapshot.
    ///
    /// A re-sent request is not applied twice: when the current snapshot was made by a request
    /// with the same id and the same updates (nothing applied since), that snapshot is the
    /// answer. (Applying it again would leave the same scene or be refused whole: each update
    /// names its obstacle and sets, not shifts, its pose; see docs/ipc.md.)
    pub fn apply(
        &self,
        name: &str,
        id: u64,
        updates: &[Update],
    ) -> Result<Arc<SceneSnapshot>, RequestError> {
        let _writer = self.writer.lock().expect("scene writer lock");
        let current = self.get(name).ok_or_else(|| RequestError::UnknownScene {
            name: name.to_string(),
        })?;
        if let Some((made_id, made_updates)) = &current.made_by {
            if *made_id == id && made_updates.as_slice() == updates {
                return Ok(current);
            }
        }
        let mut world = current.world.clone();
        for (index, u) in updates.iter().enumerate() {
            let r = match u {
                Update::Add { name, pose, shape } => world.add_obstacle(name, *pose, shape),
                Update::Move { name, pose } => world.move_obstacle(name, *pose),
                Update::Remove { name } => world.remove_obstacle(name),
            };
            r.map_err(|e| RequestError::BadUpdate {
                index,
                message: e.to_string(),
            })?;
        }
        let next = Arc::new(SceneSnapshot {
            scene: current.scene.clone(),
            world,
            revision: current.revision + 1,
            made_by: Some((id, updates.to_vec())),
        });
        self.scenes
            .write()
            .expect("scene registry lock")
            .insert(name.to_string(), next.clone());
        Ok(next)
    }
}
