# The valve-health service: docker build -f docker/Dockerfile -t valve-health .
# Two stages: the build stage installs the project into a virtualenv; the runtime stage copies
# it, compiles the numba kernels into the image (no start pays the ~30 s compile) and runs
# as an unprivileged user. The RUN steps are those of README.md's "Deploying" section.
ARG PYTHON_IMAGE=python:3.11-slim

FROM ${PYTHON_IMAGE} AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY app ./app
COPY prognostics ./prognostics
COPY migrations ./migrations
RUN python -m venv /opt/venv && /opt/venv/bin/pip install -e .

FROM ${PYTHON_IMAGE} AS runtime
# generic CPU code: the cached kernels load on any x86-64 host, not only one like the builder
ENV PATH=/opt/venv/bin:$PATH PYTHONUNBUFFERED=1 NUMBA_CPU_NAME=generic \
    VALVE_HEALTH_HOST=0.0.0.0 VALVE_HEALTH_PORT=8000 VALVE_HEALTH_LOG_FORMAT=json
COPY --from=build /opt/venv /opt/venv
COPY --from=build /app /app
WORKDIR /app
RUN valve-health warmup && useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin valve-health
USER valve-health
EXPOSE 8000
ENTRYPOINT ["valve-health"]
CMD ["serve", "--workers", "2", "--no-worker"]
