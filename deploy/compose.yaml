# safewbc on one machine: a Zenoh router and the four services, all from one image.
#
#   safewbc stack squat --mode realtime --mcap /logs/run.mcap --out deploy/config/run.json
#   docker compose -f deploy/compose.yaml up --build --abort-on-container-exit
#
# See deploy/README.md (log retrieval, splitting across two machines).
name: safewbc

# One image for everything, built from deploy/Dockerfile with the repository root as context.
x-image: &image
  image: safewbc:latest
  build:
    context: ..                     # the repository root (paths are relative to this file)
    dockerfile: deploy/Dockerfile
  networks: [safewbc]

# Settings shared by the four safewbc services.
x-service: &service
  <<: *image
  volumes:
    - ./zenoh:/deploy/zenoh:ro      # client.json5: mode client, connect tcp/router:7447
    - ./config:/config:ro           # run.json, written by `safewbc stack ... --out deploy/config/run.json`
  depends_on: [router]              # start order only; client.json5 waits up to 60 s for the router

services:
  router:
    <<: *image
    command: ["safewbc", "router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"                 # only needed when services on another machine connect (README)
    restart: on-failure

  safety_monitor:
    <<: *service
    command: ["python", "-m", "services.safety_monitor", "--stack", "/config/run.json",
              "--zenoh-config", "/deploy/zenoh/client.json5"]
    volumes:
      - ./zenoh:/deploy/zenoh:ro
      - ./config:/config:ro
      - logs:/logs                  # the MCAP log: mcap_path in run.json is /logs/run.mcap
    # Not restarted: a restarted monitor reopens /logs/run.mcap for writing and the log of the
    # run so far is lost. On SIGTERM (docker compose stop/down, Ctrl-C) it finalizes the MCAP.
    restart: "no"
    stop_grace_period: 30s

  sim:
    <<: *service
    command: ["python", "-m", "services.sim", "--stack", "/config/run.json",
              "--zenoh-config", "/deploy/zenoh/client.json5"]
    # Never restarted automatically. The gateway starts in torque mode and applies the wbc's
    # commands as soon as its peers are alive; after a crash or a watchdog trip it must come back
    # only through a deliberate operator action (and a real hardware gateway would not start
    # from a freshly reset robot state). A restart policy would silently bring it back into
    # torque mode. It exits by itself when the run's duration is reached.
    restart: "no"
    # realtime mode: run.json's realtime_priority puts the gateway in SCHED_FIFO (80). The image
    # runs as a non-root user, which may use SCHED_FIFO up to its RLIMIT_RTPRIO; without this
    # limit the service logs "SCHED_FIFO 80 refused" and runs on the default scheduler.
    ulimits:
      rtprio: 99

  planner:
    <<: *service
    command: ["python", "-m", "services.planner", "--stack", "/config/run.json",
              "--zenoh-config", "/deploy/zenoh/client.json5"]
    restart: on-failure

  wbc:
    <<: *service
    command: ["python", "-m", "services.wbc", "--stack", "/config/run.json",
              "--zenoh-config", "/deploy/zenoh/client.json5"]
    # A restarted wbc cannot take control back by itself: when its liveliness token disappears
    # the gateway switches to damping and stays there until an explicit gateway/rearm.
    restart: on-failure
    ulimits:
      rtprio: 99                    # SCHED_FIFO 70 in realtime mode (see sim)

networks:
  safewbc:
    driver: bridge

volumes:
  logs:
