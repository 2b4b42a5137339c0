# One slim runtime image for both services of the cell (no torch, no compilers in the final stage):
#   docker build -t fsg-cell .
#   docker run -p 8000:8000 fsg-cell                                   # inference service (CMD)
#   docker run fsg-cell fsg executor run --adapter sim ...             # executor (simulation)
# docker-compose.yml runs both with a Zenoh router. The install step is scripts/install_runtime.sh,
# the same script `make venv` runs for the tested environment (tests/deploy/test_container_files.py).
# onnxruntime: the OpenVINO build (onnxruntime-openvino, OpenVINO's CPU plugin bundled) on linux/amd64,
# the plain build on other platforms (pyproject.toml's markers); the service picks OpenVINO bf16 on
# AMX / AVX-512 bf16 hosts (FSG_PROVIDER=auto, the default; FSG_PROVIDER=cpu for the CPU provider).

# ---- builder: a virtual environment at /opt/venv with the runtime extras --------------------------
FROM python:3.11-slim AS builder

ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# Compilers only here, for a dependency without a wheel for the build platform (e.g. pybullet on arm64).
RUN apt-get update && apt-get install -y --no-install-recommends build-essential \
    && rm -rf /var/lib/apt/lists/*
RUN python -m venv /opt/venv
WORKDIR /src
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
COPY tools ./tools
COPY scripts/install_runtime.sh ./scripts/install_runtime.sh
RUN PIP="/opt/venv/bin/python -m pip" bash scripts/install_runtime.sh

# ---- runtime: python:3.11-slim + the venv + the models ---------------------------------------------
FROM python:3.11-slim AS runtime

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PATH=/opt/venv/bin:$PATH \
    FSG_MODELS_DIR=/app/models FSG_LOG_JSON=true
RUN useradd --create-home --uid 10001 fsg \
    && mkdir -p /app/runs /var/lib/fsg && chown fsg:fsg /app/runs /var/lib/fsg
COPY --from=builder /opt/venv /opt/venv
WORKDIR /app
# Baked-in models (<name>.onnx + <name>.json); mount another directory over /app/models (read-only
# is enough) or point FSG_MODELS_DIR elsewhere to serve other ones.
COPY models /app/models
USER fsg
EXPOSE 8000
# Ready = models loaded and warm, Zenoh session connected (GET /readyz answers 200).
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4).status != 200)"]
CMD ["fsg", "serve", "--host", "0.0.0.0", "--port", "8000"]
