//! The hand models on Intel's OpenVINO (feature `openvino`): its C API loaded at run time from
//! the copy `scripts/setup.sh` installs (or `OPENVINO_DYLIB_PATH`), reading the same ONNX files.
//!
//! On CPUs with AVX512-BF16 or AMX OpenVINO would pick bf16 by itself; the precision is always
//! set explicitly, so `f32` means f32.
//!
//! `mixed` runs a model as the chain of parts the set-up cut from it ([`MIXED_PARTS`]), each
//! compiled in its own precision: OpenVINO's CPU plugin applies one inference precision to a
//! whole compiled model, and its per-node opt-out is not reachable from the C API. Each part
//! writes its output into a tensor that is the next part's input, so nothing is copied between
//! them.

use crate::models::{check_arity, model_part, Inference, ModelError, ModelOutputs, Precision, MIXED_PARTS};
use openvino::{
    CompiledModel, Core, DeviceType, ElementType, InferRequest, Model, Node, RwPropertyKey, Shape, Tensor,
};
use std::path::{Path, PathBuf};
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

/// The compiled models (one per part) shared by the requests made from them.
struct Compiled {
    _models: Vec<CompiledModel>,
}

// SAFETY: OpenVINO's compiled models are thread-safe (ov::CompiledModel's methods may be
// called from any thread); this one is never even called after its requests are made, only
// kept so that it outlives them.
unsafe impl Sync for Compiled {}

/// One inference request per part of a compiled model (one part unless `mixed`), with its
/// input tensor and the tensors that link the parts.
pub struct OpenvinoModel {
    /// Run in order: the first takes the image, the last gives the model's outputs.
    requests: Vec<InferRequest>,
    input: Tensor,
    // Each is one part's output and the next one's input; the requests hold them too.
    _links: Vec<Tensor>,
    outputs: Vec<String>,
    // The requests run the compiled models: they live as long.
    _compiled: std::sync::Arc<Compiled>,
}

