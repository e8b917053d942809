# liptrack on Zenoh through the official router image. `docker compose -f docker/compose.yaml up`
# builds the image from this checkout; open http://localhost:8080 for the dashboard.
name: liptrack

x-liptrack: &liptrack
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: liptrack:latest
  environment:
    LIPTRACK_CONNECT: tcp/router:7447
  depends_on:
    - router
  restart: unless-stopped

services:
  router:
    image: eclipse/zenoh:1.5.0
    command: ["-c", "/config/zenoh-router.json5"]
    volumes:
      - ../config/zenoh-router.json5:/config/zenoh-router.json5:ro
    restart: unless-stopped

  sim:
    <<: *liptrack
    command: ["sim", "--mode", "realtime", "--endpoint", "tcp/127.0.0.1:7447"]

  controller:
    <<: *liptrack
    command: ["controller", "--mode", "realtime", "--endpoint", "tcp/127.0.0.1:7447"]

  recorder:
    <<: *liptrack
    command: ["record", "--endpoint", "tcp/127.0.0.1:7447", "--config", "/opt/liptrack/config/liptrack.toml"]
    working_dir: /sessions
    volumes:
      - sessions:/sessions

  dashboard:
    <<: *liptrack
    command: ["dashboard", "--host", "0.0.0.0", "--port", "8080", "--endpoint", "tcp/127.0.0.1:7447"]
    environment:
      LIPTRACK_CONNECT: tcp/router:7447
      LIPTRACK_TOKEN: "${LIPTRACK_TOKEN:?set LIPTRACK_TOKEN to the dashboard write token}"
    working_dir: /sessions
    volumes:
      - sessions:/sessions
    ports:
      - "127.0.0.1:8080:8080"

  # batch trials (push-sweep, robustness, tune) on a Ray cluster:
  #   docker compose --profile batch up --scale ray-worker=4
  #   docker compose run --rm lab experiment push-sweep --out /sessions/ps --ray-address ray-head:6379
  ray-head:
    <<: *liptrack
    entrypoint: ["ray"]
    command: ["start", "--head", "--port", "6379", "--num-cpus", "1", "--block"]
    environment:
      RAY_USAGE_STATS_ENABLED: "0"
    depends_on: []
    profiles: ["batch"]

  ray-worker:
    <<: *liptrack
    entrypoint: ["ray"]
    command: ["start", "--address", "ray-head:6379", "--num-cpus", "1", "--block"]
    environment:
      RAY_USAGE_STATS_ENABLED: "0"
    depends_on:
      - ray-head
    profiles: ["batch"]

  lab:
    <<: *liptrack
    command: ["--help"]
    environment:
      RAY_ADDRESS: ray-head:6379
      RAY_USAGE_STATS_ENABLED: "0"
    depends_on:
      - ray-head
    restart: "no"
    working_dir: /sessions
    volumes:
      - sessions:/sessions
    profiles: ["batch"]

volumes:
  sessions:
