//! Import of a circmesh ONNX model: metadata, exact graph check, typed weights.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use prost::Message;

use super::anchors::AnchorGrid;
use super::config::{ModelConfig, ARCHITECTURE, CONFIG_KEY, FORMAT_VERSION};
use super::onnx::{data_type, ModelProto, NodeProto, TensorProto};
use super::weights::{expected_pe_freq, Dense, Weights};

/// Default-domain opsets accepted: the contract exports opset 17; the ops used have the same
/// semantics from 13 (axes as inputs of ReduceSum/Unsqueeze) through 21.
const OPSET_RANGE: std::ops::RangeInclusive<i64> = 13..=21;

/// Why a model file was refused. Every message is one line naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model file {path}: cannot read: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("model file {path}: corrupted/truncated ONNX ({reason})")]
    Corrupt { path: String, reason: String },
    #[error("model file {path}: not a circmesh model ({reason})")]
    NotCircmesh { path: String, reason: String },
    #[error("model file {path}: {reason}")]
    Invalid { path: String, reason: String },
}

/// A loaded, checked `circnet-star-v1` model.
#[derive(Debug, Clone)]
pub struct Model {
    pub config: ModelConfig,
    pub anchors: AnchorGrid,
    pub weights: Weights,
    /// Default-domain opset of the file.
    pub opset: i64,
}

/// Largest model file read: the shipped model is a few MB and the contract's widths cap a
/// model far below this, so a larger file is not a model (an endless file or a device).
pub const MAX_MODEL_BYTES: u64 = 256 << 20;

impl Model {
    /// Reads and checks a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let io_err = |source| ModelError::Io {
            path: label.clone(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io_err)?;
        let meta = file.metadata().map_err(io_err)?;
        if !meta.is_file() {
            return Err(ModelError::Invalid {
                path: label.clone(),
                reason: "not a regular file".into(),
            });
        }
        if meta.len() > MAX_MODEL_BYTES {
            return Err(ModelError::Invalid {
                path: label.clone(),
                reason: format!(
                    "{} bytes; circmesh models are at most {} MB",
                    meta.len(),
                    MAX_MODEL_BYTES >> 20
                ),
            });
        }
        // read at most the cap even if the file grows while it is read
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        std::io::Read::read_to_end(
            &mut std::io::Read::take(file, MAX_MODEL_BYTES + 1),
            &mut bytes,
        )
        .map_err(io_err)?;
        if bytes.len() as u64 > MAX_MODEL_BYTES {
            return Err(ModelError::Invalid {
                path: label.clone(),
                reason: "grew past the size cap while being read".into(),
            });
        }
        Model::from_bytes(&bytes, &label)
    }

    /// Checks a model held in memory; `label` names it in error messages.
    pub fn from_bytes(bytes: &[u8], label: &str) -> Result<Model, ModelError> {
        let proto = ModelProto::decode(bytes).map_err(|e| ModelError::Corrupt {
            path: label.to_string(),
            reason: one_line(e.to_string()),
        })?;
        Model::from_proto(&proto, label)
    }

    /// Checks a decoded ONNX model.
    pub fn from_proto(proto: &ModelProto, label: &str) -> Result<Model, ModelError> {
        let not_circmesh = |reason: String| ModelError::NotCircmesh {
            path: label.to_string(),
            reason: one_line(reason),
        };
        let invalid = |reason: String| ModelError::Invalid {
            path: label.to_string(),
            reason: one_line(reason),
        };

        let meta = proto
            .metadata_props
            .iter()
            .find(|e| e.key == CONFIG_KEY)
            .ok_or_else(|| not_circmesh(format!("missing metadata {CONFIG_KEY}")))?;
        let config = parse_config(&meta.value).map_err(invalid)?;

        let opset = proto
            .opset_import
            .iter()
            .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
            .map(|o| o.version)
            .ok_or_else(|| invalid("no default-domain opset_import".into()))?;
        if !OPSET_RANGE.contains(&opset) {
            return Err(invalid(format!(
                "opset {opset} unsupported (expected 17; accepted {}..={})",
                OPSET_RANGE.start(),
                OPSET_RANGE.end()
            )));
        }
        let graph = proto
            .graph
            .as_ref()
            .ok_or_else(|| not_circmesh("no graph".into()))?;
        let weights = check_graph(graph, &config).map_err(|e| invalid(format!("graph: {e}")))?;
        Ok(Model {
            anchors: AnchorGrid::from_config(&config.anchors),
            config,
            weights,
            opset,
        })
    }

    /// The default detection threshold from the metadata.
    pub fn threshold(&self) -> f32 {
        self.config.threshold as f32
    }

    /// Number of neighbours per patch.
    pub fn k(&self) -> usize {
        self.config.k
    }
}

