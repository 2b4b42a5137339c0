# Slim runtime image of the cell (no torch): the inference service and the executor worker.
#   docker build -t fsg-cell .
#   docker run -p 8000:8000 fsg-cell                                  # inference service
#   docker run fsg-cell fsg executor run --adapter sim ...            # executor (simulation)
FROM python:3.11-slim AS runtime

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    FSG_MODELS_DIR=/app/models FSG_LOG_JSON=true
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 curl \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY services ./services
# Runtime dependencies + the simulator (pybullet, UR5 description) for the sim executor; no torch.
RUN pip install '.[sim,ur]'
COPY models ./models
RUN useradd --create-home fsg && mkdir -p /var/lib/fsg && chown fsg /var/lib/fsg
USER fsg
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s CMD curl -fsS http://127.0.0.1:8000/healthz || exit 1
CMD ["uvicorn", "fsg_inference.app:create_app", "--factory", "--host", "0.0.0.0", "--port", "8000"]
