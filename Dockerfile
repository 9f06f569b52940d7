# dmpseg HTTP service: FastAPI + uvicorn on SQLite and a local process pool.
# Build with --build-arg EXTRAS=dask for an image that also runs a Dask scheduler and
# workers (docker-compose.yml), or serves with DMPSEG_EXECUTOR=tcp://scheduler:8786.
FROM python:3.11-slim

ARG EXTRAS=""

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    DMPSEG_DB=/data/dmpseg.sqlite3

RUN useradd --create-home --uid 10001 dmpseg \
    && mkdir -p /data \
    && chown dmpseg:dmpseg /data

WORKDIR /app
COPY pyproject.toml README.md ./
COPY engine ./engine
COPY service ./service
COPY fixtures ./fixtures
RUN pip install ".${EXTRAS:+[$EXTRAS]}"

# The engine's numba kernels are compiled once, here, into the user's cache.
ENV NUMBA_CACHE_DIR=/home/dmpseg/.cache/numba
USER dmpseg
RUN python -c "import engine; print(f'kernels compiled in {engine.warm_up():.1f} s')"
# and the compiled CSV parser of the readers (used for files of 1 MB and more)
RUN python -c "from service.ingest import fastparse; fastparse.warm_up()"
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4).status == 200 else 1)"]

CMD ["dmpseg", "serve", "--host", "0.0.0.0", "--db", "/data/dmpseg.sqlite3"]
