//! Driving the correspondence's calibration wizard from the supervisor's side: the demo, the
//! console and `teleop calibrate` send the same requests a person's buttons would.

use shared_types::calibration::{CalibrationRequest, WizardAction};
use transport::{StreamPublisher, TeleopNode, TransportError};

/// Sends wizard requests, each with a fresh id.
pub struct WizardClient {
    publisher: StreamPublisher<CalibrationRequest>,
    next_id: u64,
}

impl WizardClient {
    /// A client on `node`'s domain.
    pub fn new(node: &TeleopNode) -> Result<Self, TransportError> {
        Ok(Self {
            publisher: StreamPublisher::new(node)?,
            // ids differ between clients and runs: the wizard ignores a repeated id only
            next_id: (stage_runtime::time::monotonic_ns() << 8) | u64::from(std::process::id() & 0xff),
        })
    }

    /// Sends `action` (three times: the wizard handles it once), with the timing for a start.
    pub fn send(
        &mut self,
        action: WizardAction,
        countdown_s: f64,
        stroke_s: f64,
    ) -> Result<u64, TransportError> {
        self.next_id += 1;
        let mut req = CalibrationRequest::new(action, self.next_id);
        req.countdown_s = countdown_s as f32;
        req.stroke_s = stroke_s as f32;
        for _ in 0..3 {
            self.publisher.publish(&req)?;
        }
        Ok(self.next_id)
    }
}
