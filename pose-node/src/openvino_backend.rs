//! The hand models on Intel's OpenVINO (feature `openvino`): its C API loaded at run time from
//! the copy `scripts/setup.sh` installs (or `OPENVINO_DYLIB_PATH`), reading the same ONNX files.
//!
//! On CPUs with AVX512-BF16 or AMX OpenVINO would pick bf16 by itself; the precision is always
//! set explicitly, so `f32` means f32.

use crate::models::{check_arity, Inference, ModelError, ModelOutputs, Precision};
use openvino::{CompiledModel, Core, DeviceType, ElementType, InferRequest, RwPropertyKey, Shape, Tensor};
use std::path::Path;
use std::sync::OnceLock;

static LIBRARY: OnceLock<Result<(), String>> = OnceLock::new();

/// Loads the OpenVINO C library once per process.
fn init_library() -> Result<(), ModelError> {
    let path = crate::models::openvino_library();
    let result = LIBRARY.get_or_init(|| {
        if !path.exists() {
            return Err("the file does not exist".to_owned());
        }
        openvino_sys::library::load_from(path.clone())
    });
    result
        .clone()
        .map_err(|message| ModelError::OpenvinoRuntime { path, message })
}

/// A compiled model shared by the requests made from it.
struct Compiled {
    _model: CompiledModel,
}

// SAFETY: OpenVINO's compiled models are thread-safe (ov::CompiledModel's methods may be
// called from any thread); this one is never even called after its requests are made, only
// kept so that it outlives them.
unsafe impl Sync for Compiled {}

/// One inference request on a compiled model, with its input tensor.
pub struct OpenvinoModel {
    request: InferRequest,
    input: Tensor,
    outputs: Vec<String>,
    // The request runs the compiled model: it lives as long.
    _compiled: std::sync::Arc<Compiled>,
}

impl OpenvinoModel {
    /// Reads and compiles `path` for the CPU with `inference`'s precision and threads.
    pub fn load(path: &Path, n_outputs: usize, inference: Inference) -> Result<Self, ModelError> {
        let mut one = Self::load_many(path, n_outputs, inference, 1)?;
        Ok(one.remove(0))
    }

    /// `copies` requests that can run at the same time (one stream each, `inference.threads`
    /// threads per stream) on one compilation of `path`: compiling takes most of a pose node's
    /// start, so the hands' landmark sessions share one.
    pub fn load_many(
        path: &Path,
        n_outputs: usize,
        inference: Inference,
        copies: usize,
    ) -> Result<Vec<Self>, ModelError> {
        let copies = copies.max(1);
        init_library()?;
        if !path.is_file() {
            return Err(ModelError::Missing(path.to_path_buf()));
        }
        let corrupt = |e: &dyn std::fmt::Display| ModelError::Corrupt {
            path: path.to_path_buf(),
            message: format!("OpenVINO: {e}"),
        };
        let mut core = Core::new().map_err(|e| corrupt(&e))?;
        let precision = match inference.precision {
            // (`auto` and the per-model `bf16-palm` are decided before a model loads: f32 if
            // they were not)
            Precision::F32 | Precision::Auto | Precision::Bf16Palm => "f32",
            Precision::Bf16 => "bf16",
        };
        let threads = (inference.threads.max(1) * copies).to_string();
        let streams = copies.to_string();
        core.set_properties(
            &DeviceType::CPU,
            [
                (RwPropertyKey::HintInferencePrecision, precision),
                (RwPropertyKey::HintPerformanceMode, "LATENCY"),
                (RwPropertyKey::NumStreams, streams.as_str()),
                (RwPropertyKey::InferenceNumThreads, threads.as_str()),
                // The other stages share these cores: no pinning of OpenVINO's threads to them.
                (RwPropertyKey::HintEnableCpuPinning, "NO"),
            ],
        )
        .map_err(|e| corrupt(&e))?;
        let file = path.to_str().ok_or_else(|| corrupt(&"the path is not UTF-8"))?;
        let model = core.read_model_from_file(file, "").map_err(|e| corrupt(&e))?;
        let inputs = model.get_inputs_len().map_err(|e| corrupt(&e))?;
        let n_out = model.get_outputs_len().map_err(|e| corrupt(&e))?;
        check_arity(path, inputs, n_out, n_outputs)?;
        let outputs = (0..n_out)
            .map(|i| model.get_output_by_index(i).and_then(|node| node.get_name()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| corrupt(&e))?;
        let input_shape = model
            .get_input_by_index(0)
            .and_then(|node| node.get_partial_shape())
            .map_err(|e| corrupt(&e))?;
        let mut compiled = core
            .compile_model(&model, DeviceType::CPU)
            .map_err(|e| corrupt(&e))?;
        let requests = (0..copies)
            .map(|_| compiled.create_infer_request())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| corrupt(&e))?;
        let compiled = std::sync::Arc::new(Compiled { _model: compiled });
        // The models take one NHWC float image of a fixed size.
        let dims: Vec<i64> = input_shape.get_dimensions().iter().map(|d| d.get_min()).collect();
        let shape = Shape::new(&dims).map_err(|e| corrupt(&e))?;
        requests
            .into_iter()
            .map(|request| {
                Ok(Self {
                    request,
                    input: Tensor::new(ElementType::F32, &shape).map_err(|e| corrupt(&e))?,
                    outputs: outputs.clone(),
                    _compiled: compiled.clone(),
                })
            })
            .collect()
    }

    /// Runs on one NHWC image of `size` x `size`.
    pub fn run(&mut self, image: &[f32], size: usize) -> Result<ModelOutputs, String> {
        let err = |e: openvino::InferenceError| e.to_string();
        let data = self.input.get_data_mut::<f32>().map_err(err)?;
        if data.len() != image.len() || image.len() != size * size * 3 {
            return Err(format!(
                "the model takes {} values, the image has {} ({size}x{size}x3 expected)",
                data.len(),
                image.len()
            ));
        }
        data.copy_from_slice(image);
        self.request.set_input_tensor(&self.input).map_err(err)?;
        self.request.infer().map_err(err)?;
        let mut out = Vec::with_capacity(self.outputs.len());
        for (i, name) in self.outputs.iter().enumerate() {
            let tensor = self.request.get_output_tensor_by_index(i).map_err(err)?;
            out.push((name.clone(), tensor.get_data::<f32>().map_err(err)?.to_vec()));
        }
        Ok(out)
    }
}
