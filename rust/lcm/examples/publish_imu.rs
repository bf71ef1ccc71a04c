//! Publish a slow sine on ROVER_IMU and ROVER_ROCKER at 20 Hz, for
//! looking at lcm-spy by hand: `cargo run -p lcm --example publish_imu [URL]`.

use std::time::Duration;

use lcm::{Channel, Lcm};
use truetrack_msgs::truetrack::{ImuT, RockerT};

fn main() -> Result<(), lcm::Error> {
    let url = std::env::args().nth(1);
    let lcm = Lcm::new(url.as_deref())?;
    let (imu, rocker) = (Channel::new("ROVER_IMU")?, Channel::new("ROVER_ROCKER")?);
    for k in 0..i64::MAX {
        let t = k as f64 * 0.05;
        lcm.publish_message(
            &imu,
            &ImuT {
                utime: k * 50_000,
                roll: 0.1 * t.sin(),
                pitch: 0.05 * t.cos(),
                yaw: 0.0,
            },
        )?;
        lcm.publish_message(
            &rocker,
            &RockerT {
                utime: k * 50_000,
                angle: 0.08 * (0.7 * t).sin(),
            },
        )?;
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}
