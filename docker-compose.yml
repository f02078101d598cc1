# Two profiles: "pi" runs the camera on the Raspberry Pi; "workstation" runs
# the referee, the clock, the web view and MechaTag. Host networking, so that
# the clock's UDP broadcast reaches the displays and robots on the LAN.
#   on the Pi:          RAF_REFEREE_HOST=... docker-compose --profile pi up -d
#   on the workstation: docker-compose --profile workstation up -d
# The site's configuration is mounted from ./config (edit services.json there:
# on the workstation referee.detections_connect must name the Pi).
x-raf: &raf
  image: raf:latest
  build:
    context: .
    dockerfile: deploy/docker/Dockerfile
  network_mode: host
  restart: on-failure
  volumes:
    - ./config:/etc/raf:ro
    - raf-data:/var/lib/raf
  environment:
    RAF_CONFIG_DIR: /etc/raf

services:
  camera:
    <<: *raf
    image: raf-pi:latest
    build:
      context: .
      dockerfile: deploy/docker/Dockerfile.pi
    profiles: ["pi"]
    # libcamera opens the media controllers, the sensor's and the ISP's video
    # nodes and the DMA heaps, whose numbers differ between Pi models and
    # kernels: the camera container gets the host's /dev.
    privileged: true
    volumes:
      - ./config:/etc/raf:ro
      - /dev:/dev
      - /run/udev:/run/udev:ro
    command: ["raf-camera", "--source", "${RAF_CAMERA_SOURCE:-libcamera:,1640x1232}", "--intrinsics", "/etc/raf/intrinsics.yml"]

  referee:
    <<: *raf
    profiles: ["workstation"]
    command: ["raf-referee"]

  clock:
    <<: *raf
    profiles: ["workstation"]
    command: ["raf-clock"]

  web:
    <<: *raf
    profiles: ["workstation"]
    command: ["raf-web"]

  mechatag:
    <<: *raf
    profiles: ["workstation"]
    command: ["raf-mechatag"]

volumes:
  raf-data:
