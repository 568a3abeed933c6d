# millcert: the web service (uvicorn, api.main:app) with its worker processes.
# Build from the repository root:  docker build -f docker/Dockerfile -t millcert .
# the report page's 3D viewer: three.js bundled by esbuild, pinned by web/package-lock.json
FROM node:20-bookworm-slim AS web
WORKDIR /web
COPY web/package.json web/package-lock.json ./
RUN npm ci --ignore-scripts --no-audit --no-fund --loglevel=error
COPY web/src ./src
RUN mkdir -p /api/static && npm run --silent build

FROM python:3.11-slim-bookworm

# OpenCascade (OCP) needs libGL and libXrender at import time, even headless
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 libxrender1 libxext6 libsm6 \
 && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 10001 millcert
WORKDIR /app

COPY pyproject.toml README.md ./
COPY cad ./cad
COPY service ./service
COPY api ./api
COPY --from=web /api/static/build ./api/static/build
RUN pip install --no-cache-dir . \
 && mkdir -p /data /home/millcert/.cache \
 && chown -R millcert:millcert /data /home/millcert/.cache

USER millcert
ENV MILLCERT_DATA_DIR=/data \
    MILLCERT_HOST=0.0.0.0 \
    MILLCERT_PORT=8000 \
    MILLCERT_CACHE_DIR=/home/millcert/.cache/millcert
VOLUME ["/data"]
EXPOSE 8000
# readiness, not liveness: red while the store is full, read-only or failing (and while the
# workers start); urllib raises on a 503, so the check fails then too
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s \
  CMD python -c "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status == 200 else 1)"
# on 0.0.0.0 the service refuses to start without an API token: see docker/compose.yaml
CMD ["millcert", "serve"]
