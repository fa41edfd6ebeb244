//! The two ONNX models (palm detector, landmark model) on ONNX Runtime, loaded from where
//! `scripts/setup.sh` installed them.

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::TensorRef;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub use shared_types::config::ModelKind;

/// The file names of (palm detector, landmark model) of a model pair.
pub fn model_files(kind: ModelKind) -> (&'static str, &'static str) {
    match kind {
        ModelKind::Full => ("palm_detection_full.onnx", "hand_landmark_full.onnx"),
        ModelKind::Lite => ("palm_detection_lite.onnx", "hand_landmark_lite.onnx"),
    }
}

/// A model could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The ONNX Runtime library is missing or unusable.
    #[error("cannot load ONNX Runtime from {}: {message}; run `scripts/setup.sh` (or set ORT_DYLIB_PATH)", path.display())]
    Runtime {
        /// Where it was looked for.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The model file is missing.
    #[error("model file {} not found: run `scripts/setup.sh` to convert MediaPipe's hand models", .0.display())]
    Missing(PathBuf),
    /// The model file is not a model with the expected inputs and outputs.
    #[error("model file {} is corrupt or not the MediaPipe model expected ({message}); delete it and run `scripts/setup.sh`", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// Inference failed.
    #[error("inference failed in {model}: {message}")]
    Run {
        /// Which model.
        model: &'static str,
        /// ONNX Runtime's message.
        message: String,
    },
}

static RUNTIME: OnceLock<Result<Environment, String>> = OnceLock::new();

/// Loads the ONNX Runtime library once per process (`ORT_DYLIB_PATH` if set, else the copy
/// `scripts/setup.sh` installed) and returns its environment.
pub fn init_runtime() -> Result<&'static Environment, ModelError> {
    let path = std::env::var_os("ORT_DYLIB_PATH")
        .map(PathBuf::from)
        .unwrap_or_else(shared_types::paths::onnxruntime_library);
    let result = RUNTIME.get_or_init(|| {
        if !path.is_file() {
            return Err("the file does not exist".to_owned());
        }
        let builder = ort::init_from(&path).map_err(|e| e.to_string())?;
        builder
            .with_name("rgbd-teleop")
            .build()
            .map_err(|e| e.to_string())
    });
    result.as_ref().map_err(|message| ModelError::Runtime {
        path,
        message: message.clone(),
    })
}

/// One loaded model with its input name and output names.
pub struct Model {
    session: Session,
    input: String,
    outputs: Vec<String>,
    name: &'static str,
}

impl Model {
    /// Loads `path`, checking it has one input and `n_outputs` outputs; inference uses
    /// `threads` threads (1 leaves the other cores to the other stages).
    pub fn load(
        path: &Path,
        name: &'static str,
        n_outputs: usize,
        threads: usize,
    ) -> Result<Self, ModelError> {
        let env = init_runtime()?;
        if !path.is_file() {
            return Err(ModelError::Missing(path.to_path_buf()));
        }
        let corrupt = |message: String| ModelError::Corrupt {
            path: path.to_path_buf(),
            message,
        };
        let builder = Session::builder(env).map_err(|e| corrupt(e.to_string()))?;
        let builder = builder
            .with_intra_threads(threads.max(1))
            .map_err(|e| corrupt(e.to_string()))?;
        let builder = builder
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(|e| corrupt(e.to_string()))?;
        let mut builder = builder.with_flush_to_zero().map_err(|e| corrupt(e.to_string()))?;
        let session = builder
            .commit_from_file(path)
            .map_err(|e| corrupt(e.to_string()))?;
        if session.inputs().len() != 1 || session.outputs().len() != n_outputs {
            return Err(corrupt(format!(
                "{} inputs and {} outputs, expected 1 and {n_outputs}",
                session.inputs().len(),
                session.outputs().len()
            )));
        }
        let input = session.inputs()[0].name().to_owned();
        let outputs = session.outputs().iter().map(|o| o.name().to_owned()).collect();
        Ok(Self {
            session,
            input,
            outputs,
            name,
        })
    }

    /// Runs the model on an NHWC float image and returns every output as (name, values).
    pub fn run(&mut self, input: &[f32], size: usize) -> Result<ModelOutputs, ModelError> {
        let err = |e: ort::Error| ModelError::Run {
            model: self.name,
            message: e.to_string(),
        };
        let tensor = TensorRef::from_array_view(([1usize, size, size, 3], input)).map_err(err)?;
        let outputs = self
            .session
            .run(ort::inputs![self.input.as_str() => tensor])
            .map_err(err)?;
        let mut out = Vec::with_capacity(self.outputs.len());
        for name in &self.outputs {
            let (_, data) = outputs[name.as_str()].try_extract_tensor::<f32>().map_err(err)?;
            out.push((name.clone(), data.to_vec()));
        }
        Ok(out)
    }
}

/// A model's outputs: (name, values) in the model's order.
pub type ModelOutputs = Vec<(String, Vec<f32>)>;

/// Picks the output called `name` with `len` values.
pub fn output<'a>(
    outputs: &'a [(String, Vec<f32>)],
    name: &str,
    len: usize,
    model: &Path,
) -> Result<&'a [f32], ModelError> {
    outputs
        .iter()
        .find(|(n, v)| n == name && v.len() == len)
        .map(|(_, v)| v.as_slice())
        .ok_or_else(|| ModelError::Corrupt {
            path: model.to_path_buf(),
            message: format!("no output `{name}` with {len} values"),
        })
}
