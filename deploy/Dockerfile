# One image for every service of the Roller Grasper stack (each container runs one entry point).
# Build from the repository root: docker build -f deploy/Dockerfile -t roller-grasper .
FROM python:3.11-slim

ENV UV_LINK_MODE=copy UV_COMPILE_BYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl
RUN pip install --no-cache-dir uv
WORKDIR /app
COPY pyproject.toml uv.lock README.md ./
COPY shared shared
COPY stack stack
COPY services services
RUN uv sync --frozen --no-dev
ENV PATH=/app/.venv/bin:$PATH
# the router is a separate (stock zenohd) container; every service connects to it
ENV RG_ZENOH_CONNECT=tcp/router:7447
CMD ["rg", "--help"]
