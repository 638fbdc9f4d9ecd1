#!/usr/bin/env bash
# End-to-end test of deploy/compose.yaml on this machine (deploy/README.md):
#   1. the base image: RG_BASE_IMAGE if it exists, else made from Debian's packages with
#      debootstrap (the mirror apt is configured with) and `docker import`;
#   2. the project's images (runtime, planner, router targets of deploy/Dockerfile), sizes printed;
#   3. `--profile sim` up with host networking (router: the project's rg-router image unless
#      RG_ROUTER_IMAGE names another), a fresh stack key;
#   4. from a host client: every liveliness token, a plan, the cube manipulated to a goal judged
#      on the sim's ground truth;
#   5. the sim container stopped and started again: the controller container survives (same
#      start time, no restart) and serves the next manipulation;
#   6. everything stopped (every container's exit code 0) and brought down;
#   7. the same for `--profile secure` (certificates from `rg certs`): a session without a
#      certificate is refused, the client certificate manipulates the cube (judged on truth).
# Needs: root, dockerd (`dockerd --bridge=none --iptables=false &`), `docker compose`, debootstrap
# (only when the base image is missing), the project's venv (uv sync). Run from anywhere:
#   bash deploy/test-compose.sh 2>&1 | tee deploy/test-compose.log
# Env: RG_PORT (router port on 127.0.0.1, default 7447), RG_BASE_IMAGE (default rg-base:bookworm).
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
COMPOSE=(docker compose -f deploy/compose.yaml --profile sim)
export RG_PORT=${RG_PORT:-7447}
export RG_BASE_IMAGE=${RG_BASE_IMAGE:-rg-base:bookworm}
export RG_ROUTER_IMAGE=${RG_ROUTER_IMAGE:-roller-grasper-router:latest}
export RG_STACK_KEY=$(python3 -c 'import secrets; print(secrets.token_hex(32))')
export RG_RECORDINGS=$(mktemp -d /tmp/rg-compose-rec.XXXXXX)
EP="tcp/127.0.0.1:${RG_PORT}"
CLIENT=(uv run --frozen python deploy/compose_client.py "$EP")
T0=$(date +%s)
step() { echo; echo "=== [$(( $(date +%s) - T0 )) s] $*"; }
fail() { echo "FAIL: $*" >&2; exit 1; }
cleanup() {
  local rc=$?
  if [ $rc -ne 0 ]; then
    echo "--- logs (failure, exit $rc)"; "${COMPOSE[@]}" logs --tail 40 2>&1 || true
    "${COMPOSE[@]}" down --remove-orphans -t 10 >/dev/null 2>&1 || true
  fi
  rm -rf "$RG_RECORDINGS"
}
trap cleanup EXIT

step "preconditions"
docker version --format 'docker client {{.Client.Version}}, engine {{.Server.Version}}' || fail "no Docker engine (start: dockerd --bridge=none --iptables=false &)"
docker compose version || fail "no 'docker compose' (the compose-go package on PyPI ships the plugin binary)"
uv run --frozen python -c "from rg_stack.launcher import endpoint_taken as t; import sys; r = t('$EP'); print(r or 'port free'); sys.exit(1 if r else 0)" \
  || fail "the router's port ${RG_PORT} is taken (set RG_PORT)"

step "base image $RG_BASE_IMAGE"
if docker image inspect "$RG_BASE_IMAGE" >/dev/null 2>&1; then
  echo "exists: $(docker image inspect -f '{{.Size}}' "$RG_BASE_IMAGE" | awk '{printf "%.0f MB", $1/1e6}')"
else
  MIRROR=$(grep -rhoE '^(deb |URIs:)\s*\S+' /etc/apt/sources.list /etc/apt/sources.list.d/ 2>/dev/null | grep -v security | head -1 | awk '{print $NF}')
  [ -n "$MIRROR" ] || fail "no Debian mirror in /etc/apt/sources.list*"
  ROOTFS=$(mktemp -d /tmp/rg-rootfs.XXXXXX)
  echo "debootstrap bookworm from $MIRROR into $ROOTFS"
  debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates bookworm "$ROOTFS" "$MIRROR" >/dev/null
  tar -C "$ROOTFS" -c . | docker import - "$RG_BASE_IMAGE"
  rm -rf "$ROOTFS"
fi

