//! Bad bytes get their own error, never a panic.

use lcm_codec::{DecodeError, Message};
use proptest::prelude::*;
use truetrack_msgs::testschema::tttest::{InnerT, OuterT};
use truetrack_msgs::truetrack::*;
use truetrack_msgs::AnyMessage;

fn sample() -> OuterT {
    OuterT {
        utime: 1,
        n: 1,
        items: vec![InnerT {
            a: 1,
            name: "x".into(),
            v: [1.0, 2.0],
        }],
        m: 1,
        grid: [vec![1], vec![2], vec![3]],
        flags: [true, true],
        raw: vec![7],
        tags: ["a".into(), "b".into()],
        f: 1.0,
        single: InnerT::default(),
        big: vec![0; 40],
    }
}

#[test]
fn wrong_fingerprint() {
    let b = RockerT {
        utime: 1,
        angle: 0.5,
    }
    .encode()
    .unwrap();
    // Same size as imu_t's body would need? No matter: the fingerprint decides.
    match ImuT::decode(&b) {
        Err(DecodeError::WrongFingerprint {
            type_name,
            expected,
            found,
        }) => {
            assert_eq!(type_name, "truetrack.imu_t");
            assert_eq!(expected, ImuT::FINGERPRINT);
            assert_eq!(found, RockerT::FINGERPRINT);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn short_and_over_long_buffers() {
    let b = WheelCmdT {
        utime: 1,
        source_utime: 2,
        velocity: [0.1; 4],
    }
    .encode()
    .unwrap();
    for cut in [0, 3, 8, 20, b.len() - 1] {
        assert!(
            matches!(
                WheelCmdT::decode(&b[..cut]),
                Err(DecodeError::Truncated { .. })
            ),
            "cut {cut}"
        );
    }
    let mut long = b.clone();
    long.extend_from_slice(&[0, 0, 0]);
    assert_eq!(
        WheelCmdT::decode(&long),
        Err(DecodeError::TrailingBytes { extra: 3 })
    );
}

/// Offset of the first string length in `sample()`'s encoding: after the
/// fingerprint (8), utime (8), n (4), then items[0].a (2).
const NAME_LEN_AT: usize = 8 + 8 + 4 + 2;

#[test]
fn bad_strings() {
    let good = sample().encode().unwrap();
    assert_eq!(&good[NAME_LEN_AT..NAME_LEN_AT + 4], &2i32.to_be_bytes());
    let mut b = good.clone();
    b[NAME_LEN_AT..NAME_LEN_AT + 4].copy_from_slice(&0i32.to_be_bytes());
    assert!(matches!(
        OuterT::decode(&b),
        Err(DecodeError::BadString {
            reason: "length is not positive",
            ..
        })
    ));
    let mut b = good.clone();
    b[NAME_LEN_AT + 5] = b'!'; // the NUL
    assert!(matches!(
        OuterT::decode(&b),
        Err(DecodeError::BadString {
            reason: "no NUL terminator",
            ..
        })
    ));
    let mut b = good.clone();
    b[NAME_LEN_AT + 4] = 0xff; // "x" -> invalid UTF-8
    assert!(matches!(
        OuterT::decode(&b),
        Err(DecodeError::BadString {
            reason: "not UTF-8",
            ..
        })
    ));
    let mut b = good;
    b[NAME_LEN_AT..NAME_LEN_AT + 4].copy_from_slice(&i32::MAX.to_be_bytes());
    assert!(matches!(
        OuterT::decode(&b),
        Err(DecodeError::Truncated { .. })
    ));
}

#[test]
fn bad_array_length() {
    let mut b = sample().encode().unwrap();
    b[16..20].copy_from_slice(&(-1i32).to_be_bytes()); // n
    assert_eq!(
        OuterT::decode(&b),
        Err(DecodeError::BadArrayLength {
            member: "items",
            value: -1
        })
    );
    // A huge length must not allocate its way out of memory: it runs out of
    // bytes instead.
    b[16..20].copy_from_slice(&i32::MAX.to_be_bytes());
    assert!(matches!(
        OuterT::decode(&b),
        Err(DecodeError::Truncated { .. })
    ));
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = AnyMessage::decode(&bytes);
        let _ = OuterT::decode(&bytes);
        let _ = DriveStatusT::decode(&bytes);
    }

    #[test]
    fn mutated_messages_never_panic(i in 0usize..400, v in any::<u8>()) {
        let mut b = sample().encode().unwrap();
        let k = i % b.len();
        b[k] = v;
        let _ = OuterT::decode(&b);
    }

    #[test]
    fn round_trip(utime in any::<i64>(), v in prop::array::uniform4(-1e3f64..1e3), fault in "[a-zA-Z0-9 ]{0,40}") {
        let w = WheelCmdT { utime, source_utime: utime ^ 1, velocity: v };
        prop_assert_eq!(WheelCmdT::decode(&w.encode().unwrap()).unwrap(), w);
        let d = DriveStatusT { utime, fault, ..Default::default() };
        prop_assert_eq!(DriveStatusT::decode(&d.encode().unwrap()).unwrap(), d);
    }
}
