//! A planning client in a few lines: connect to `prophet serve`, send a joint goal and a pose
//! goal (any of them), print the certified trajectory's summary and the server's statistics.
//!
//! ```text
//! prophet serve --scene scenes/ur10 &
//! cargo run -p prophet-ipc --example ipc_client -- ur10_table_medium_demo
//! ```

use std::time::Duration;

use prophet_ipc::{Client, ClientError, ClientSettings, Goal, Request};

fn main() -> Result<(), ClientError> {
    let scene = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "ur10_table_medium_demo".into());
    let mut client = Client::connect(ClientSettings {
        timeout: Duration::from_secs(5),
        ..Default::default()
    })?;
    let mut request = Request::plan(1, &scene);
    request.push_goal(Goal::joints(&[0.1, -1.4, 1.5, -1.7, -1.57, 0.0]).expect("6 joints"));
    // A TCP pose [x, y, z, qx, qy, qz, qw] (world frame, w last), tried as an alternative.
    request.push_goal(Goal::pose([0.6, 0.2, 0.4, 1.0, 0.0, 0.0, 0.0]));
    request.time_limit = 1.0;
    match client.plan(&request) {
        Ok(t) => println!(
            "request {}: goal {} via {}, {} points, {:.3} s, min clearance {:.4} m, planned in {:.0} us (server {:.0} us)",
            t.id,
            t.goal_index,
            t.source,
            t.points.len(),
            t.duration,
            t.min_clearance,
            t.timings.total_us,
            t.timings.server_us
        ),
        Err(ClientError::Rejected { status, detail, .. }) => {
            println!("request 1: no plan: {} ({detail})", status.kind())
        }
        Err(e) => return Err(e),
    }
    let s = client.stats(2)?;
    println!(
        "server: {} requests, {} solved, {} rejected, in-server p50 {:.0} us",
        s.requests, s.solved, s.rejected, s.latency_p50_us
    );
    Ok(())
}
