//! The contract's readers take any bytes and any file: every message validator and the
//! calibration reader either accept or say what is wrong, never panic.

use shared_types::frame::FrameHeader;
use shared_types::hands::HandPoses;
use shared_types::MESSAGE_VERSION;

/// Any bytes as a message of type `T` (every field of the stream messages is an integer or a
/// float, so any bit pattern is a value).
fn from_bytes<T: Default + Copy>(bytes: &[u8]) -> T {
    let mut msg = T::default();
    let n = bytes.len().min(std::mem::size_of::<T>());
    // SAFETY: `msg` is a plain `repr(C)` struct of integers, floats and byte arrays (its tags
    // are `u8`s, never Rust enums or bools), so writing any bytes over it leaves a valid value;
    // at most `size_of::<T>()` bytes are written.
    unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut msg as *mut T).cast::<u8>(), n) };
    msg
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, ..Default::default() })]

    /// The validators of every stream message take any bytes: valid or a clear error, no panic.
    #[test]
    fn message_validators_take_any_bytes(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..4096), version_ok in proptest::prelude::any::<bool>()) {
        let mut bytes = bytes;
        if version_ok && bytes.len() >= 4 {
            bytes[..4].copy_from_slice(&MESSAGE_VERSION.to_ne_bytes());
        }
        let checks: Vec<Result<(), shared_types::MessageError>> = vec![
            from_bytes::<HandPoses>(&bytes).validate(),
            from_bytes::<shared_types::command::ArmCommands>(&bytes).validate(),
            from_bytes::<shared_types::arm::ArmStates>(&bytes).validate(),
            from_bytes::<shared_types::calibration::CalibrationStatus>(&bytes).validate(),
            from_bytes::<shared_types::calibration::CalibrationRequest>(&bytes).validate(),
            from_bytes::<shared_types::operator::OperatorStatus>(&bytes).validate(),
            from_bytes::<shared_types::control::SupervisorRequest>(&bytes).validate(),
        ];
        for r in checks {
            if let Err(e) = r {
                proptest::prop_assert!(!e.to_string().is_empty());
            }
        }
        let header: FrameHeader = from_bytes(&bytes);
        let payload = vec![0u8; (bytes.len() * 97) % 20_000];
        if let Err(e) = shared_types::frame::FrameView::parse(&header, &payload) {
            proptest::prop_assert!(!e.to_string().is_empty());
        }
    }

    /// The calibration reader takes any mutation of a real calibration file: valid or a clear
    /// error, no panic.
    #[test]
    fn the_calibration_reader_takes_any_mutation(edits in proptest::collection::vec((0.0f64..1.0, proptest::prelude::any::<char>()), 1..8)) {
        let good = include_str!("data/calibration.json");
        let mut text: Vec<char> = good.chars().collect();
        for (at, c) in &edits {
            let i = ((*at * text.len() as f64) as usize).min(text.len() - 1);
            text[i] = *c;
        }
        let text: String = text.into_iter().collect();
        let p = std::env::temp_dir().join(format!("fuzz_cal_{}.json", std::process::id()));
        std::fs::write(&p, text).unwrap();
        match std::panic::catch_unwind(|| shared_types::calibration::Calibration::load(&p)) {
            Ok(Ok(cal)) => proptest::prop_assert!(cal.validate().is_ok()),
            Ok(Err(e)) => proptest::prop_assert!(!e.to_string().is_empty()),
            Err(_) => proptest::prop_assert!(false, "the calibration reader panicked"),
        }
    }
}
