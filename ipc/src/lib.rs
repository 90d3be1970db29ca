//! prophet's planning service over iceoryx2: fixed-size zero-copy message types
//! ([`messages`], byte layout in `docs/ipc.md`), their validation ([`decode`]), the server
//! ([`server`]: a worker pool on one request-response port, scene snapshots swapped atomically
//! by updates) and the client library ([`client`]: `Client::plan(&request)` with a timeout).
//!
//! Dependencies point one way: ik <- safety <- policy <- planner <- ipc.

pub mod backoff;
pub mod client;
pub mod decode;
pub mod messages;
pub mod scenes;
pub mod server;
pub mod service;
pub mod stats;
mod turn;

pub use client::{Client, ClientError, ClientSettings, Trajectory};
pub use messages::{Goal, GoalFailureKind, ObstacleUpdate, Request, RequestKind, Response, Status};
pub use scenes::SceneRegistry;
pub use server::{serve, DefaultPlanners, PlannerFactory, ServerHandle, ServerSettings};
pub use service::DEFAULT_SERVICE;
