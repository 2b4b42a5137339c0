# A simulated cell: a Zenoh router, the inference service and the executor (PyBullet UR5 + soft hand).
# Secured by default (README "Security"): Zenoh user/password authentication and access control
# (deploy/zenoh/router.json5), the service's API keys; the credentials come from files that
# `fsg security init` writes into deploy/secrets/ (ignored by git), mounted as secrets:
#   fsg security init deploy/secrets && cp deploy/secrets/.env .env   # .env: the demo's API key
#   sudo chown 10001 deploy/secrets/zenoh_*.json5 deploy/secrets/api_keys.json   # the image's user fsg
#   docker compose up --build                  # router, service (localhost:8000), executor
#   docker compose --profile demo up --build   # ... and the demo loop against them (3 objects)
#   curl localhost:8000/readyz
#   docker compose up --build --scale inference=2   # two service replicas (host ports 8000, 8001)
#   FSG_ZENOH_CONFIG=deploy/secrets/zenoh_cell.json5 fsg status --follow --mode client --connect tcp/localhost:7447
# Without credentials (a development machine; Zenoh and the HTTP API open to whoever reaches them):
#   docker compose -f docker-compose.yml -f deploy/docker-compose.dev.yml up --build
# Every command, healthcheck, secret and FSG_* variable here is parsed or run by
# tests/deploy/test_container_files.py and tests/deploy/test_compose_stack.py.
services:
  zenoh:
    # Keep the router's release in step with the eclipse-zenoh Python package (pyproject.toml).
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    init: true
    # The router config (listen tcp/0.0.0.0:7447, no multicast scouting, user/password authentication,
    # access control) and the credentials dictionary it names. No REST plugin: its HTTP PUT would be
    # a way around everything else to move the arm.
    command: ["-c", "/run/secrets/zenoh_router", "--rest-http-port", "none"]
    secrets: [zenoh_router, zenoh_credentials]
    ports:
      - "7447:7447"
    restart: unless-stopped

  executor:
    # the three services of our image each name the build, so none is pulled from a registry
    build: .
    image: fsg-cell:latest
    command: ["fsg", "executor", "run"]
    environment:
      FSG_EXECUTOR_CELL: cell1
      FSG_EXECUTOR_ADAPTER: sim
      FSG_EXECUTOR_ZENOH__MODE: client
      FSG_EXECUTOR_ZENOH__CONNECT: '["tcp/zenoh:7447"]'
      FSG_EXECUTOR_JOURNAL_PATH: /var/lib/fsg/journal.sqlite
      FSG_EXECUTOR_ZENOH__CONFIG: /run/secrets/zenoh_executor  # its Zenoh user and password
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_executor  # the same, for its healthcheck `fsg executor state`
    secrets: [zenoh_executor]
    volumes:
      - executor-journal:/var/lib/fsg
    # Healthy = an executor of the cell answers its state query through the router
    # (`fsg executor state` exits 1 when none does). Replaces the image's /readyz check.
    healthcheck:
      test: ["CMD", "fsg", "executor", "state", "--cell", "cell1", "--mode", "client", "--connect", "tcp/zenoh:7447"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 60s
    depends_on:
      # no probe of the router's image is relied on (it may have no shell tools); an executor that finds
      # no router at start-up exits and is restarted
      zenoh:
        condition: service_started
    restart: unless-stopped
    stop_grace_period: 30s

  inference:
    build: .
    image: fsg-cell:latest
    # Replicas: `docker compose up --scale inference=N` (N <= 10). Each replica takes one host port of
    # the range (the first: 8000) and, in the project's network, they share the name inference:8000
    # (Docker's DNS answers every replica). On Zenoh each declares fsg/cell1/grasp (one replica
    # answers a query) and its own fsg/cell1/inference/<container>-<pid>/grasp (README "Many cells
    # and replicas").
    ports:
      - "8000-8009:8000"
    environment:
      FSG_CELL: cell1
      FSG_ZENOH_MODE: client
      FSG_ZENOH_CONNECT: tcp/zenoh:7447
      FSG_GRASP_QUERYABLE: "true"
      FSG_INTRA_OP_THREADS: "2"
      FSG_WORKERS: "1"
      FSG_QUEUE_SIZE: "16"
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_inference  # its Zenoh user and password
      # API keys, hashed (operator: read + execute, viewer: read, prometheus: metrics); every route but
      # /healthz, /readyz needs one
      FSG_API_KEYS_FILE: /run/secrets/fsg_api_keys
    secrets: [zenoh_inference, fsg_api_keys]
    # Models: baked into the image at /app/models (FSG_MODELS_DIR); to serve others, mount them over it:
    # volumes: ["./models:/app/models:ro"]
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status != 200)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 60s
    depends_on:
      zenoh:
        condition: service_started
      # The service opens its Zenoh session once at start-up: a healthy executor proves the router routes
      # (as `fsg cell` starts the service after the executor listens).
      executor:
        condition: service_healthy
    restart: unless-stopped

  demo:
    build: .
    image: fsg-cell:latest
    profiles: ["demo"]
    command: ["fsg", "demo", "--url", "http://inference:8000", "--mode", "client", "--connect", "tcp/zenoh:7447",
              "--cell", "cell1", "--objects", "3", "--exit"]
    environment:
      FSG_CLIENT_API_KEY: ${FSG_DEMO_API_KEY:-}  # the key its GraspClient sends (.env), with the execute scope
      FSG_ZENOH_CONFIG: /run/secrets/zenoh_cell  # the demo is cell software (captures, resets, follows)
    secrets: [zenoh_cell]
    healthcheck:
      disable: true
    depends_on:
      inference:
        condition: service_healthy
      executor:
        condition: service_healthy
    restart: "no"

volumes:
  executor-journal:

# Written by `fsg security init deploy/secrets`; deploy/docker-compose.dev.yml swaps in deploy/dev/
# (no credentials) instead.
secrets:
  zenoh_router:
    file: ./deploy/secrets/router.json5
  zenoh_credentials:
    file: ./deploy/secrets/zenoh_credentials
  zenoh_executor:
    file: ./deploy/secrets/zenoh_executor.json5
  zenoh_inference:
    file: ./deploy/secrets/zenoh_inference.json5
  zenoh_cell:
    file: ./deploy/secrets/zenoh_cell.json5
  fsg_api_keys:
    file: ./deploy/secrets/api_keys.json
