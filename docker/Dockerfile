# imunoise for a lab: one image, `imunoise serve` by default, `imunoise worker` for the workers.
# Build from the repository root:  docker build -f docker/Dockerfile -t imunoise .
# (compose.yaml next to this file does it for you: docker compose -f docker/compose.yaml up)
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    IMUNOISE_DATA_DIR=/data \
    IMUNOISE_HOST=0.0.0.0 \
    IMUNOISE_PORT=8000

WORKDIR /app
# dependencies first, so code changes do not re-download them
COPY pyproject.toml README.md ./
RUN mkdir -p analysis acquisition service && touch analysis/__init__.py acquisition/__init__.py service/__init__.py \
    && pip install . && pip uninstall -y imunoise && rm -rf analysis acquisition service
COPY analysis ./analysis
COPY acquisition ./acquisition
COPY service ./service
COPY web ./web
# The numeric kernels run on numba's JIT here (cached in the image's first analyses): their
# ahead-of-time build (make install, analysis/_aot_build.py) needs a C compiler and is for one CPU.
RUN pip install --no-deps . && imunoise --version

# serial ports belong to group dialout; the data directory is the volume
RUN useradd --system --create-home --groups dialout imunoise \
    && mkdir -p /data && chown imunoise /data
USER imunoise
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4)"]

CMD ["imunoise", "serve", "--host", "0.0.0.0", "--port", "8000"]
