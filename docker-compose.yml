# A simulated cell: a Zenoh router, the inference service and the executor (PyBullet UR5).
#   docker compose up --build
#   curl localhost:8000/readyz ; fsg status --follow --connect tcp/localhost:7447
services:
  zenoh:
    # keep the router's release in step with the eclipse-zenoh Python package (pyproject: 1.x)
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    init: true
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports: ["7447:7447"]
    restart: unless-stopped

  inference:
    build: .
    image: fsg-cell:latest
    environment:
      FSG_CELL: cell1
      FSG_ZENOH_MODE: client
      FSG_ZENOH_CONNECT: tcp/zenoh:7447
      FSG_INTRA_OP_THREADS: "2"
    ports: ["8000:8000"]
    depends_on: [zenoh]
    restart: unless-stopped

  executor:
    image: fsg-cell:latest
    command: ["fsg", "executor", "run", "--adapter", "sim", "--cell", "cell1",
              "--mode", "client", "--connect", "tcp/zenoh:7447", "--journal", "/var/lib/fsg/journal.sqlite"]
    volumes: ["executor-journal:/var/lib/fsg"]
    depends_on: [zenoh, inference]
    restart: unless-stopped
    stop_grace_period: 30s

volumes:
  executor-journal:
