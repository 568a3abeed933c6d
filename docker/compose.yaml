# docker compose -f docker/compose.yaml up --build
# The container serves on 0.0.0.0, so the service asks for API tokens: make one first,
#   docker compose -f docker/compose.yaml run --rm millcert millcert token create --name me --tenant me
# (printed once; it is kept, hashed, in the data volume).
#
# The cluster profile: two API processes on one PostgreSQL store and one shared data volume,
# checks' tiles on a Dask scheduler with two workers (the same image):
#   docker compose -f docker/compose.yaml --profile cluster up --build
#   docker compose -f docker/compose.yaml --profile cluster run --rm api-a millcert token create --name me --tenant me
# then http://127.0.0.1:8001 and http://127.0.0.1:8002 are the same service (put a load balancer
# in front); a report posted to one is read, followed and deleted through the other.
x-cluster-env: &cluster-env
  MILLCERT_DATABASE_URL: postgresql://millcert:millcert@postgres:5432/millcert
  MILLCERT_DASK_SCHEDULER: tcp://dask-scheduler:8786
  MILLCERT_WORKERS: "2"
  MILLCERT_QUEUE_SIZE: "32"
  MILLCERT_RETENTION_DAYS: "30"
x-cluster-api: &cluster-api
  profiles: ["cluster"]
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: millcert:latest
  environment: *cluster-env
  volumes:
    - millcert-shared:/data
  depends_on:
    postgres:
      condition: service_healthy
    dask-scheduler:
      condition: service_started
  healthcheck:
    test: ["CMD", "python", "-c", "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status == 200 else 1)"]
    interval: 30s
    timeout: 5s
    start_period: 120s
    retries: 3
  restart: unless-stopped
services:
  millcert:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "127.0.0.1:8000:8000"
    environment:
      MILLCERT_WORKERS: "2"
      MILLCERT_QUEUE_SIZE: "16"
      MILLCERT_RETENTION_DAYS: "30"
    volumes:
      - millcert-data:/data
    # /readyz turns red while the store is full, read-only or failing, and while the workers start
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status == 200 else 1)"]
      interval: 30s
      timeout: 5s
      start_period: 120s
      retries: 3
    restart: unless-stopped
  postgres:
    profiles: ["cluster"]
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: millcert
      POSTGRES_PASSWORD: millcert
      POSTGRES_DB: millcert
    volumes:
      - millcert-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "millcert", "-d", "millcert"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped
  dask-scheduler:
    profiles: ["cluster"]
    image: millcert:latest
    pull_policy: never  # built by api-a
    command: ["dask", "scheduler", "--port", "8786", "--no-dashboard"]
    restart: unless-stopped
  dask-worker:
    profiles: ["cluster"]
    image: millcert:latest
    pull_policy: never
    # one thread each: a tile's numba kernels use the container's cores themselves
    command: ["dask", "worker", "tcp://dask-scheduler:8786", "--nthreads", "1", "--no-dashboard"]
    environment:
      MILLCERT_CACHE_DIR: /home/millcert/.cache/millcert
    volumes:
      - millcert-shared:/data  # shared with the API processes: the nominal cache, the reports' files the merge writes
    depends_on:
      - dask-scheduler
    deploy:
      replicas: 2
    restart: unless-stopped
  api-a:
    <<: *cluster-api
    ports:
      - "127.0.0.1:8001:8000"
  api-b:
    <<: *cluster-api
    ports:
      - "127.0.0.1:8002:8000"
volumes:
  millcert-data:
  millcert-shared:
  millcert-postgres:
