//! Prints the [`RobotSignature`] of a chain as JSON, the `robot` field of a checkpoint's
//! `policy.json` (the trainer writes it since session 6; this adds it to an older manifest):
//! `cargo run -p prophet-policy --example robot_signature -- URDF BASE TIP`.

use prophet_ik::RobotModel;
use prophet_policy::robot_signature::RobotSignature;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [urdf, base, tip] = args.as_slice() else {
        return Err("usage: robot_signature URDF BASE TIP".into());
    };
    let chain = RobotModel::from_urdf_file(urdf)?.chain(base, tip)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&RobotSignature::of(&chain))?
    );
    Ok(())
}