/// Reasons quote names and strings from the file: escape control characters so the message
/// stays one line.
fn one_line(reason: String) -> String {
    if !reason.contains(char::is_control) {
        return reason;
    }
    reason
        .chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn parse_config(json: &str) -> Result<ModelConfig, String> {
    let v: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| format!("metadata {CONFIG_KEY} is not valid JSON: {e}"))?;
    // Check the identity first, so an unknown architecture is reported as such rather than
    // as a missing field.
    match v.get("format_version").and_then(|x| x.as_u64()) {
        Some(x) if x == FORMAT_VERSION as u64 => {}
        Some(x) => return Err(format!("format_version {x}, expected {FORMAT_VERSION}")),
        None => return Err(format!("metadata {CONFIG_KEY} has no format_version")),
    }
    match v.get("architecture").and_then(|x| x.as_str()) {
        Some(ARCHITECTURE) => {}
        Some(a) => return Err(format!("architecture {a}, expected {ARCHITECTURE}")),
        None => return Err(format!("metadata {CONFIG_KEY} has no architecture")),
    }
    let config: ModelConfig = serde_json::from_value(v)
        .map_err(|e| format!("metadata {CONFIG_KEY} does not match format 1: {e}"))?;
    config.validate()?;
    Ok(config)
}

/// Walks the node list in order, checking op types and wiring against the contract.
struct Walker<'a> {
    nodes: &'a [NodeProto],
    pos: usize,
    inits: HashMap<&'a str, &'a TensorProto>,
    used: HashSet<&'a str>,
}

enum Src<'s> {
    Value(&'s str),
    Init(&'s str),
    /// An int64 constant whose name starts with the prefix, with exactly these values.
    Const(&'static str, Vec<i64>),
}

impl<'a> Walker<'a> {
    fn next(&mut self, op: &str) -> Result<&'a NodeProto, String> {
        let n = self
            .nodes
            .get(self.pos)
            .ok_or_else(|| format!("node {} missing (expected {op})", self.pos))?;
        if n.op_type != op || !(n.domain.is_empty() || n.domain == "ai.onnx") {
            return Err(format!(
                "node {} is {}{}, expected {op}",
                self.pos,
                if n.domain.is_empty() {
                    String::new()
                } else {
                    format!("{}::", n.domain)
                },
                n.op_type
            ));
        }
        if n.output.len() != 1 || n.output[0].is_empty() {
            return Err(format!("node {} ({op}) must have one output", self.pos));
        }
        self.pos += 1;
        Ok(n)
    }

    fn check_src(&mut self, name: &'a str, src: &Src, at: usize) -> Result<(), String> {
        match src {
            Src::Value(v) => {
                if name != *v || self.inits.contains_key(name) {
                    return Err(format!("node {at}: input {name}, expected {v}"));
                }
            }
            Src::Init(i) => {
                if name != *i || !self.inits.contains_key(name) {
                    return Err(format!("node {at}: input {name}, expected initializer {i}"));
                }
                self.used.insert(name);
            }
            Src::Const(prefix, want) => {
                let t = self
                    .inits
                    .get(name)
                    .ok_or_else(|| format!("node {at}: input {name} is not an initializer"))?;
                if !name.starts_with(prefix) {
                    return Err(format!(
                        "node {at}: constant {name} should start with {prefix}"
                    ));
                }
                if t.data_type != data_type::INT64 {
                    return Err(format!("constant {name} is not int64"));
                }
                let got = t.int64s()?;
                if got != *want {
                    return Err(format!("constant {name} = {got:?}, expected {want:?}"));
                }
                self.used.insert(name);
            }
        }
        Ok(())
    }

    /// Next node of type `op` with exactly these inputs in this order; returns its output.
    fn op(&mut self, op: &str, srcs: &[Src]) -> Result<&'a str, String> {
        let at = self.pos;
        let n = self.next(op)?;
        if n.input.len() != srcs.len() {
            return Err(format!(
                "node {at} ({op}) has {} inputs, expected {}",
                n.input.len(),
                srcs.len()
            ));
        }
        for (name, src) in n.input.iter().zip(srcs) {
            self.check_src(name, src, at)?;
        }
        Ok(&n.output[0])
    }

    /// Next node of type `op` with these two inputs in either order.
    fn op_commutative(&mut self, op: &str, a: Src, b: Src) -> Result<&'a str, String> {
        let at = self.pos;
        let n = self.next(op)?;
        if n.input.len() != 2 {
            return Err(format!("node {at} ({op}) must have 2 inputs"));
        }
        let first_is_a = match &a {
            Src::Value(v) => n.input[0] == *v,
            Src::Init(i) => n.input[0] == *i,
            Src::Const(..) => false,
        };
        let (x, y) = if first_is_a { (0, 1) } else { (1, 0) };
        self.check_src(&n.input[x], &a, at)?;
        self.check_src(&n.input[y], &b, at)?;
        Ok(&n.output[0])
    }

    fn attr_int(&self, at: usize, name: &str) -> Option<i64> {
        self.nodes[at]
            .attribute
            .iter()
            .find(|a| a.name == name)
            .map(|a| a.i)
    }

    fn dense(&self, w: &str, b: &str, n_in: usize, n_out: usize) -> Result<Dense, String> {
        Ok(Dense {
            n_in,
            n_out,
            w: self.floats(w, &[n_in, n_out])?,
            b: self.floats(b, &[n_out])?,
        })
    }

    fn floats(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, String> {
        let t = self
            .inits
            .get(name)
            .ok_or_else(|| format!("missing initializer {name}"))?;
        let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
        if t.dims != dims {
            return Err(format!(
                "initializer {name} has shape {:?}, expected {:?}",
                t.dims, dims
            ));
        }
        let v = t.floats()?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(format!("initializer {name} contains NaN or Inf"));
        }
        Ok(v)
    }
}