/// One part of a model as read: its file, the precision it runs in, its graph.
struct Part {
    path: PathBuf,
    precision: &'static str,
    model: Model,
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
        let corrupt = |path: &Path, e: &dyn std::fmt::Display| ModelError::Corrupt {
            path: path.to_path_buf(),
            message: format!("OpenVINO: {e}"),
        };
        // (`auto` and the per-model `bf16-palm` are decided before a model loads: f32 if they
        // were not)
        let hint = |p: Precision| if p == Precision::Bf16 { "bf16" } else { "f32" };
        let parts: Vec<(PathBuf, &'static str)> = match inference.precision {
            Precision::Mixed => MIXED_PARTS
                .iter()
                .map(|(part, p)| (model_part(path, part), hint(*p)))
                .collect(),
            p => vec![(path.to_path_buf(), hint(p))],
        };
        let mut core = Core::new().map_err(|e| corrupt(path, &e))?;
        let parts = parts
            .into_iter()
            .map(|(path, precision)| {
                if !path.is_file() {
                    return Err(ModelError::Missing(path));
                }
                let file = path
                    .to_str()
                    .ok_or_else(|| corrupt(&path, &"the path is not UTF-8"))?;
                let model = core
                    .read_model_from_file(file, "")
                    .map_err(|e| corrupt(&path, &e))?;
                Ok(Part {
                    path,
                    precision,
                    model,
                })
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        let (first, last) = (&parts[0], &parts[parts.len() - 1]);
        let inputs = first
            .model
            .get_inputs_len()
            .map_err(|e| corrupt(&first.path, &e))?;
        let n_out = last
            .model
            .get_outputs_len()
            .map_err(|e| corrupt(&last.path, &e))?;
        check_arity(path, inputs, n_out, n_outputs)?;
        let outputs = (0..n_out)
            .map(|i| last.model.get_output_by_index(i).and_then(|node| node.get_name()))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| corrupt(&last.path, &e))?;
        let input_shape =
            fixed_shape(first.model.get_input_by_index(0)).map_err(|e| corrupt(&first.path, &e))?;
        // Between two parts: one tensor, the shape of the earlier part's single output.
        let mut link_shapes = Vec::new();
        for pair in parts.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            let ok = a.model.get_outputs_len().ok() == Some(1) && b.model.get_inputs_len().ok() == Some(1);
            if !ok {
                return Err(corrupt(
                    &a.path,
                    &"a part of a mixed model must have one output, feeding the next part's one input",
                ));
            }
            link_shapes.push(fixed_shape(a.model.get_output_by_index(0)).map_err(|e| corrupt(&a.path, &e))?);
        }
        let threads = (inference.threads.max(1) * copies).to_string();
        let streams = copies.to_string();
        let mut compiled = Vec::with_capacity(parts.len());
        for part in &parts {
            core.set_properties(
                &DeviceType::CPU,
                [
                    (RwPropertyKey::HintInferencePrecision, part.precision),
                    (RwPropertyKey::HintPerformanceMode, "LATENCY"),
                    (RwPropertyKey::NumStreams, streams.as_str()),
                    (RwPropertyKey::InferenceNumThreads, threads.as_str()),
                    // The other stages share these cores: no pinning of OpenVINO's threads to them.
                    (RwPropertyKey::HintEnableCpuPinning, "NO"),
                ],
            )
            .map_err(|e| corrupt(&part.path, &e))?;
            compiled.push(
                core.compile_model(&part.model, DeviceType::CPU)
                    .map_err(|e| corrupt(&part.path, &e))?,
            );
        }
        let mut copies_of = Vec::with_capacity(copies);
        for _ in 0..copies {
            let mut requests = compiled
                .iter_mut()
                .map(|c| c.create_infer_request())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| corrupt(path, &e))?;
            let input = Tensor::new(ElementType::F32, &input_shape).map_err(|e| corrupt(path, &e))?;
            let mut links = Vec::with_capacity(link_shapes.len());
            for (k, shape) in link_shapes.iter().enumerate() {
                let link = Tensor::new(ElementType::F32, shape).map_err(|e| corrupt(&parts[k].path, &e))?;
                requests[k]
                    .set_output_tensor(&link)
                    .map_err(|e| corrupt(&parts[k].path, &e))?;
                requests[k + 1]
                    .set_input_tensor(&link)
                    .map_err(|e| corrupt(&parts[k + 1].path, &e))?;
                links.push(link);
            }
            copies_of.push((requests, input, links));
        }
        let compiled = std::sync::Arc::new(Compiled { _models: compiled });
        Ok(copies_of
            .into_iter()
            .map(|(requests, input, links)| Self {
                requests,
                input,
                _links: links,
                outputs: outputs.clone(),
                _compiled: compiled.clone(),
            })
            .collect())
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
        let (first, _) = self.requests.split_first_mut().ok_or("a model without parts")?;
        first.set_input_tensor(&self.input).map_err(err)?;
        for request in &mut self.requests {
            request.infer().map_err(err)?;
        }
        let last = self.requests.last().ok_or("a model without parts")?;
        let mut out = Vec::with_capacity(self.outputs.len());
        for (i, name) in self.outputs.iter().enumerate() {
            let tensor = last.get_output_tensor_by_index(i).map_err(err)?;
            out.push((name.clone(), tensor.get_data::<f32>().map_err(err)?.to_vec()));
        }
        Ok(out)
    }
}

/// The fixed shape of a model's input or output (the models and their parts have no dynamic
/// dimension).
fn fixed_shape(node: Result<Node, openvino::InferenceError>) -> Result<Shape, openvino::InferenceError> {
    let shape = node?.get_partial_shape()?;
    let dims: Vec<i64> = shape.get_dimensions().iter().map(|d| d.get_min()).collect();
    Shape::new(&dims)
}
