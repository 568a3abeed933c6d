# docker compose -f docker/compose.yaml up --build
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
    volumes:
      - millcert-data:/data
    restart: unless-stopped
volumes:
  millcert-data:
