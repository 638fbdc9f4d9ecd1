"""rg_lab: the offline work above the services (data generation, training, model cards,
evaluation, studies). It imports the sim, controller and planner as libraries; no service imports
it. Command tree: ``rg lab`` (:mod:`rg_lab.cli`)."""
