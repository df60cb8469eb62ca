//! The subset of the ONNX protobuf schema (`onnx/onnx.proto`, IR version 3+) that circmesh
//! reads, as hand-written prost messages. Field numbers are the official ones; every field not
//! listed here is skipped on decode. Only what the importer needs is kept, so re-encoding a
//! decoded model drops type information of graph inputs/outputs (fine for tests).

/// `ModelProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ModelProto {
    #[prost(int64, tag = "1")]
    pub ir_version: i64,
    #[prost(message, repeated, tag = "8")]
    pub opset_import: Vec<OperatorSetIdProto>,
    #[prost(string, tag = "2")]
    pub producer_name: String,
    #[prost(string, tag = "3")]
    pub producer_version: String,
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "14")]
    pub metadata_props: Vec<StringStringEntryProto>,
}

/// `OperatorSetIdProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct OperatorSetIdProto {
    #[prost(string, tag = "1")]
    pub domain: String,
    #[prost(int64, tag = "2")]
    pub version: i64,
}

/// `StringStringEntryProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct StringStringEntryProto {
    #[prost(string, tag = "1")]
    pub key: String,
    #[prost(string, tag = "2")]
    pub value: String,
}

/// `GraphProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    pub name: String,
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

/// `NodeProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    #[prost(string, tag = "3")]
    pub name: String,
    #[prost(string, tag = "4")]
    pub op_type: String,
    #[prost(string, tag = "7")]
    pub domain: String,
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
}

/// `AttributeProto` (scalar and list-of-scalar kinds only).
#[derive(Clone, PartialEq, prost::Message)]
pub struct AttributeProto {
    #[prost(string, tag = "1")]
    pub name: String,
    /// `AttributeType`: FLOAT = 1, INT = 2, STRING = 3, TENSOR = 4, FLOATS = 6, INTS = 7.
    #[prost(int32, tag = "20")]
    pub r#type: i32,
    #[prost(float, tag = "2")]
    pub f: f32,
    #[prost(int64, tag = "3")]
    pub i: i64,
    #[prost(bytes = "vec", tag = "4")]
    pub s: Vec<u8>,
    #[prost(message, optional, tag = "5")]
    pub t: Option<TensorProto>,
    #[prost(float, repeated, tag = "7")]
    pub floats: Vec<f32>,
    #[prost(int64, repeated, tag = "8")]
    pub ints: Vec<i64>,
}

/// `TensorProto.DataType` values used here.
pub mod data_type {
    pub const FLOAT: i32 = 1;
    pub const INT64: i32 = 7;
}

/// `TensorProto`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct TensorProto {
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    pub data_type: i32,
    #[prost(float, repeated, tag = "4")]
    pub float_data: Vec<f32>,
    #[prost(int32, repeated, tag = "5")]
    pub int32_data: Vec<i32>,
    #[prost(int64, repeated, tag = "7")]
    pub int64_data: Vec<i64>,
    #[prost(string, tag = "8")]
    pub name: String,
    /// Little-endian packed values; takes precedence over the typed fields when non-empty.
    #[prost(bytes = "vec", tag = "9")]
    pub raw_data: Vec<u8>,
    #[prost(double, repeated, tag = "10")]
    pub double_data: Vec<f64>,
    #[prost(message, repeated, tag = "13")]
    pub external_data: Vec<StringStringEntryProto>,
    /// DEFAULT = 0, EXTERNAL = 1.
    #[prost(int32, tag = "14")]
    pub data_location: i32,
}

/// `ValueInfoProto` (name only; the type is skipped).
#[derive(Clone, PartialEq, prost::Message)]
pub struct ValueInfoProto {
    #[prost(string, tag = "1")]
    pub name: String,
}

impl TensorProto {
    /// Number of elements implied by `dims` (None on negative dims or overflow).
    pub fn numel(&self) -> Option<usize> {
        self.dims.iter().try_fold(1usize, |acc, &d| {
            usize::try_from(d).ok().and_then(|d| acc.checked_mul(d))
        })
    }

    /// The values of a FLOAT tensor, from `raw_data` or `float_data`.
    pub fn floats(&self) -> Result<Vec<f32>, String> {
        if self.data_type != data_type::FLOAT {
            return Err(format!(
                "tensor {} has data type {}, expected FLOAT",
                self.name, self.data_type
            ));
        }
        let n = self
            .numel()
            .ok_or_else(|| format!("tensor {}: bad dims", self.name))?;
        if self.data_location != 0 || !self.external_data.is_empty() {
            return Err(format!("tensor {} uses external data", self.name));
        }
        let v: Vec<f32> = if !self.raw_data.is_empty() {
            if Some(self.raw_data.len()) != n.checked_mul(4) {
                return Err(format!(
                    "tensor {}: raw_data has {} bytes, expected {}",
                    self.name,
                    self.raw_data.len(),
                    n.saturating_mul(4)
                ));
            }
            self.raw_data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        } else {
            self.float_data.clone()
        };
        if v.len() != n {
            return Err(format!(
                "tensor {}: {} values, expected {}",
                self.name,
                v.len(),
                n
            ));
        }
        Ok(v)
    }

    /// The values of an INT64 tensor, from `raw_data` or `int64_data`.
    pub fn int64s(&self) -> Result<Vec<i64>, String> {
        if self.data_type != data_type::INT64 {
            return Err(format!(
                "tensor {} has data type {}, expected INT64",
                self.name, self.data_type
            ));
        }
        let n = self
            .numel()
            .ok_or_else(|| format!("tensor {}: bad dims", self.name))?;
        let v: Vec<i64> = if !self.raw_data.is_empty() {
            if Some(self.raw_data.len()) != n.checked_mul(8) {
                return Err(format!(
                    "tensor {}: raw_data has {} bytes, expected {}",
                    self.name,
                    self.raw_data.len(),
                    n.saturating_mul(8)
                ));
            }
            self.raw_data
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().expect("chunk of 8")))
                .collect()
        } else {
            self.int64_data.clone()
        };
        if v.len() != n {
            return Err(format!(
                "tensor {}: {} values, expected {}",
                self.name,
                v.len(),
                n
            ));
        }
        Ok(v)
    }
}
