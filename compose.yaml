# docker compose up                      # simulation (.env sets COMPOSE_PROFILES=sim)
# COMPOSE_PROFILES=hw docker compose up  # on the robot: hw_gateway instead of sim
# docker compose restart planner         # per-service restart; the others keep running
# Zenoh must be the same version everywhere: the image pins eclipse-zenoh==1.10.2 and the
# router below is eclipse/zenoh:1.10.2.
x-service: &service
  build: { context: ., dockerfile: docker/Dockerfile }
  image: hexapod-stack:0.1.0
  network_mode: host      # Zenoh on loopback; the router links hosts
  ipc: host               # Zenoh shared memory for depth images between local peers
  init: true              # SIGTERM reaches Python: services finish cleanly
  restart: unless-stopped # a service exits non-zero on a fatal error and comes back
  environment:
    HEXAPOD_ROBOT: ${HEXAPOD_ROBOT:-hx1}
  depends_on:
    zenoh: { condition: service_healthy }

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    network_mode: host
    restart: unless-stopped
    command: ["--config", "/etc/zenoh/router.json5"]
    volumes: ["./docker/zenoh/router-robot.json5:/etc/zenoh/router.json5:ro"]
    healthcheck:
      test: ["CMD-SHELL", "wget -qO- http://127.0.0.1:8000/@/local/router >/dev/null || exit 1"]
      interval: 10s
      timeout: 2s
      start_period: 5s
      start_interval: 1s

  recorder:
    <<: *service
    command: ["services.recorder", "--out", "/runs/compose.mcap"]
    volumes: ["./runs:/runs"]
  guidance:
    <<: *service
    command: ["services.guidance", "--scenario", "${SCENARIO:-flat-straight}"]
  tilt:
    <<: *service
    command: ["services.tilt"]
  height:
    <<: *service
    command: ["services.height"]
  planner:
    <<: *service
    command: ["services.planner"]
  legs:
    <<: *service
    command: ["services.legs"]
  viz:
    <<: *service
    command: ["services.viz", "--port", "8765"]

  sim:
    <<: *service
    profiles: ["sim"]
    command: ["services.sim", "--scenario", "${SCENARIO:-flat-straight}", "--duration", "0",
              "--realtime", "--wait-for", "guidance,tilt,height,planner,legs"]

  hw_gateway:
    <<: *service
    profiles: ["hw"]
    command: ["services.hw_gateway", "--servo-port", "/dev/serial/by-id/teensy",
              "--lps-port", "/dev/serial/by-id/marvelmind"]
    group_add: [dialout]
    volumes: ["/dev:/dev"]
    device_cgroup_rules: ["c 81:* rmw", "c 189:* rmw", "c 166:* rmw"]

  replay:
    <<: *service
    profiles: ["replay"]
    restart: "no"
    command: ["hexapod", "replay", "/runs/${REPLAY_FILE:-compose.mcap}"]
    volumes: ["./runs:/runs"]
