"""Batch episodes on a Ray cluster: the same episodes as ``batch.run_episodes`` with a process
pool, spread over Ray actors (one ``HandSim`` per actor, one CPU each) instead.

    run_episodes(specs, factory, processes=0, ray_address="auto")   # an existing cluster
    run_episodes(specs, factory, processes=2, ray_address="local")  # a Ray started here

``ray_address``: ``"local"`` starts Ray in this process (``processes`` CPUs; for trying the
path on one machine), anything else is passed to ``ray.init(address=...)`` (``"auto"``: the
cluster this node joined with ``ray start``; ``"ray://HOST:10001"``: Ray Client).
``processes <= 0`` uses one actor per CPU of the cluster. Results come back in the order of
``specs`` and are the same as the process pool's (same seeds, same physics).

Every node must be able to import ``rg_lab`` and the policy factory's module (install the same
checkout on each node with ``uv sync``, then ``ray start`` from its ``.venv``). Ray is optional
(``rg-lab[ray]``) and imported only here.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from .episode import _init_worker, _run_one

LOCAL = "local"


class EpisodeWorker:
    """A Ray actor: the process-pool worker's state (``batch._init_worker``: one simulator and
    the policy factory) in the actor's own process, and its episode runner."""

    def __init__(self, timestep_s: float, control_period_s: float, policy_factory) -> None:

        _init_worker(timestep_s, control_period_s, policy_factory)

    def run(self, spec):

        return _run_one(spec)


def connect(address: str, processes: int) -> None:
    """Initialise Ray once per process (later calls reuse the connection)."""
    import ray

    if ray.is_initialized():
        return
    if address == LOCAL:
        # a local Ray needs no packaging of the working tree by Ray's `uv run` hook
        os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
        ray.init(num_cpus=max(1, processes), include_dashboard=False, log_to_driver=False, configure_logging=False)
    else:
        ray.init(address=address, log_to_driver=False, configure_logging=False)


def run_episodes_ray(specs: Sequence, policy_factory, processes: int, timestep_s: float, control_period_s: float,
                     progress: Callable[[int, int], None] | None, address: str) -> list:
    import ray
    from ray.util import ActorPool

    connect(address, processes)
    n = processes if processes > 0 else max(1, int(ray.cluster_resources().get("CPU", 1)))
    n = max(1, min(n, len(specs)))
    actor_cls = ray.remote(num_cpus=1)(EpisodeWorker)
    actors = [actor_cls.remote(timestep_s, control_period_s, policy_factory) for _ in range(n)]
    try:
        pool = ActorPool(actors)
        out = []
        for i, traj in enumerate(pool.map(lambda actor, spec: actor.run.remote(spec), list(specs))):
            out.append(traj)
            if progress:
                progress(i + 1, len(specs))
        return out
    finally:
        for a in actors:
            ray.kill(a)
