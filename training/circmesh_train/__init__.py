"""circmesh training package: CircNet data, ground truth, model, loss, training and ONNX export.

All numbers and orderings follow docs/model-contract.md.
"""
