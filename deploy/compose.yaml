# Roller Grasper V3 stack under Docker compose (deploy/README.md). Host networking only: every
# container shares the host's loopback, the router listens on 127.0.0.1:7447 (secure profile:
# tls/localhost:7447) and any local client connects there.
#   simulated hand:  docker compose -f deploy/compose.yaml --profile sim up
#   emulated hand:   docker compose -f deploy/compose.yaml --profile emulated up
#   real hand:       docker compose -f deploy/compose.yaml --profile hardware up
#   secured (sim):   rg certs --out deploy/certs && docker compose -f deploy/compose.yaml --profile secure up
# Images: built from deploy/Dockerfile (targets runtime, planner, router). Variables:
#   RG_BASE_IMAGE    base of the project's images (default python:3.11-slim)
#   RG_ROUTER_IMAGE  router image (default the stock eclipse/zenoh:1.10.2; where no registry can
#                    be reached: roller-grasper-router:latest, the Dockerfile's router target)
#   RG_STACK_KEY     hex stack key: services tag their puts, the controller trusts only tagged
#                    poses of the tracker or the hand backend (rg_common.trust); empty: off
#   RG_CERTS         the directory of `rg certs --out` for the secure profile (default ./certs)
#   RG_RECORDINGS    where the recorder writes stack.rrd (default ./recordings)
#   RG_PORT          the router's port on the loopback (default 7447)
name: roller-grasper

x-build: &build
  context: ..
  dockerfile: deploy/Dockerfile
  target: runtime
  network: host
  args:
    BASE_IMAGE: ${RG_BASE_IMAGE:-python:3.11-slim}

x-service: &service
  image: roller-grasper:latest
  build: *build
  network_mode: host
  restart: "no"
  environment:
    RG_STACK_KEY: ${RG_STACK_KEY:-}
  stop_grace_period: 5s

x-planner-build: &planner_build
  <<: *build
  target: planner

