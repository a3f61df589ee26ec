# Facet: the HTTP service (`facet serve`) and the batch tool (`facet thumbs`) in one image.
# See docs/docker.md. Build:   docker build -t facet .
# Without a Docker engine:     scripts/container-check   (buildah, --isolation chroot)
#
# BASE is any Debian bookworm image with python3 (3.11+: tomllib) and its venv module: the official
# python:3.12-slim-bookworm (Python in /usr/local) or a plain Debian base with python3 and
# python3-venv (Python in /usr/bin). Both stages must use the same BASE: the virtual
# environment made in the build stage is copied into the runtime stage as it is.
ARG BASE=python:3.12-slim-bookworm

# ---------------------------------------------------------------------------------- build
FROM ${BASE} AS build
# Optional package index settings for this stage only (they do not reach the runtime image).
# PIP_CERT names a CA bundle mounted into the build (buildah bud --volume ca.pem:/run/...).
ARG PIP_INDEX_URL
ARG PIP_CERT
ARG PIP_DEFAULT_TIMEOUT=120
# EXTRAS: optional dependency groups of pyproject.toml, comma-separated (e.g. "ray").
ARG EXTRAS=""
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 PIP_ROOT_USER_ACTION=ignore
RUN python3 -m venv /opt/build && python3 -m venv --without-pip /opt/facet
WORKDIR /src

# The dependencies first, as wheels, in a layer that only pyproject.toml invalidates.
COPY pyproject.toml ./
RUN /opt/build/bin/python -c "import sys, tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; extras = [e for e in sys.argv[1].split(',') if e]; print('\n'.join(p['dependencies'] + [d for e in extras for d in p['optional-dependencies'][e]]))" "$EXTRAS" > requirements.txt \
 && /opt/build/bin/pip wheel --wheel-dir /wheels -r requirements.txt

# Then Facet's own wheel, installed with its dependencies from /wheels only into /opt/facet
# (a venv without pip: the runtime image carries no installer and no build tools).
COPY README.md ./
COPY app app
COPY shaders shaders
COPY meshes meshes
RUN /opt/build/bin/pip wheel --no-deps --wheel-dir /wheels . \
 && /opt/build/bin/pip --python /opt/facet/bin/python install --no-index --find-links /wheels \
      "facet${EXTRAS:+[$EXTRAS]}" \
 && /opt/facet/bin/facet --help > /dev/null

# -------------------------------------------------------------------------------- runtime
FROM ${BASE} AS runtime
ARG DEBIAN_FRONTEND=noninteractive
# Mesa: EGL (libegl1 is the glvnd loader, libegl-mesa0 Mesa's vendor library), the DRI drivers
# (llvmpipe), GL for EGL (libgl1) and OSMesa as the fallback. Runtime libraries only: no -dev
# package, so Facet names them by soname (libEGL.so.1, libGL.so.1, libOSMesa.so.8).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libosmesa6 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
 && groupadd --gid 10001 facet \
 && useradd --uid 10001 --gid facet --home-dir /home/facet --create-home --shell /usr/sbin/nologin facet

COPY --from=build /opt/facet /opt/facet

# NVIDIA_DRIVER_CAPABILITIES: with `--gpus all` the NVIDIA container toolkit then mounts the
# graphics libraries (libEGL_nvidia, 10_nvidia.json), not only CUDA; without a GPU it is inert.
ENV PATH=/opt/facet/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility

LABEL org.opencontainers.image.title="facet" \
      org.opencontainers.image.description="Headless mesh renderer: Phong illumination, flat/Gouraud/Phong shading, PNG out" \
      org.opencontainers.image.licenses="MIT"

USER 10001:10001
WORKDIR /home/facet
EXPOSE 8000

# Liveness only (/healthz needs no token); /readyz says whether a worker renders.
# FACET_HEALTHCHECK_URL: set it when the server listens on another port.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
  CMD ["python3", "-c", "import os, urllib.request; urllib.request.urlopen(os.environ.get('FACET_HEALTHCHECK_URL', 'http://127.0.0.1:8000/healthz'), timeout=4)"]

# A public bind needs FACET_API_TOKEN: without it the server refuses to start (exit 2) unless
# the command says `serve --host 0.0.0.0 --insecure`. `docker run IMAGE thumbs ...` runs the batch.
ENTRYPOINT ["facet"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
