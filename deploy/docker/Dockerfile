# RaF services on Debian 12, for amd64 (workstation) and arm64 (Raspberry Pi 4/5).
# From source, anywhere with docker or podman:
#   docker buildx build --platform linux/amd64,linux/arm64 -f deploy/docker/Dockerfile -t raf .
# From this machine's build, on a base made from Debian's packages (no registry):
#   scripts/images build        (stage "prebuilt": copies the build's install tree)
ARG BASE=debian:12-slim

# The build stage installs the project's packages with its own setup script, so
# the image needs nothing that a developer's machine would not have.
FROM debian:12 AS build
WORKDIR /src
COPY scripts/setup scripts/setup
RUN scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/opt/raf \
 && cmake --build /build -j"$(nproc)" \
 && cmake --install /build --strip

# The runtime libraries, from packages.txt. A base that already has them all
# (scripts/images makes one) needs no network here.
FROM ${BASE} AS runtime-base
COPY deploy/docker/packages.txt /usr/share/raf/packages.txt
RUN pkgs="$(grep -v '^#' /usr/share/raf/packages.txt)" \
 && if ! dpkg -s $pkgs >/dev/null 2>&1; then \
      apt-get update \
      && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $pkgs \
      && rm -rf /var/lib/apt/lists/*; \
    fi
ENV PATH=/opt/raf/bin:$PATH RAF_CONFIG_DIR=/etc/raf
# The shipped configuration; docker-compose mounts the site's config/ over it.
COPY config /etc/raf
VOLUME /var/lib/raf
WORKDIR /var/lib/raf

# The programs of a build made on the host: the build context holds its
# install tree in install/ (scripts/images stages it with cmake --install --strip).
FROM runtime-base AS prebuilt
COPY install /opt/raf

# The default: the programs built in the build stage above.
FROM runtime-base AS runtime
COPY --from=build /opt/raf /opt/raf
