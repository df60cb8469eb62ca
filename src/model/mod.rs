//! ONNX model import, typed weights, anchor grid.
