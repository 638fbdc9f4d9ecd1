"""The learned reachability classifier at inference time (paper section IV-B-1).

* ``model``: the PointNet classifier and ``LearnedScorer`` (the planner's batched ``Scorer``).
* ``prior``: the prior correction and temperature applied to the network's output.
* ``registry``: the shipped weights in ``rg_planner/models/`` (``load_scorer``, ``available_models``).

Data generation, training, model cards and evaluation live in the lab package (``rg_lab``,
``rg lab --help``); the service needs only these three modules, torch and ``rg_common``.
"""
