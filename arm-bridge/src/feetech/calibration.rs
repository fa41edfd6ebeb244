//! LeRobot's calibration of an SO-100/SO-101 (what `lerobot-calibrate` writes, one JSON file
//! per arm): per motor its id, drive mode, homing offset and the range of motion recorded, in
//! encoder ticks. An arm calibrated for LeRobot is driven here as it is: the same offsets and
//! limits written to the servos, and joint angles as LeRobot's degree mode reads them, 0 at
//! the middle of the recorded range ([`Calibration::degrees`]).

use super::protocol::TICKS_PER_TURN;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The SO-100/SO-101 follower's motors in LeRobot's names, in joint order (ids 1..6).
pub const MOTORS: [&str; 6] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow_flex",
    "wrist_flex",
    "wrist_roll",
    "gripper",
];

/// One motor's calibration, as LeRobot writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorCalibration {
    /// The servo's id on the bus.
    pub id: u8,
    /// LeRobot's drive mode (Feetech arms: 0; LeRobot does not apply it to them).
    pub drive_mode: u8,
    /// Written to the servo's Homing_Offset: the middle pose reads 2047.
    pub homing_offset: i32,
    /// The lowest position of the range of motion, ticks.
    pub range_min: u16,
    /// The highest, ticks.
    pub range_max: u16,
}

/// A whole arm's calibration, motors in joint order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Calibration {
    /// [`MOTORS`]' calibrations.
    pub motors: [MotorCalibration; 6],
}

/// Why a calibration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file could not be read.
    #[error("cannot read the calibration {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not LeRobot's format.
    #[error("{path} is not a LeRobot calibration file ({reason}); `lerobot-calibrate --robot.type=so100_follower` writes one, under ~/.cache/huggingface/lerobot/calibration/robots/")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A motor's values cannot be right.
    #[error("{path}: motor `{motor}`: {reason}; calibrate the arm again with `lerobot-calibrate`")]
    Motor {
        /// The file.
        path: String,
        /// The motor.
        motor: &'static str,
        /// What is wrong.
        reason: String,
    },
}

impl Calibration {
    /// Reads and checks a LeRobot calibration file.
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and checks the text of a calibration file (`path` names it in errors).
    pub fn parse(text: &str, path: &str) -> Result<Self, CalibrationError> {
        let format = |reason: String| CalibrationError::Format {
            path: path.to_owned(),
            reason,
        };
        let mut by_name: BTreeMap<String, MotorCalibration> =
            serde_json::from_str(text).map_err(|e| format(e.to_string()))?;
        let mut motors = Vec::with_capacity(6);
        for name in MOTORS {
            let m = by_name
                .remove(name)
                .ok_or_else(|| format(format!("no motor `{name}`")))?;
            let bad = |reason: String| CalibrationError::Motor {
                path: path.to_owned(),
                motor: name,
                reason,
            };
            if m.id == 0 || m.id > super::protocol::MAX_ID {
                return Err(bad(format!("id {} is not a servo id (1..252)", m.id)));
            }
            if m.range_max >= TICKS_PER_TURN || m.range_min >= m.range_max {
                return Err(bad(format!(
                    "range {}..{} is not a range of motion within one turn (0..4095, min below max)",
                    m.range_min, m.range_max
                )));
            }
            if m.homing_offset.abs() > 2047 {
                return Err(bad(format!(
                    "homing offset {} does not fit the servo's register (-2047..2047)",
                    m.homing_offset
                )));
            }
            motors.push(m);
        }
        if let Some(extra) = by_name.keys().next() {
            return Err(format(format!(
                "motor `{extra}` is not one of the SO-100/SO-101 follower's ({})",
                MOTORS.join(", ")
            )));
        }
        let motors: [MotorCalibration; 6] = motors.try_into().expect("six motors");
        for (i, a) in motors.iter().enumerate() {
            if let Some(b) = motors[i + 1..].iter().find(|b| b.id == a.id) {
                return Err(format(format!("two motors have id {} ({a:?}, {b:?})", a.id)));
            }
        }
        Ok(Self { motors })
    }