services:
  router:
    image: ${RG_ROUTER_IMAGE:-eclipse/zenoh:1.10.2}
    network_mode: host
    command: ["--no-multicast-scouting", "-l", "tcp/127.0.0.1:${RG_PORT:-7447}"]
    restart: unless-stopped
    profiles: [sim, hardware, emulated]

  sim:
    <<: *service
    depends_on: [router]
    command: ["rg-sim", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}"]
    profiles: [sim]

  hand_io:
    <<: *service
    depends_on: [router]
    command: ["rg-hand-io", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}",
              "--dynamixel-port", "/dev/ttyUSB0", "--teensy-port", "/dev/ttyACM0"]
    devices:
      - "/dev/ttyUSB0:/dev/ttyUSB0"
      - "/dev/ttyACM0:/dev/ttyACM0"
    profiles: [hardware]

  # The emulated hand: the emulator's pseudo-terminals must be openable from hand_io's
  # container, so both mount the host's devpts (Docker's default device rules allow 136:*,
  # the pty slaves) and share the links in a volume. (Not run here: see deploy/README.md.)
  hand_emulator:
    <<: *service
    depends_on: [router]
    command: ["rg-hand-emulator", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}",
              "--dynamixel-link", "/run/rg/dynamixel", "--teensy-link", "/run/rg/teensy"]
    volumes:
      - "/dev/pts:/dev/pts"
      - "rg-ports:/run/rg"
    profiles: [emulated]

  hand_io_emulated:
    <<: *service
    depends_on: [router, hand_emulator]
    command: ["rg-hand-io", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}",
              "--dynamixel-port", "/run/rg/dynamixel", "--teensy-port", "/run/rg/teensy",
              "--latency-timer-ms", "4", "--teensy-timeout-ms", "10", "--fault-after-s", "1.0", "--start-timeout-s", "60"]
    volumes:
      - "/dev/pts:/dev/pts"
      - "rg-ports:/run/rg"
    profiles: [emulated]

  tracker:
    <<: *service
    depends_on: [router]
    command: ["rg-tracker", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}", "--source", "tags-imu"]
    profiles: [hardware]

  controller:
    <<: *service
    depends_on: [router]
    command: ["rg-controller", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}"]
    profiles: [sim, hardware, emulated]

  planner:
    <<: *service
    image: roller-grasper-planner:latest
    build: *planner_build
    depends_on: [router]
    command: ["rg-planner", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}"]
    profiles: [sim, hardware, emulated]

  recorder:
    <<: *service
    depends_on: [router]
    command: ["rg-recorder", "--hand", "rg3", "--connect", "tcp/127.0.0.1:${RG_PORT:-7447}", "--out", "/recordings/stack.rrd"]
    volumes:
      - "${RG_RECORDINGS:-./recordings}:/recordings"
    profiles: [sim, hardware, emulated]

  # ---- profile secure: the simulated stack behind mutual TLS and the router's ACL by
  # certificate common name (stack/src/rg_stack/data/router_secure.json5); certificates from
  # `rg certs --out DIR` mounted at /certs. Clients: rg manipulate --config DIR/client.json5
  router_secure:
    image: ${RG_ROUTER_IMAGE:-eclipse/zenoh:1.10.2}
    network_mode: host
    command: ["-c", "/etc/rg/router_secure.json5", "-l", "tls/localhost:${RG_PORT:-7447}"]
    volumes:
      - "${RG_CERTS:-./certs}:/certs:ro"
      - "../stack/src/rg_stack/data/router_secure.json5:/etc/rg/router_secure.json5:ro"
    restart: unless-stopped
    profiles: [secure]

  sim_secure:
    <<: *service
    depends_on: [router_secure]
    volumes: ["${RG_CERTS:-./certs}:/certs:ro"]
    command: ["rg-sim", "--hand", "rg3", "--connect", "tls/localhost:${RG_PORT:-7447}",
              "--cfg", "transport/link/tls/root_ca_certificate:\"/certs/ca.pem\"", "--cfg", "transport/link/tls/enable_mtls:true",
              "--cfg", "transport/link/tls/connect_certificate:\"/certs/hand.pem\"",
              "--cfg", "transport/link/tls/connect_private_key:\"/certs/hand.key\""]
    profiles: [secure]

  controller_secure:
    <<: *service
    depends_on: [router_secure]
    volumes: ["${RG_CERTS:-./certs}:/certs:ro"]
    command: ["rg-controller", "--hand", "rg3", "--connect", "tls/localhost:${RG_PORT:-7447}",
              "--cfg", "transport/link/tls/root_ca_certificate:\"/certs/ca.pem\"", "--cfg", "transport/link/tls/enable_mtls:true",
              "--cfg", "transport/link/tls/connect_certificate:\"/certs/controller.pem\"",
              "--cfg", "transport/link/tls/connect_private_key:\"/certs/controller.key\""]
    profiles: [secure]

  planner_secure:
    <<: *service
    image: roller-grasper-planner:latest
    build: *planner_build
    depends_on: [router_secure]
    volumes: ["${RG_CERTS:-./certs}:/certs:ro"]
    command: ["rg-planner", "--hand", "rg3", "--connect", "tls/localhost:${RG_PORT:-7447}",
              "--cfg", "transport/link/tls/root_ca_certificate:\"/certs/ca.pem\"", "--cfg", "transport/link/tls/enable_mtls:true",
              "--cfg", "transport/link/tls/connect_certificate:\"/certs/planner.pem\"",
              "--cfg", "transport/link/tls/connect_private_key:\"/certs/planner.key\""]
    profiles: [secure]

  recorder_secure:
    <<: *service
    depends_on: [router_secure]
    volumes: ["${RG_CERTS:-./certs}:/certs:ro", "${RG_RECORDINGS:-./recordings}:/recordings"]
    command: ["rg-recorder", "--hand", "rg3", "--connect", "tls/localhost:${RG_PORT:-7447}", "--out", "/recordings/stack.rrd",
              "--cfg", "transport/link/tls/root_ca_certificate:\"/certs/ca.pem\"", "--cfg", "transport/link/tls/enable_mtls:true",
              "--cfg", "transport/link/tls/connect_certificate:\"/certs/recorder.pem\"",
              "--cfg", "transport/link/tls/connect_private_key:\"/certs/recorder.key\""]
    profiles: [secure]

volumes:
  rg-ports: {}
