"""Learned reachability classifier (paper section IV-B-1): data format, pair sampling, symmetry
augmentation, the PointNet model, training and the model registry.

The numpy-only modules (``dataset``, ``sampling``, ``symmetry``, ``quat``) import without torch;
``model``, ``train`` and ``registry`` need torch (a planner dependency).
"""
