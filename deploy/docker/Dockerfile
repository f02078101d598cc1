# RaF services on Debian 12, for amd64 (workstation) and arm64 (Raspberry Pi 4/5):
#   docker buildx build --platform linux/amd64,linux/arm64 -f deploy/docker/Dockerfile -t raf .
# The build stage installs the project's packages with its own setup script, so
# the image needs nothing that a developer's machine would not have.
FROM debian:12 AS build
WORKDIR /src
COPY scripts/setup scripts/setup
RUN scripts/setup && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/opt/raf \
 && cmake --build /build -j"$(nproc)" \
 && cmake --install /build

FROM debian:12-slim AS runtime
ARG RAF_EXTRA_PACKAGES=""
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libopencv-contrib406 libopencv-imgcodecs406 libopencv-videoio406 libopencv-calib3d406 \
      libzmq5 libspdlog1.10 libfmt9 libsqlite3-0 libaravis-0.8-0 libcamera0.0.3 libsystemd0 ca-certificates \
      ${RAF_EXTRA_PACKAGES} \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/raf /opt/raf
ENV PATH=/opt/raf/bin:$PATH RAF_CONFIG_DIR=/etc/raf
# The shipped configuration; docker-compose mounts the site's config/ over it.
COPY config /etc/raf
VOLUME /var/lib/raf
WORKDIR /var/lib/raf
