//! The two ONNX models (palm detector, landmark model), loaded from where `scripts/setup.sh`
//! installed them, on ONNX Runtime (the default) or OpenVINO (feature `openvino`).

use ort::environment::Environment;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::TensorRef;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use shared_types::config::value_name;
pub use shared_types::config::{InferenceBackend, ModelKind, Precision};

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
    /// The OpenVINO library is missing or unusable.
    #[error("cannot load OpenVINO from {}: {message}; run `scripts/setup.sh` (or set OPENVINO_DYLIB_PATH)", path.display())]
    OpenvinoRuntime {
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
    /// The backend or precision asked for is not available in this build.
    #[error("{0}")]
    Unsupported(String),
    /// Inference failed.
    #[error("inference failed in {model}: {message}")]
    Run {
        /// Which model.
        model: &'static str,
        /// The inference library's message.
        message: String,
    },
}

static RUNTIME: OnceLock<Result<Environment, String>> = OnceLock::new();

/// Loads the ONNX Runtime library once per process (`ORT_DYLIB_PATH` if set, else the copy
/// `scripts/setup.sh` installed) and returns its environment.
pub fn init_runtime() -> Result<&'static Environment, ModelError> {
    let path = std::env::var_os("ORT_DYLIB_PATH")
        .map(PathBuf::from)
        .unwrap_or_else(stage_runtime::paths::onnxruntime_library);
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

/// How a model is run: library, arithmetic, threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Inference {
    /// ONNX Runtime or OpenVINO.
    pub backend: InferenceBackend,
    /// f32 or bf16 (bf16: OpenVINO only).
    pub precision: Precision,
    /// Threads per model (1 leaves the other cores to the other stages).
    pub threads: usize,
}

impl Inference {
    /// The default backend with `threads` threads.
    pub fn threads(threads: usize) -> Self {
        Self {
            threads,
            ..Self::default()
        }
    }

    /// Every backend and precision this build can run, on one thread, the default first.
    pub fn built_in() -> Vec<Self> {
        let mut all = vec![Self::threads(1)];
        if cfg!(feature = "openvino") {
            for precision in [Precision::F32, Precision::Bf16] {
                all.push(Self {
                    backend: InferenceBackend::Openvino,
                    precision,
                    threads: 1,
                });
            }
        }
        all
    }

    /// Whether this build can run it, and if not what to do.
    pub fn check(&self) -> Result<(), ModelError> {
        if self.backend == InferenceBackend::Ort && self.precision != Precision::F32 {
            return Err(ModelError::Unsupported(
                "ONNX Runtime runs these models in f32 only: set precision = \"f32\" or backend = \"openvino\"".into(),
            ));
        }
        if self.backend == InferenceBackend::Openvino && !cfg!(feature = "openvino") {
            return Err(ModelError::Unsupported(
                "this pose-node was built without OpenVINO: rebuild with `cargo build --release --features pose-node/openvino` or use backend = \"ort\"".into(),
            ));
        }
        Ok(())
    }

    /// `ort`, `openvino`, `openvino-bf16`: how the bench and the logs name it.
    pub fn label(&self) -> String {
        let backend = value_name(&self.backend);
        match self.precision {
            Precision::F32 => backend,
            p => format!("{backend}-{}", value_name(&p)),
        }
    }
}

/// One loaded model with its input name and output names.
pub struct Model {
    engine: Engine,
    name: &'static str,
}

enum Engine {
    Ort(OrtModel),
    #[cfg(feature = "openvino")]
    Openvino(crate::openvino_backend::OpenvinoModel),
}

impl Model {
    /// Loads `path`, checking it has one input and `n_outputs` outputs, to run as `inference`
    /// says.
    pub fn load(
        path: &Path,
        name: &'static str,
        n_outputs: usize,
        inference: Inference,
    ) -> Result<Self, ModelError> {
        inference.check()?;
        let engine = match inference.backend {
            InferenceBackend::Ort => Engine::Ort(OrtModel::load(path, n_outputs, inference.threads)?),
            #[cfg(feature = "openvino")]
            InferenceBackend::Openvino => Engine::Openvino(crate::openvino_backend::OpenvinoModel::load(
                path, n_outputs, inference,
            )?),
            #[cfg(not(feature = "openvino"))]
            InferenceBackend::Openvino => unreachable!("refused by Inference::check"),
        };
        Ok(Self { engine, name })
    }

    /// `copies` sessions of one model that can run at the same time (one per hand): built in
    /// parallel on ONNX Runtime, compiled once with a stream per copy on OpenVINO.
    pub fn load_many(
        path: &Path,
        name: &'static str,
        n_outputs: usize,
        inference: Inference,
        copies: usize,
    ) -> Result<Vec<Self>, ModelError> {
        inference.check()?;
        match inference.backend {
            InferenceBackend::Ort => std::thread::scope(|s| {
                let loads: Vec<_> = (0..copies.max(1))
                    .map(|_| s.spawn(|| OrtModel::load(path, n_outputs, inference.threads)))
                    .collect();
                loads
                    .into_iter()
                    .map(|h| {
                        let model = h.join().unwrap_or_else(|_| {
                            Err(ModelError::Run {
                                model: name,
                                message: "its loading thread panicked".into(),
                            })
                        })?;
                        Ok(Self {
                            engine: Engine::Ort(model),
                            name,
                        })
                    })
                    .collect()
            }),
            #[cfg(feature = "openvino")]
            InferenceBackend::Openvino => Ok(crate::openvino_backend::OpenvinoModel::load_many(
                path, n_outputs, inference, copies,
            )?
            .into_iter()
            .map(|m| Self {
                engine: Engine::Openvino(m),
                name,
            })
            .collect()),
            #[cfg(not(feature = "openvino"))]
            InferenceBackend::Openvino => unreachable!("refused by Inference::check"),
        }
    }

    /// Runs the model on an NHWC float image and returns every output as (name, values).
    pub fn run(&mut self, input: &[f32], size: usize) -> Result<ModelOutputs, ModelError> {
        let result = match &mut self.engine {
            Engine::Ort(m) => m.run(input, size),
            #[cfg(feature = "openvino")]
            Engine::Openvino(m) => m.run(input, size),
        };
        result.map_err(|message| ModelError::Run {
            model: self.name,
            message,
        })
    }
}

/// A model on ONNX Runtime.
struct OrtModel {
    session: Session,
    input: String,
    outputs: Vec<String>,
}

impl OrtModel {
    fn load(path: &Path, n_outputs: usize, threads: usize) -> Result<Self, ModelError> {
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
        check_arity(path, session.inputs().len(), session.outputs().len(), n_outputs)?;
        let input = session.inputs()[0].name().to_owned();
        let outputs = session.outputs().iter().map(|o| o.name().to_owned()).collect();
        Ok(Self {
            session,
            input,
            outputs,
        })
    }

    fn run(&mut self, input: &[f32], size: usize) -> Result<ModelOutputs, String> {
        let err = |e: ort::Error| e.to_string();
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

/// A model must have one input and `n_outputs` outputs.
pub(crate) fn check_arity(
    path: &Path,
    inputs: usize,
    outputs: usize,
    n_outputs: usize,
) -> Result<(), ModelError> {
    if inputs != 1 || outputs != n_outputs {
        return Err(ModelError::Corrupt {
            path: path.to_path_buf(),
            message: format!("{inputs} inputs and {outputs} outputs, expected 1 and {n_outputs}"),
        });
    }
    Ok(())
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
