# Images of the Roller Grasper stack, CPU only (no CUDA in the runtime image).
# Build from the repository root (classic builder and BuildKit alike):
#   docker build -f deploy/Dockerfile --target runtime -t roller-grasper:latest .
#   docker build -f deploy/Dockerfile --target planner -t roller-grasper-planner:latest .
#   docker build -f deploy/Dockerfile --target router  -t roller-grasper-router:latest .
# BASE_IMAGE: any Debian-like image with python3.11 and its venv module; default the official
# python:3.11-slim. Without a registry, make one from Debian's packages (deploy/test-compose.sh):
#   debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates bookworm DIR MIRROR
#   tar -C DIR -c . | docker import - rg-base:bookworm
#   docker build --build-arg BASE_IMAGE=rg-base:bookworm ...
# The build installs from PyPI (build with --network host where containers have no bridge).
#
# Targets:
# Stages: deps (locked third-party packages), planner-deps (+ onnxruntime), then the targets:
#   runtime  every service but the planner (sim, hand emulator, hand_io, controller, tracker,
#            recorder) and rg-router; no torch, no CUDA.
#   planner  deps + rg-planner and ONNX Runtime (CPU wheel from PyPI); no torch, no CUDA. The
#            planner scores edges with the shipped models' .onnx exports (--runtime onnx, the
#            default where torch is not installed; issue 16). torch is rg-planner's optional
#            extra "torch" (training, the torch runtime): PyPI's torch for Linux x86-64 is a
#            CUDA build that needs ~4 GB of nvidia-* libraries (the image was 6.89 GB with it).
#   router   runtime whose entry point is rg-router (a Python Zenoh router taking zenohd's
#            flags -l/-c/--cfg/--no-multicast-scouting): for compose where the stock
#            eclipse/zenoh image cannot be pulled (RG_ROUTER_IMAGE=roller-grasper-router:latest).
ARG BASE_IMAGE=python:3.11-slim
ARG UV_VERSION=0.13.15

# ---- deps: the locked third-party packages of every service but the planner (a layer that
# changes only with uv.lock and the pyproject files, so a source edit rebuilds in seconds)
FROM ${BASE_IMAGE} AS deps
ARG UV_VERSION
ENV PYTHONUNBUFFERED=1 MUJOCO_GL=egl VIRTUAL_ENV=/opt/rg PATH=/opt/rg/bin:$PATH \
    UV_COMPILE_BYTECODE=1 UV_LINK_MODE=copy UV_NO_CACHE=1 UV_PYTHON_DOWNLOADS=never
# extra CAs (deploy/ca/*.crt) for a network whose proxy intercepts TLS; none by default
COPY deploy/ca/ /usr/local/share/ca-certificates/rg/
RUN if ls /usr/local/share/ca-certificates/rg/*.crt >/dev/null 2>&1; then update-ca-certificates; fi
ENV SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt PIP_CERT=/etc/ssl/certs/ca-certificates.crt UV_NATIVE_TLS=1
WORKDIR /app
COPY pyproject.toml uv.lock ./
COPY shared/pyproject.toml shared/
COPY stack/pyproject.toml stack/
COPY lab/pyproject.toml lab/
COPY services/sim/pyproject.toml services/sim/
COPY services/controller/pyproject.toml services/controller/
COPY services/planner/pyproject.toml services/planner/
COPY services/tracker/pyproject.toml services/tracker/
COPY services/recorder/pyproject.toml services/recorder/
COPY services/hand_io/pyproject.toml services/hand_io/
# Rerun's bundled viewer binary (rerun_cli, 280 MB) is dropped: a recorder in a container
# writes .rrd files and serves gRPC; open them with the viewer on the host.
RUN python3 -m venv /opt/uv && /opt/uv/bin/pip install --no-cache-dir --quiet "uv==${UV_VERSION}" \
 && /opt/uv/bin/uv venv --python "$(command -v python3)" /opt/rg \
 && /opt/uv/bin/uv export --frozen --no-dev --no-hashes --no-emit-workspace \
      --package rg-sim --package rg-controller --package rg-tracker --package rg-recorder --package rg-hand-io \
      -o /tmp/runtime.txt \
 && /opt/uv/bin/uv pip install -r /tmp/runtime.txt \
 && rm -rf /opt/rg/lib/python3.11/site-packages/rerun_cli /tmp/runtime.txt

# ---- runtime: the project's packages (without their deps; rg-stack only for rg-router: its
# CLI's lab dependencies pull in torch)
FROM deps AS runtime
COPY README.md ./
COPY shared shared
COPY stack stack
COPY services services
RUN /opt/uv/bin/uv pip install --no-deps ./shared ./services/sim ./services/controller ./services/tracker \
      ./services/recorder ./services/hand_io ./stack \
 && python -c "import rg_sim, rg_controller, rg_tracker, rg_recorder, rg_hand_io, rg_stack.router, rerun"
# every service connects to the router on the host's loopback (compose uses host networking).
# No GL library is installed (Mesa's EGL with llvmpipe would add ~150-200 MB): MUJOCO_GL is
# left empty, so the sim imports and runs (truth tracking); its simulated camera
# (--tracking tags-imu) needs libegl1 + libgl1-mesa-dri in an image derived from this one.
ENV RG_ZENOH_CONNECT=tcp/127.0.0.1:7447 MUJOCO_GL=""
CMD ["rg-sim", "--help"]

FROM runtime AS router
ENTRYPOINT ["rg-router"]
CMD ["--no-multicast-scouting", "-l", "tcp/127.0.0.1:7447"]

# ---- planner-deps: deps + rg-planner's locked dependencies (onnxruntime; without the optional
# torch extra). Last in the file: the classic builder builds every stage before its target, and
# only the planner needs this one
FROM deps AS planner-deps
RUN /opt/uv/bin/uv export --frozen --no-dev --no-hashes --no-emit-workspace --package rg-planner -o /tmp/planner.txt \
 && /opt/uv/bin/uv pip install -r /tmp/planner.txt && rm /tmp/planner.txt

FROM planner-deps AS planner
COPY README.md ./
COPY shared shared
COPY services/planner services/planner
RUN /opt/uv/bin/uv pip install --no-deps ./shared ./services/planner \
 && python -c "import importlib.util as u, onnxruntime, rg_planner.learn.registry as r; assert u.find_spec('torch') is None, 'torch in the planner image'; assert r.default_runtime() == 'onnx' and r.available_models() == r.available_models('torch'), r.available_models(); r.load_scorer('unified'); print('onnxruntime', onnxruntime.__version__, 'models', r.available_models())"
ENV RG_ZENOH_CONNECT=tcp/127.0.0.1:7447
CMD ["rg-planner", "--help"]

