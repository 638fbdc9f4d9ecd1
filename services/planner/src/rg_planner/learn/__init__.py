"""The learned reachability classifier at inference time (paper section IV-B-1).

* ``model``: the PointNet classifier and ``LearnedScorer`` (the planner's batched ``Scorer``, torch).
* ``onnx_scorer``: ``OnnxScorer``, the same scorer on ONNX Runtime (numpy + onnxruntime, no torch).
* ``onnx_export``: writes ``NAME.onnx`` from ``NAME.pt`` (torch, onnx, onnxscript).
* ``clouds``: farthest-point sampling and known-object clouds (shared by both scorers, no torch).
* ``prior``: the prior correction and temperature applied to the network's output.
* ``registry``: the shipped weights in ``rg_planner/models/`` (``load_scorer(name, runtime=...)``,
  ``available_models``); it imports a runtime only when it loads a scorer.

Data generation, training, model cards and evaluation live in the lab package (``rg_lab``,
``rg lab --help``); the service needs ``onnx_scorer``, ``clouds``, ``prior``, ``registry``,
onnxruntime and ``rg_common`` (torch only for ``--runtime torch``).
"""