step "images (build context: the repository; CAs of this host's TLS proxy, if any, from /usr/local/share/ca-certificates)"
cp /usr/local/share/ca-certificates/*.crt deploy/ca/ 2>/dev/null || true
for target in runtime planner router; do
  tag=roller-grasper$([ $target = runtime ] || echo "-$target"):latest
  t=$(date +%s)
  DOCKER_BUILDKIT=0 docker build -q --network host -f deploy/Dockerfile --target $target \
    --build-arg BASE_IMAGE="$RG_BASE_IMAGE" -t "$tag" . >/dev/null
  echo "$tag: $(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.2f GB", $1/1e9}') (built in $(( $(date +%s) - t )) s)"
done
docker run --rm --network none roller-grasper:latest python -c "import importlib.util as u; print('runtime image: torch', 'present' if u.find_spec('torch') else 'absent', '| nvidia libs', 'present' if u.find_spec('nvidia') else 'absent')"

step "up: --profile sim, host networking, router image $RG_ROUTER_IMAGE on $EP"
"${COMPOSE[@]}" up -d --no-build
"${CLIENT[@]}" alive sim,controller,planner,recorder --timeout 180 || fail "not every service came alive"
"${COMPOSE[@]}" ps --format '{{.Service}} {{.State}}' | sort

step "plan (srv/plan)"
"${CLIENT[@]}" plan --deg 30 || fail "no plan"

step "manipulate the cube to 30 deg about z with the planner, judged on the sim's ground truth"
"${CLIENT[@]}" manipulate --deg 30 --planner || fail "manipulation"

step "stop the sim container, start it again: the controller survives"
CTRL=$("${COMPOSE[@]}" ps -q controller)
CTRL_STARTED=$(docker inspect -f '{{.State.StartedAt}}' "$CTRL")
"${COMPOSE[@]}" stop -t 10 sim
echo "sim exit code: $(docker inspect -f '{{.State.ExitCode}}' "$("${COMPOSE[@]}" ps -aq sim)")"
"${CLIENT[@]}" gone sim --timeout 20 || fail "the sim's token did not go"
"${COMPOSE[@]}" start sim
"${CLIENT[@]}" alive sim,controller,planner,recorder --timeout 120 || fail "the sim did not come back"
[ "$(docker inspect -f '{{.State.StartedAt}} {{.RestartCount}}' "$CTRL")" = "$CTRL_STARTED 0" ] || fail "the controller container restarted"
echo "controller container $CTRL: running since $CTRL_STARTED, not restarted"
"${CLIENT[@]}" manipulate --deg -30 || fail "manipulation after the sim restart"

step "stop everything: every container must exit with code 0"
"${COMPOSE[@]}" stop -t 10
BAD=0
for id in $("${COMPOSE[@]}" ps -aq); do
  line=$(docker inspect -f '{{.Name}} exit {{.State.ExitCode}}' "$id"); echo "$line"
  [ "$(docker inspect -f '{{.State.ExitCode}}' "$id")" = 0 ] || BAD=1
done
[ $BAD = 0 ] || fail "a container exited non-zero"
ls -l "$RG_RECORDINGS"
[ -s "$RG_RECORDINGS/stack.rrd" ] || fail "the recorder wrote no stack.rrd"
"${COMPOSE[@]}" down --remove-orphans -t 10
[ -z "$(docker ps -aq --filter label=com.docker.compose.project=roller-grasper)" ] || fail "containers left behind"

step "profile secure: mTLS + ACL by certificate name (rg certs), router on tls/localhost:${RG_PORT}"
export RG_CERTS=$(mktemp -d /tmp/rg-compose-certs.XXXXXX)
rmdir "$RG_CERTS"
uv run --frozen rg certs --out "$RG_CERTS"
COMPOSE=(docker compose -f deploy/compose.yaml --profile secure)
SEP="tls/localhost:${RG_PORT}"
SCLIENT=(uv run --frozen python deploy/compose_client.py "$SEP" --config "$RG_CERTS/client.json5")
"${COMPOSE[@]}" up -d --no-build
"${SCLIENT[@]}" alive sim,controller,planner,recorder --timeout 180 || fail "not every secured service came alive"
uv run --frozen python deploy/compose_client.py "$SEP" refused || fail "an anonymous session connected"
uv run --frozen python deploy/compose_client.py "tcp/127.0.0.1:${RG_PORT}" refused || fail "plain TCP connected"
"${SCLIENT[@]}" manipulate --deg 30 --planner || fail "secured manipulation"
"${COMPOSE[@]}" stop -t 10
for id in $("${COMPOSE[@]}" ps -aq); do
  echo "$(docker inspect -f '{{.Name}} exit {{.State.ExitCode}}' "$id")"
  [ "$(docker inspect -f '{{.State.ExitCode}}' "$id")" = 0 ] || fail "a secured container exited non-zero"
done
"${COMPOSE[@]}" down --remove-orphans -t 10
rm -rf "$RG_CERTS"

step "PASS: deploy/test-compose.sh ($(( $(date +%s) - T0 )) s)"
