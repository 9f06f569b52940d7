# dmpseg on a Dask cluster: the API (the only writer of the SQLite file), one scheduler
# and two workers, all from the project's Dockerfile built with the dask extra.
#   docker compose up --build            then  curl localhost:8000/ready
#   docker compose up --scale worker=4   for more workers
x-dmpseg-image: &dmpseg-image
  build:
    context: .
    args:
      EXTRAS: dask
  image: dmpseg:dask

services:
  scheduler:
    <<: *dmpseg-image
    command: ["dask", "scheduler", "--port", "8786", "--no-dashboard"]
    environment:
      # a task whose worker dies is retried once, then fails (worker-crashed), as locally
      DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES: "1"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2)"]
      interval: 10s
      timeout: 5s
      retries: 6

  worker:
    <<: *dmpseg-image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1", "--no-dashboard"]
    environment:
      OMP_NUM_THREADS: "1"
      OPENBLAS_NUM_THREADS: "1"
      MKL_NUM_THREADS: "1"
    healthcheck:
      disable: true
    depends_on:
      scheduler:
        condition: service_healthy
    deploy:
      replicas: 2

  api:
    <<: *dmpseg-image
    ports:
      - "8000:8000"
    environment:
      DMPSEG_EXECUTOR: tcp://scheduler:8786
      DMPSEG_WORKERS: "4"        # jobs sent to the cluster at once
      DMPSEG_JOB_TIMEOUT: "600"
      # DMPSEG_API_KEYS: change-me
    volumes:
      - dmpseg-data:/data
    depends_on:
      scheduler:
        condition: service_healthy
      worker:
        condition: service_started

volumes:
  dmpseg-data:
