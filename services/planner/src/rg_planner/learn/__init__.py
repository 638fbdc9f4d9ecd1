"""Learned reachability classifier (paper section IV-B-1).

* ``dataset``: labelled pose pairs in Parquet shards (format, atomic writers, readers).
* ``sampling``: seeded pose-pair sampling and rebalancing near positives.
* ``symmetry``: the objects' rotational symmetry groups and label-preserving augmentation.
* ``model``: the PointNet classifier and ``LearnedScorer`` (the planner's ``Scorer``).
* ``train``: ``python -m rg_planner.learn.train`` (split, balanced batches, metrics, checkpoints).
* ``registry``: shipped weights in ``rg_planner/models/`` (``load_scorer``, ``available_models``).
* ``datagen``: ``python -m rg_planner.learn.datagen`` (controller episodes in the sim -> shards).

The numpy-only modules (``dataset``, ``sampling``, ``symmetry``, ``quat``) import without torch;
``model``, ``train`` and ``registry`` need torch (a planner dependency); ``datagen`` needs
``rg_sim`` and ``rg_controller`` at run time (not planner dependencies).
"""
