"""Planner service: answers ``rg/<hand>/srv/plan`` with the RRT core (paper Algorithm 1).

* ``srv/plan`` (queryable): ``PlanRequest`` -> ``PlanReply`` (MessagePack, or JSON by the
  contract's rule). Queries are queued (never dropped) and served by ``workers`` threads
  (default 2) in arrival order; while all workers are busy, later queries wait in the queue, so
  a client's query timeout must cover the queue as well as its own ``timeout_s``.
* Validation beyond the codec (which already rejects malformed maps, unknown object names,
  non-finite values, non-unit quaternions, 64..20000 points, ``max_iterations`` outside
  1..100000 and ``timeout_s`` outside 1 ms..1 h): start and goal inside the workspace
  (``out_of_workspace``), ``timeout_s`` at most the service's ``max_timeout_s``
  (``out_of_range``), a request cloud near its origin and of a sensible size (``off_centre``,
  ``bad_cloud``; see :mod:`rg_planner.scoring`). Every refusal is a ``reply_err``
  ``{"error": code, "detail": text}``.
* The request's ``max_iterations`` (K, per tree), ``timeout_s`` (the whole query, all
  restarts) and ``seed`` go into the core's :class:`PlannerConfig` / ``plan``; the rest of the
  configuration (restarts, robustness, threshold) is the service's.
* After each answered query, a ``PlanEvent`` on ``event/planner/plan`` for the recorder: the
  path and the tree of the winning restart (node positions and parent indices), at most
  ``trace_max_nodes`` nodes (the path is always kept; the rest is the oldest nodes, which
  keeps it a tree because a node's parent is always older).
* Stopping: the core's only time source is the injected clock; the service's clock jumps past
  every deadline once the node is stopping, so a long search ends at its next iteration and the
  service stops within its grace period.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np
from rg_common import hand, keys
from rg_common.errors import MessageError
from rg_common.feasibility import require_feasible
from rg_common.clock import hand_time
from rg_common.latest import Latest
from rg_common.messages import TIMEOUT_MAX_S, PlanEvent, PlanReply, PlanRequest, RollerState
from rg_common.runtime import ServiceNode

from rg_planner.core import PlannerConfig, PlanResult, TreeTrace, plan
from rg_planner.core.feasible import feasibility_for
from rg_planner.learn.registry import RUNTIME_ONNX, RUNTIMES, default_runtime
from rg_planner.scoring import (
    SOURCE_LEARNED,
    SOURCE_SYNTHETIC,
    SOURCES,
    SYNTHETIC_MAX_POS_M,
    SYNTHETIC_MAX_ROT_RAD,
    UNIFIED_MODEL,
    ScorerProvider,
)

log = logging.getLogger("rg.planner")

DEFAULT_WORKERS = 2
DEFAULT_MAX_TIMEOUT_S = 60.0
"""Service cap on a request's ``timeout_s`` (the codec allows up to an hour, which would let one
client hold a worker that long)."""
DEFAULT_TRACE_MAX_NODES = 4000
MIN_TRACE_NODES = 16
"""Room for the longest path (at most 8 edges with the default config) and some tree."""
STOPPED_CLOCK_JUMP_S = 1e9
"""Added to the clock once the node is stopping: every deadline has passed."""
ROBUST_COPIES_ON = PlannerConfig().robust_copies


@dataclass(frozen=True)
class ServiceConfig:
    workers: int = DEFAULT_WORKERS
    max_timeout_s: float = DEFAULT_MAX_TIMEOUT_S
    trace_max_nodes: int = DEFAULT_TRACE_MAX_NODES
    publish_events: bool = True
    check_feasibility: bool = True
    """Refuse a goal of a named object that the open hand could not hold (``infeasible_pose``)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Everything but max_iterations and timeout_s, which each request sets."""
    feasible_candidates: bool = True
    """Known objects: the RRT draws random candidates only among grasp-feasible poses
    (``rg_planner.core.feasible``, = ``rg_common.feasibility.grasp_feasibility(...).ok``); request
    clouds have no shape model and are planned without the test."""

    def __post_init__(self) -> None:
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers must be an int >= 1, got {self.workers!r}")
        if not (math.isfinite(self.max_timeout_s) and 0 < self.max_timeout_s <= TIMEOUT_MAX_S):
            raise ValueError(f"max_timeout_s must lie in (0, {TIMEOUT_MAX_S}], got {self.max_timeout_s!r}")
        if not (isinstance(self.trace_max_nodes, int) and self.trace_max_nodes >= MIN_TRACE_NODES):
            raise ValueError(f"trace_max_nodes must be an int >= {MIN_TRACE_NODES}, got {self.trace_max_nodes!r}")


class PlannerReply(PlanReply, frozen=True):
    """The contract's PlanReply plus fields a client may ignore (the contract allows additions).

    ``scores`` are the classifier's scores of the path's edges (each above the threshold);
    ``robust_scores`` the scores the path was ranked by (per edge, the minimum over perturbed
    copies; empty when robustness is off or nothing was found); ``scorer`` names the classifier
    (``"synthetic"`` or ``"learned:<model>"``); ``timed_out`` says the time budget ended the
    search; ``restarts`` how many trees were grown."""

    KIND: ClassVar[str] = "PlanReply"
    robust_scores: tuple[float, ...] = ()
    scorer: str = ""
    timed_out: bool = False
    restarts: int = 0


# ------------------------------------------------------------------ pure helpers
def capped_tree(trace: TreeTrace, max_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """(positions (m, 3), parents (m,)) of at most ``max_nodes`` nodes of ``trace``: the path's
    nodes and the oldest others, re-indexed; parents stay earlier nodes (-1 for the root)."""
    n = len(trace)
    if n <= max_nodes:
        keep = np.arange(n)
    else:
        path = np.asarray(trace.path_indices, dtype=np.int64)
        on_path = np.zeros(n, dtype=bool)
        on_path[path] = True
        # the oldest non-path nodes: each one's parent is older, so on the path or kept too
        others = np.flatnonzero(~on_path)[: max(max_nodes - path.size, 0)]
        keep = np.union1d(others, path)
    remap = np.full(n, -1, dtype=np.int64)
    remap[keep] = np.arange(keep.size)
    old_parents = trace.parents[keep]
    parents = np.where(old_parents < 0, -1, remap[np.maximum(old_parents, 0)])
    return trace.positions_m[keep], parents


def plan_event(result: PlanResult, stamp_s: float, max_nodes: int) -> PlanEvent:
    trace = result.trace
    if trace is None:
        pos, parents = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    else:
        pos, parents = capped_tree(trace, max_nodes)
    return PlanEvent(stamp_s=stamp_s, found=result.found, waypoints=tuple(result.waypoints),
                     tree_pos_m=tuple(tuple(float(x) for x in p) for p in pos),
                     tree_parent=tuple(int(p) for p in parents))


def reply_of(result: PlanResult, scorer: str, robust: bool) -> PlannerReply:
    return PlannerReply(
        found=result.found, waypoints=tuple(result.waypoints), scores=tuple(result.nominal_edge_scores),
        iterations=int(result.iterations), nodes=int(result.nodes), planning_time_s=max(float(result.planning_time_s), 0.0),
        robust_scores=tuple(result.edge_scores) if robust else (), scorer=scorer, timed_out=bool(result.timed_out),
        restarts=len(result.restarts))


def check_request(req: PlanRequest, max_timeout_s: float, check_feasibility: bool = True) -> None:
    """Checks the codec does not make (it knows no workspace and no service limits)."""
    for name, pose in (("start", req.start), ("goal", req.goal)):
        if not hand.in_workspace(pose.pos_m):
            raise MessageError(f"PlanRequest.{name}.pos_m {[round(x, 6) for x in pose.pos_m]} outside the workspace "
                               f"(|x|, |y|, |z| <= {hand.WORKSPACE_HALF_EXTENT_M} m around the grasp-frame origin)",
                               "out_of_workspace")
    if check_feasibility and req.object is not None:
        require_feasible(req.object, req.goal)
    if req.timeout_s > max_timeout_s:
        raise MessageError(f"PlanRequest.timeout_s: {req.timeout_s} s above this planner's limit of {max_timeout_s} s",
                           "out_of_range")


# ------------------------------------------------------------------ the service
class PlannerApp:
    """Declares ``srv/plan`` and the plan-event publisher on ``node``; see the module docstring."""

    def __init__(self, node: ServiceNode, provider: ScorerProvider, config: ServiceConfig | None = None):
        self.node = node
        self.provider = provider
        self.config = config if config is not None else ServiceConfig()
        self._lock = threading.Lock()
        self.answered = 0
        self.found = 0
        self.event_pub = node.publisher(keys.event_plan(node.hand)) if self.config.publish_events else None
        # the hand's clock, for the events' stamps (rg_common.clock): one cheap subscriber
        self.hand_state: Latest[RollerState] = (node.subscribe_latest(keys.state_rollers(node.hand), RollerState)
                                                if self.config.publish_events else Latest())
        node.clock = lambda: hand_time(self.hand_state)
        node.serve(keys.srv_plan(node.hand), PlanRequest, self.handle, workers=self.config.workers)
        if provider.source == SOURCE_SYNTHETIC:
            node.log_event("warning", "planner uses the SYNTHETIC threshold scorer, not the learned classifier: "
                                      "paths are not checked against the hand")
        log.info("planner serving %s with %d worker(s); %s", keys.srv_plan(node.hand), self.config.workers,
                 provider.describe())

    def clock(self) -> float:
        """Monotonic seconds; past every deadline once the node is stopping (cancels searches)."""
        now = time.monotonic()
        return now + STOPPED_CLOCK_JUMP_S if self.node.stopping else now

    def handle(self, req: PlanRequest) -> PlannerReply:
        if self.node.stopping:
            raise MessageError("the planner is stopping", "unavailable")
        check_request(req, self.config.max_timeout_s, self.config.check_feasibility)
        scoring = self.provider.for_request(req)
        cfg = replace(self.config.planner, max_iterations=req.max_iterations, timeout_s=req.timeout_s)
        feasible = feasibility_for(req.object) if self.config.feasible_candidates and req.object is not None else None
        result = plan(req.start, req.goal, scoring.scorer, scoring.cloud, cfg, seed=req.seed, clock=self.clock,
                      feasible=feasible)
        if self.node.stopping:
            raise MessageError("the planner is stopping", "unavailable")
        reply = reply_of(result, scoring.model, cfg.robust_copies > 0)
        with self._lock:
            self.answered += 1
            self.found += int(result.found)
        what = req.object if req.object is not None else f"cloud of {len(req.points)} points"
        log.info("plan %s: found=%s edges=%d iterations=%d nodes=%d in %.3f s%s", what, result.found,
                 max(len(result.waypoints) - 1, 0), result.iterations, result.nodes, result.planning_time_s,
                 " (time budget ran out)" if result.timed_out else "")
        self._publish(result)
        return reply

    def _publish(self, result: PlanResult) -> None:
        if self.event_pub is None:
            return
        try:
            self.event_pub.put(plan_event(result, hand_time(self.hand_state), self.config.trace_max_nodes))
        except Exception:  # telemetry must never cost the reply
            log.exception("could not publish the plan event")


# ------------------------------------------------------------------ command line
def add_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("planner")
    g.add_argument("--scorer", choices=SOURCES, default=SOURCE_LEARNED,
                   help="reachability classifier: the trained PointNet model, or a synthetic threshold rule for "
                        "tests and running without a model (default: %(default)s)")
    g.add_argument("--model", default=UNIFIED_MODEL, help="learned model name (default: %(default)s)")
    g.add_argument("--balanced-scores", action="store_true",
                   help="score with the network's class-balanced output, without the model's per-object prior "
                        "correction (the authors' semantics; default: corrected probabilities)")
    g.add_argument("--model-per-object", action="store_true",
                   help="use each known object's own model where one is shipped (others and point clouds: --model)")
    g.add_argument("--synthetic-max-rot-deg", type=float, default=math.degrees(SYNTHETIC_MAX_ROT_RAD),
                   help="synthetic scorer: largest reachable rotation per edge (default: %(default)s deg)")
    g.add_argument("--synthetic-max-pos-m", type=float, default=SYNTHETIC_MAX_POS_M,
                   help="synthetic scorer: largest reachable translation per edge (default: %(default)s m)")
    g.add_argument("--workers", type=int, default=DEFAULT_WORKERS,
                   help="queries planned in parallel; more wait in a queue (default: %(default)s)")
    g.add_argument("--restarts", type=int, default=PlannerConfig().restarts,
                   help="independent trees per query, best path kept (default: %(default)s)")
    g.add_argument("--robust", action=argparse.BooleanOptionalAction, default=True,
                   help=f"rank found paths by edge scores over {ROBUST_COPIES_ON} perturbed copies (default: on)")
    g.add_argument("--threshold", type=float, default=PlannerConfig().threshold,
                   help="an edge is reachable when its score is above this (default: %(default)s)")
    g.add_argument("--batch-directions", action=argparse.BooleanOptionalAction, default=PlannerConfig().batch_directions,
                   help="score all expansion directions in one classifier call (same result, fewer calls; default: on)")
    g.add_argument("--direct-first", action=argparse.BooleanOptionalAction, default=PlannerConfig().direct_connect_first,
                   help="score start -> goal first and answer the 1-edge path when it is reachable (not in Algorithm 1; "
                        "default: on)")
    g.add_argument("--midpoints", type=int, default=PlannerConfig().midpoint_candidates, metavar="N",
                   help="when the direct edge fails: try two-edge paths via N graspable poses around the middle of the "
                        "motion before growing trees (not in Algorithm 1; 0: off; default: %(default)s)")
    g.add_argument("--cut-at-first-failure", action=argparse.BooleanOptionalAction,
                   default=PlannerConfig().cut_at_first_failure,
                   help="stop an expansion direction at its first step rated unreachable, as Algorithm 1 does (default: "
                        "off: every step is its own edge from the nearest node, kept on its own score)")
    g.add_argument("--shortcut", action=argparse.BooleanOptionalAction, default=PlannerConfig().shortcut,
                   help="skip the found path's waypoints whose bypassing edge is rated reachable and no worse than the "
                        "edges it replaces (not in Algorithm 1; default: on)")
    g.add_argument("--runtime", choices=RUNTIMES, default=None,
                   help="inference runtime of the learned scorer: torch (.pt models) or onnx (.onnx models, ONNX "
                        "Runtime, no torch needed; the planner image's); default: torch when installed, else onnx")
    g.add_argument("--torch-threads", "--inference-threads", dest="torch_threads", type=int, default=1,
                   help="intra-op threads of the learned scorer's runtime, torch or onnx (denormals are flushed too; "
                        "default: %(default)s)")
    g.add_argument("--max-timeout-s", type=float, default=DEFAULT_MAX_TIMEOUT_S,
                   help="refuse requests whose timeout_s exceeds this (default: %(default)s s)")
    g.add_argument("--trace-max-nodes", type=int, default=DEFAULT_TRACE_MAX_NODES,
                   help="largest tree sent on event/planner/plan (default: %(default)s)")
    g.add_argument("--no-events", action="store_true", help="do not publish plan events")
    g.add_argument("--feasibility-check", action=argparse.BooleanOptionalAction, default=True,
                   help="refuse goals of a named object the hand could not hold (reply_err infeasible_pose; default: on)")
    g.add_argument("--feasible-candidates", action=argparse.BooleanOptionalAction, default=True,
                   help="known objects: draw RRT candidates only among grasp-feasible poses and add no tree step the "
                        "hand cannot hold (default: on)")


def service_config_from_args(args: argparse.Namespace) -> ServiceConfig:
    """Raises ValueError with the offending option's message."""
    planner = replace(PlannerConfig(), restarts=args.restarts, robust_copies=ROBUST_COPIES_ON if args.robust else 0,
                      threshold=args.threshold, batch_directions=args.batch_directions,
                      direct_connect_first=args.direct_first, shortcut=args.shortcut,
                      midpoint_candidates=args.midpoints, cut_at_first_failure=args.cut_at_first_failure)
    return ServiceConfig(workers=args.workers, max_timeout_s=args.max_timeout_s, trace_max_nodes=args.trace_max_nodes,
                         publish_events=not args.no_events, check_feasibility=args.feasibility_check, planner=planner,
                         feasible_candidates=args.feasible_candidates)


def provider_from_args(args: argparse.Namespace) -> ScorerProvider:
    """Raises :class:`~rg_planner.scoring.ProviderError` when the learned model is missing."""
    if args.scorer == SOURCE_SYNTHETIC:
        log.warning("SYNTHETIC scorer: an edge is reachable iff it turns less than %.1f deg and moves less than %.4f m; "
                    "this is not the learned classifier", args.synthetic_max_rot_deg, args.synthetic_max_pos_m)
        return ScorerProvider.synthetic(math.radians(args.synthetic_max_rot_deg), args.synthetic_max_pos_m)
    runtime = args.runtime or default_runtime()
    return ScorerProvider.learned(args.model, per_object=args.model_per_object, balanced_scores=args.balanced_scores,
                                  runtime=runtime, threads=args.torch_threads if runtime == RUNTIME_ONNX else None)
