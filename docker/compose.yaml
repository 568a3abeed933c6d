# docker compose -f docker/compose.yaml up --build
# The container serves on 0.0.0.0, so the service asks for API tokens: make one first,
#   docker compose -f docker/compose.yaml run --rm millcert millcert token create --name me --tenant me
# (printed once; it is kept, hashed, in the data volume).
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
volumes:
  millcert-data:
