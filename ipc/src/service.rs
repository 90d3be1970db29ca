//! The iceoryx2 service both sides open: its name and its quality-of-service settings (server and
//! clients open it with the same settings, so whichever starts first creates it).

use iceoryx2::node::Node;
use iceoryx2::prelude::ServiceName;
use iceoryx2::service::port_factory::request_response::PortFactory;

use crate::messages::{Request, Response, MAX_CHUNKS};

/// The default service name (`prophet serve --service`).
pub const DEFAULT_SERVICE: &str = "prophet/plan";

/// Requests one client may have in flight at once.
pub const MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 4;
/// Clients, servers and nodes the service admits (two servers so that a restarted server can
/// come up while the dead one's port is being cleaned up).
pub const MAX_CLIENTS: usize = 32;
pub const MAX_SERVERS: usize = 2;
pub const MAX_NODES: usize = 48;

/// The request-response port factory of the planning service.
pub type PlanService<S> = PortFactory<S, Request, (), Response, ()>;

/// Why the service could not be opened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    #[error("invalid service name {name:?}: {message}")]
    BadName { name: String, message: String },
    #[error("cannot create the iceoryx2 node: {0}")]
    Node(String),
    #[error("cannot open or create service {name:?}: {message}")]
    Open { name: String, message: String },
    #[error("cannot create the {port} port of service {name:?}: {message}")]
    Port {
        port: &'static str,
        name: String,
        message: String,
    },
}

impl ServiceError {
    /// A short machine-readable name.
    pub fn kind(&self) -> &'static str {
        match self {
            ServiceError::BadName { .. } => "bad_service_name",
            ServiceError::Node(_) => "node_failed",
            ServiceError::Open { .. } => "service_unavailable",
            ServiceError::Port { .. } => "port_failed",
        }
    }
}

/// Sets iceoryx2's own log level from `IOX2_LOG_LEVEL`, by default `Error` (its warning that
/// no config file was found, on every start, is noise: the defaults are what we use).
pub fn init_iceoryx_logging() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

/// The service name as iceoryx2 takes it.
pub fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(|e| ServiceError::BadName {
        name: name.to_string(),
        message: format!("{e:?}"),
    })
}

/// Opens the planning service `name`, creating it when it does not exist yet.
pub fn open_or_create<S: iceoryx2::service::Service>(
    node: &Node<S>,
    name: &str,
) -> Result<PlanService<S>, ServiceError> {
    node.service_builder(&service_name(name)?)
        .request_response::<Request, Response>()
        .max_active_requests_per_client(MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_response_buffer_size(MAX_CHUNKS)
        .max_servers(MAX_SERVERS)
        .max_clients(MAX_CLIENTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| ServiceError::Open {
            name: name.to_string(),
            message: format!("{e:?}"),
        })
}
