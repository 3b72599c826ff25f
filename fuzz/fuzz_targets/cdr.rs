//! ROS 2 `sensor_msgs/msg/MagneticField` CDR payloads.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magcal::telemetry::cdr::decode_magnetic_field;

fuzz_target!(|data: &[u8]| {
    let _ = decode_magnetic_field(data);
});