fn check_graph(g: &super::onnx::GraphProto, cfg: &ModelConfig) -> Result<Weights, String> {
    let mut inits: HashMap<&str, &TensorProto> = HashMap::new();
    for t in &g.initializer {
        if inits.insert(t.name.as_str(), t).is_some() {
            return Err(format!("duplicate initializer {}", t.name));
        }
    }
    // Required initializers are checked up front so a missing one is reported by name.
    let mut required: Vec<String> = vec!["pe.freq".into()];
    for i in 0..cfg.widths.point.len() {
        required.push(format!("point.{i}.w"));
        required.push(format!("point.{i}.b"));
    }
    required.extend(["star.w".into(), "star.b".into()]);
    for i in 0..cfg.widths.global.len() {
        required.push(format!("global.{i}.w"));
        required.push(format!("global.{i}.b"));
    }
    for n in [
        "head.logit.w",
        "head.logit.b",
        "head.offset.w",
        "head.offset.b",
    ] {
        required.push(n.into());
    }
    if let Some(m) = required.iter().find(|n| !inits.contains_key(n.as_str())) {
        return Err(format!("missing initializer {m}"));
    }

    let inputs: Vec<&str> = g
        .input
        .iter()
        .map(|v| v.name.as_str())
        .filter(|n| !inits.contains_key(n))
        .collect();
    if inputs != ["patch"] {
        return Err(format!("graph inputs {inputs:?}, expected [\"patch\"]"));
    }
    let outputs: Vec<&str> = g.output.iter().map(|v| v.name.as_str()).collect();
    if outputs != ["logits", "offsets"] {
        return Err(format!(
            "graph outputs {outputs:?}, expected [\"logits\", \"offsets\"]"
        ));
    }

    let c = cfg.point_width() as i64;
    let beta = cfg.widths.star_beta as i64;
    let t_cells = cfg.n_cells() as i64;
    let s = cfg.s as i64;

    let mut w = Walker {
        nodes: &g.node,
        pos: 0,
        inits,
        used: HashSet::new(),
    };
    use Src::{Const, Init, Value};

    let xf = w.op("MatMul", &[Value("patch"), Init("pe.freq")])?;
    let sin = w.op("Sin", &[Value(xf)])?;
    let cos = w.op("Cos", &[Value(xf)])?;
    let at = w.pos;
    let mut cur = w.op("Concat", &[Value("patch"), Value(sin), Value(cos)])?;
    match w.attr_int(at, "axis") {
        Some(-1) | Some(2) => {}
        other => return Err(format!("node {at} (Concat): axis {other:?}, expected -1")),
    }
    let mut names: Vec<String> = Vec::new();
    for i in 0..cfg.widths.point.len() {
        names.push(format!("point.{i}.w"));
        names.push(format!("point.{i}.b"));
    }
    for pair in names.chunks(2) {
        let mm = w.op("MatMul", &[Value(cur), Init(&pair[0])])?;
        let add = w.op_commutative("Add", Value(mm), Init(&pair[1]))?;
        cur = w.op("Relu", &[Value(add)])?;
    }
    let h = cur;
    let mm = w.op("MatMul", &[Value(h), Init("star.w")])?;
    let add = w.op_commutative("Add", Value(mm), Init("star.b"))?;
    let relu = w.op("Relu", &[Value(add)])?;
    let at = w.pos;
    let g4 = w.op(
        "Reshape",
        &[Value(relu), Const("shape.", vec![0, 0, c, beta])],
    )?;
    if w.attr_int(at, "allowzero").unwrap_or(0) != 0 {
        return Err(format!("node {at} (Reshape): allowzero must be 0"));
    }
    let hu = w.op("Unsqueeze", &[Value(h), Const("axes.", vec![3])])?;
    let m = w.op_commutative("Mul", Value(g4), Value(hu))?;
    let at = w.pos;
    let r = w.op("ReduceSum", &[Value(m), Const("axes.", vec![1])])?;
    if w.attr_int(at, "keepdims") != Some(0) {
        return Err(format!("node {at} (ReduceSum): keepdims must be 0"));
    }
    if w.attr_int(at, "noop_with_empty_axes").unwrap_or(0) != 0 {
        return Err(format!(
            "node {at} (ReduceSum): noop_with_empty_axes must be 0"
        ));
    }
    let at = w.pos;
    cur = w.op("Reshape", &[Value(r), Const("shape.", vec![0, -1])])?;
    if w.attr_int(at, "allowzero").unwrap_or(0) != 0 {
        return Err(format!("node {at} (Reshape): allowzero must be 0"));
    }
    let mut names: Vec<String> = Vec::new();
    for i in 0..cfg.widths.global.len() {
        names.push(format!("global.{i}.w"));
        names.push(format!("global.{i}.b"));
    }
    for pair in names.chunks(2) {
        let mm = w.op("MatMul", &[Value(cur), Init(&pair[0])])?;
        let add = w.op_commutative("Add", Value(mm), Init(&pair[1]))?;
        cur = w.op("Relu", &[Value(add)])?;
    }
    let z = cur;
    let mm = w.op("MatMul", &[Value(z), Init("head.logit.w")])?;
    let logits = w.op_commutative("Add", Value(mm), Init("head.logit.b"))?;
    if logits != "logits" {
        return Err(format!("logit Add outputs {logits}, expected logits"));
    }
    let mm = w.op("MatMul", &[Value(z), Init("head.offset.w")])?;
    let add = w.op_commutative("Add", Value(mm), Init("head.offset.b"))?;
    let at = w.pos;
    let offsets = w.op(
        "Reshape",
        &[Value(add), Const("shape.", vec![0, t_cells, s, 3])],
    )?;
    if w.attr_int(at, "allowzero").unwrap_or(0) != 0 {
        return Err(format!("node {at} (Reshape): allowzero must be 0"));
    }
    if offsets != "offsets" {
        return Err(format!(
            "offset Reshape outputs {offsets}, expected offsets"
        ));
    }
    if w.pos != g.node.len() {
        return Err(format!(
            "{} nodes, expected {} (extra node {})",
            g.node.len(),
            w.pos,
            g.node[w.pos].op_type
        ));
    }
    // Every value must be produced once (no two nodes writing the same name).
    let mut produced = HashSet::new();
    for n in &g.node {
        if !produced.insert(n.output[0].as_str()) {
            return Err(format!("value {} produced twice", n.output[0]));
        }
    }
    let mut unused: Vec<&str> = w
        .inits
        .keys()
        .copied()
        .filter(|n| !w.used.contains(n))
        .collect();
    unused.sort_unstable();
    if let Some(u) = unused.first() {
        return Err(format!("unexpected initializer {u}"));
    }

    // Typed weights with shapes.
    let levels = cfg.pe_levels;
    let pe_freq = w.floats("pe.freq", &[3, 3 * levels])?;
    if pe_freq != expected_pe_freq(levels) {
        return Err("pe.freq differs from the contract's frequency matrix".into());
    }
    let mut point = Vec::new();
    let mut n_in = cfg.pe_width();
    for (i, &n_out) in cfg.widths.point.iter().enumerate() {
        point.push(w.dense(
            &format!("point.{i}.w"),
            &format!("point.{i}.b"),
            n_in,
            n_out,
        )?);
        n_in = n_out;
    }
    let star = w.dense("star.w", "star.b", cfg.point_width(), cfg.star_width())?;
    let mut global = Vec::new();
    let mut n_in = cfg.star_width();
    for (i, &n_out) in cfg.widths.global.iter().enumerate() {
        global.push(w.dense(
            &format!("global.{i}.w"),
            &format!("global.{i}.b"),
            n_in,
            n_out,
        )?);
        n_in = n_out;
    }
    let gw = cfg.global_width();
    let logit = w.dense("head.logit.w", "head.logit.b", gw, cfg.n_cells())?;
    let offset = w.dense(
        "head.offset.w",
        "head.offset.b",
        gw,
        cfg.n_cells() * cfg.s * 3,
    )?;
    Ok(Weights {
        pe_freq,
        point,
        star,
        global,
        logit,
        offset,
    })
}
