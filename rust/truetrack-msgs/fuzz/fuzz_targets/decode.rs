//! Decode arbitrary bytes as every message type; anything but a clean
//! `Ok` or `Err` (a panic, an abort, a huge allocation) is a bug. A decoded
//! message must re-encode to the same bytes.
#![no_main]

use lcm_codec::Message;
use libfuzzer_sys::fuzz_target;
use truetrack_msgs::testschema::tttest::OuterT;
use truetrack_msgs::truetrack::DriveStatusT;

fuzz_target!(|data: &[u8]| {
    if let Ok(Some(any)) = truetrack_msgs::AnyMessage::decode(data) {
        let _ = any.type_name();
    }
    if let Ok(m) = DriveStatusT::decode(data) {
        assert_eq!(m.encode().unwrap(), data);
    }
    if let Ok(m) = OuterT::decode(data) {
        // Booleans decode any non-zero byte as true, so only compare sizes.
        assert_eq!(m.encode().unwrap().len(), data.len());
    }
    // With the fingerprint forced right, the fuzzer reaches the bodies.
    if data.len() >= 8 {
        let mut b = OuterT::FINGERPRINT.to_be_bytes().to_vec();
        b.extend_from_slice(&data[8..]);
        let _ = OuterT::decode(&b);
        let mut b = DriveStatusT::FINGERPRINT.to_be_bytes().to_vec();
        b.extend_from_slice(&data[8..]);
        if let Ok(m) = DriveStatusT::decode(&b) {
            assert_eq!(m.encode().unwrap(), b);
        }
    }
});
