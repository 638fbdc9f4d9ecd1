# Roller Grasper V3 stack for Docker users.
#   simulated hand:  docker compose -f deploy/compose.yaml --profile sim up
#   real hand:       docker compose -f deploy/compose.yaml --profile hardware up
#   emulated hand:   docker compose -f deploy/compose.yaml --profile emulated up
# A stock Zenoh router listens on 7447 (published to the host, so any local client can
# connect to tcp/127.0.0.1:7447); every service connects to it (Docker carries no multicast).
name: roller-grasper

x-service: &service
  image: roller-grasper:latest
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  depends_on: [router]
  restart: "no"
  environment:
    RG_ZENOH_CONNECT: tcp/router:7447
  stop_grace_period: 5s

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--no-multicast-scouting", "-l", "tcp/0.0.0.0:7447", "--rest-http-port", "8000"]
    ports:
      - "7447:7447"
      - "8000:8000"
    restart: unless-stopped
    profiles: [sim, hardware, emulated]

  sim:
    <<: *service
    command: ["rg-sim", "--hand", "rg3", "--connect", "tcp/router:7447"]
    profiles: [sim]

  hand_io:
    <<: *service
    command: ["rg-hand-io", "--hand", "rg3", "--connect", "tcp/router:7447",
              "--dynamixel-port", "/dev/ttyUSB0", "--teensy-port", "/dev/ttyACM0"]
    devices:
      - "/dev/ttyUSB0:/dev/ttyUSB0"
      - "/dev/ttyACM0:/dev/ttyACM0"
    profiles: [hardware]

  # The emulated hand: the emulator's pseudo-terminals must be openable from hand_io's
  # container, so both mount the host's devpts (Docker's default device rules allow 136:*,
  # the pty slaves) and share the links in a volume. (Not run here: no registry for images.)
  hand_emulator:
    <<: *service
    command: ["rg-hand-emulator", "--hand", "rg3", "--connect", "tcp/router:7447",
              "--dynamixel-link", "/run/rg/dynamixel", "--teensy-link", "/run/rg/teensy"]
    volumes:
      - "/dev/pts:/dev/pts"
      - "rg-ports:/run/rg"
    profiles: [emulated]

  hand_io_emulated:
    <<: *service
    command: ["rg-hand-io", "--hand", "rg3", "--connect", "tcp/router:7447",
              "--dynamixel-port", "/run/rg/dynamixel", "--teensy-port", "/run/rg/teensy",
              "--latency-timer-ms", "4", "--teensy-timeout-ms", "10", "--fault-after-s", "1.0"]
    volumes:
      - "/dev/pts:/dev/pts"
      - "rg-ports:/run/rg"
    profiles: [emulated]

  tracker:
    <<: *service
    command: ["rg-tracker", "--hand", "rg3", "--connect", "tcp/router:7447", "--source", "tags-imu"]
    profiles: [hardware]

  controller:
    <<: *service
    command: ["rg-controller", "--hand", "rg3", "--connect", "tcp/router:7447"]
    profiles: [sim, hardware, emulated]

  planner:
    <<: *service
    command: ["rg-planner", "--hand", "rg3", "--connect", "tcp/router:7447"]
    profiles: [sim, hardware, emulated]

  recorder:
    <<: *service
    command: ["rg-recorder", "--hand", "rg3", "--connect", "tcp/router:7447", "--out", "/recordings/stack.rrd"]
    volumes:
      - "./recordings:/recordings"
    profiles: [sim, hardware, emulated]

volumes:
  rg-ports: {}
