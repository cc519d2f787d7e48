# graspgrid on one Docker host: a Ray head, two Ray workers and the controller.
#   GRASPGRID_TOKEN=$(openssl rand -hex 24) RAY_AUTH_TOKEN=$(openssl rand -hex 32) docker compose up --build
# Only the controller's port is published. Ray's GCS (6379), client (10001) and dashboard (8265)
# ports stay on the internal network (none is published; the dashboard is not started).
name: graspgrid

x-ray-env: &ray-env
  RAY_AUTH_MODE: token
  RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:?set RAY_AUTH_TOKEN, e.g. openssl rand -hex 32}
  GRASPGRID_STORE: /data/results

services:
  ray-head:
    build: {context: ., dockerfile: deploy/ray-node.Dockerfile}
    image: graspgrid-ray:0.1.0
    # 0 CPUs: the head runs no chunk tasks, the two workers do
    command: ["--head", "--port=6379", "--num-cpus=0", "--include-dashboard=false", "--disable-usage-stats"]
    environment: *ray-env
    volumes: ["results:/data/results"]
    shm_size: 1gb
    healthcheck:
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      interval: 10s
      timeout: 10s
      retries: 12
    networks: [internal]

  ray-worker-1: &ray-worker
    image: graspgrid-ray:0.1.0
    command: ["--address=ray-head:6379", "--num-cpus=2", "--disable-usage-stats"]
    environment: *ray-env
    volumes: ["results:/data/results"]
    shm_size: 1gb
    depends_on:
      ray-head: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      interval: 10s
      timeout: 10s
      retries: 12
    networks: [internal]

  ray-worker-2: *ray-worker

  controller:
    build: {context: ., dockerfile: deploy/controller.Dockerfile}
    image: graspgrid-controller:0.1.0
    command: ["--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *ray-env
      RAY_ADDRESS: ray-head:6379
      GRASPGRID_TOKEN: ${GRASPGRID_TOKEN:?set GRASPGRID_TOKEN (at least 16 characters)}
      GRASPGRID_LEDGER: /data/ledger/graspgrid.sqlite
    volumes: ["results:/data/results", "ledger:/data/ledger"]
    ports: ["${GRASPGRID_PORT:-8000}:8000"]
    depends_on:
      ray-head: {condition: service_healthy}
      ray-worker-1: {condition: service_healthy}
      ray-worker-2: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 6
    networks: [internal, public]

volumes:
  results: {}
  ledger: {}

networks:
  internal: {internal: true}
  public: {}
