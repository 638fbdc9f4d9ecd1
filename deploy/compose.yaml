# Roller Grasper V3 stack for Docker users.
#   simulated hand:  docker compose -f deploy/compose.yaml --profile sim up
#   real hand:       docker compose -f deploy/compose.yaml --profile hardware up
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
    profiles: [sim, hardware]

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

  tracker:
    <<: *service
    command: ["rg-tracker", "--hand", "rg3", "--connect", "tcp/router:7447", "--source", "tags-imu"]
    profiles: [hardware]

  controller:
    <<: *service
    command: ["rg-controller", "--hand", "rg3", "--connect", "tcp/router:7447"]
    profiles: [sim, hardware]

  planner:
    <<: *service
    command: ["rg-planner", "--hand", "rg3", "--connect", "tcp/router:7447"]
    profiles: [sim, hardware]

  recorder:
    <<: *service
    command: ["rg-recorder", "--hand", "rg3", "--connect", "tcp/router:7447", "--out", "/recordings/stack.rrd"]
    volumes:
      - "./recordings:/recordings"
    profiles: [sim, hardware]
