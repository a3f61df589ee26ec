# Facet: the HTTP service (`facet serve`) and the batch tool (`facet thumbs`) in one image.
# See docs/docker.md. Build:   docker build -t facet .
# Without a Docker engine:     scripts/container-check   (buildah, --isolation chroot)
#
# BASE is any Debian bookworm image with python3 (3.11+: tomllib, numpy 2.4) and its venv module:
# the official python:3.12-slim-bookworm (Python in /usr/local) or a plain Debian base with python3
# and python3-venv (Python in /usr/bin). Both stages must use the same BASE: the virtual
# environment made in the build stage is copied into the runtime stage as it is.
# The default is pinned by digest (the multi-arch index of python:3.12.7-slim-bookworm), so a
# rebuild gets the same base until the digest is bumped on purpose: docs/docker.md, "The base".
ARG BASE=python:3.12-slim-bookworm@sha256:032c52613401895aa3d418a4c563d2d05f993bc3ecc065c8f4e2280978acd249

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

# The dependencies first, as wheels, from the hash-locked requirements (requirements/*.lock, made
# by pip-compile --generate-hashes from pyproject.toml: docs/docker.md): every file pip fetches must
# match a hash in the lock, binary wheels only (nothing is compiled). This layer changes only with
# the locks. With EXTRAS, the lock that includes them (requirements/docker-ray.lock).
COPY requirements requirements
RUN lock=requirements/docker${EXTRAS:+-$EXTRAS}.lock \
 && { [ -f "$lock" ] || { echo "no $lock for EXTRAS=$EXTRAS (see docs/docker.md)" >&2; exit 1; }; } \
 && /opt/build/bin/pip install --require-hashes --only-binary=:all: --no-deps -r requirements/build.lock \
 && /opt/build/bin/pip wheel --require-hashes --only-binary=:all: --no-deps --wheel-dir /wheels -r "$lock" \
 && /opt/build/bin/pip --python /opt/facet/bin/python install --no-index --find-links /wheels \
      --require-hashes --no-deps -r "$lock"

# Then Facet's own wheel (built with the locked setuptools/wheel, no build isolation), installed
# without dependencies into /opt/facet: a venv without pip, so the runtime image carries no
# installer and no build tools.
COPY pyproject.toml README.md ./
COPY app app
COPY shaders shaders
COPY meshes meshes
RUN /opt/build/bin/pip wheel --no-deps --no-build-isolation --wheel-dir /src/dist . \
 && /opt/build/bin/pip --python /opt/facet/bin/python install --no-index --no-deps /src/dist/facet-*.whl \
 && /opt/facet/bin/facet --help > /dev/null \
 && ! /opt/facet/bin/python -c "import pip" 2>/dev/null

# -------------------------------------------------------------------------------- runtime
FROM ${BASE} AS runtime
ARG DEBIAN_FRONTEND=noninteractive
# Mesa: EGL (libegl1 is the glvnd loader, libegl-mesa0 Mesa's vendor library), the DRI drivers
# (llvmpipe), GL for EGL (libgl1) and OSMesa as the fallback. Runtime libraries only: no -dev
# package, so Facet names them by soname (libEGL.so.1, libGL.so.1, libOSMesa.so.8).
# Then the base's own installers go: pip (and setuptools/wheel where the base has them), ensurepip
# and its bundled wheels, Debian's python-wheels: nothing in the image can install a package.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libosmesa6 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
 && rm -rf /usr/local/bin/pip* /usr/local/lib/python3*/ensurepip /usr/lib/python3*/ensurepip \
      /usr/share/python-wheels /usr/local/lib/python3*/site-packages/pip \
      /usr/local/lib/python3*/site-packages/pip-* /usr/local/lib/python3*/site-packages/setuptools* \
      /usr/local/lib/python3*/site-packages/_distutils_hack /usr/local/lib/python3*/site-packages/wheel* \
      /usr/local/lib/python3*/site-packages/distutils-precedence.pth \
 && ! python3 -c "import pip" 2>/dev/null \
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