    /// The file's text, as LeRobot writes it.
    pub fn to_json(&self) -> String {
        let map: BTreeMap<&str, MotorCalibration> = MOTORS.iter().copied().zip(self.motors).collect();
        // LeRobot keeps the motors in joint order
        let mut text = String::from("{\n");
        for (i, name) in MOTORS.iter().enumerate() {
            let m = &map[name];
            text += &format!(
                "    \"{name}\": {{\n        \"id\": {},\n        \"drive_mode\": {},\n        \"homing_offset\": {},\n        \"range_min\": {},\n        \"range_max\": {}\n    }}{}\n",
                m.id,
                m.drive_mode,
                m.homing_offset,
                m.range_min,
                m.range_max,
                if i + 1 < MOTORS.len() { "," } else { "" }
            );
        }
        text + "}\n"
    }

    /// The servo ids in joint order.
    pub fn ids(&self) -> [u8; 6] {
        self.motors.map(|m| m.id)
    }

    /// Motor `j`'s position (ticks, as Present_Position reads after the homing offset) in
    /// LeRobot's degree mode: 0 at the middle of the range, 360 degrees a turn.
    pub fn degrees(&self, j: usize, ticks: u16) -> f64 {
        let m = &self.motors[j];
        let mid = (f64::from(m.range_min) + f64::from(m.range_max)) / 2.0;
        (f64::from(ticks) - mid) * 360.0 / f64::from(TICKS_PER_TURN - 1)
    }

    /// The position (ticks) of motor `j` at `degrees`, within its range.
    pub fn ticks(&self, j: usize, degrees: f64) -> u16 {
        let m = &self.motors[j];
        let mid = (f64::from(m.range_min) + f64::from(m.range_max)) / 2.0;
        let t = mid + degrees * f64::from(TICKS_PER_TURN - 1) / 360.0;
        if t.is_finite() {
            t.round().clamp(f64::from(m.range_min), f64::from(m.range_max)) as u16
        } else {
            mid.round() as u16
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEROBOT: &str = r#"{
    "shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": -1470, "range_min": 758, "range_max": 3292},
    "shoulder_lift": {"id": 2, "drive_mode": 0, "homing_offset": 1405, "range_min": 612, "range_max": 3401},
    "elbow_flex": {"id": 3, "drive_mode": 0, "homing_offset": 1489, "range_min": 875, "range_max": 3110},
    "wrist_flex": {"id": 4, "drive_mode": 0, "homing_offset": -1406, "range_min": 944, "range_max": 3323},
    "wrist_roll": {"id": 5, "drive_mode": 0, "homing_offset": 1800, "range_min": 0, "range_max": 4095},
    "gripper": {"id": 6, "drive_mode": 0, "homing_offset": 1347, "range_min": 2035, "range_max": 3482}
}"#;

    #[test]
    fn a_lerobot_file_reads_and_degrees_round_trip() {
        let c = Calibration::parse(LEROBOT, "t.json").unwrap();
        assert_eq!(c.ids(), [1, 2, 3, 4, 5, 6]);
        assert_eq!(c.motors[0].homing_offset, -1470);
        assert!(
            c.degrees(0, 2025).abs() < 0.1,
            "the middle of 758..3292 is 0 degrees"
        );
        for d in [-90.0, -12.5, 0.0, 45.0] {
            assert!((c.degrees(0, c.ticks(0, d)) - d).abs() < 0.1);
        }
        // beyond the range: its end
        assert_eq!(c.ticks(0, 179.0), 3292);
        assert_eq!(Calibration::parse(&c.to_json(), "again").unwrap(), c);
    }

    #[test]
    fn a_malformed_file_is_refused_with_what_is_wrong() {
        let cases = [
            ("[]", "not a LeRobot calibration file"),
            (
                &LEROBOT.replace("\"gripper\"", "\"jaw\"") as &str,
                "no motor `gripper`",
            ),
            (
                &LEROBOT.replace("\"range_min\": 2035", "\"range_min\": 3600"),
                "range 3600..3482",
            ),
            (&LEROBOT.replace("\"id\": 6", "\"id\": 5"), "two motors have id 5"),
            (&LEROBOT.replace("-1470", "-3000"), "homing offset -3000"),
            (
                &LEROBOT.replace(
                    "\"drive_mode\": 0, \"homing_offset\": 1347",
                    "\"homing_offset\": 1347",
                ),
                "missing field `drive_mode`",
            ),
        ];
        for (text, want) in cases {
            let e = Calibration::parse(text, "cal.json").expect_err(want).to_string();
            assert!(e.contains(want), "{e:?} should say {want:?}");
        }
    }
}
