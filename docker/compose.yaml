# facerelay on one Docker host: Debian's nats-server, two facerelayd nodes, a replay of the
# bundled take into each, and the browser viewer each node serves on its metrics port.
# From the repository root:
#   docker compose -f docker/compose.yaml up --build
#   open http://127.0.0.1:7402/ (node-1: target_a) and http://127.0.0.1:7412/ (node-2: target_b)
#   docker compose -f docker/compose.yaml down        (add -v to drop the state volumes)
# Every published port is bound to the host's loopback only (the streams are not encrypted:
# README, Security). tests/docker/deploy_files_test.py parses this file; it is not run there.
#
# The two nodes are one cluster (--nats-node, README "Several nodes"): the rigs, their
# files, bindings and the actors' neutrals live in nats's JetStream key-value buckets (the
# nats-data volume), each rig is owned by one node under a lease, and a node that stops is
# replaced by the other within the lease (1.5 s) and a round. Each replay registers its rig
# on its node and streams the take to it; the rigs spread one per node, a node that owns a
# rig whose source comes in at the other takes the source's marker frames from NATS, and
# facerelay.v1.control is answered once, from the cluster's view (list_rigs says each
# rig's owner). Subscribe over NATS (facerelay-sub --nats nats://127.0.0.1:4222 --rig NAME)
# wherever a rig runs, or over TCP to the node that owns it.
name: facerelay

# Every facerelay service runs the service image (docker/service.Dockerfile); each names its
# build, so that `up --build` makes it whichever starts first (Docker's cache builds it once).
x-facerelay-image: &facerelay-image
  image: facerelay:latest
  build:
    context: ..
    dockerfile: docker/service.Dockerfile

services:
  # Debian 12's nats-server 2.9.10 (docker/nats.Dockerfile), not the official `nats` image:
  # the version the tests run against. Its health check is GET /healthz on port 8222.
  nats:
    build:
      context: ..
      dockerfile: docker/nats.Dockerfile
    image: facerelay-nats:latest
    # The image's CMD: --jetstream --store_dir /var/lib/nats, kept on this volume.
    volumes:
      - nats-data:/var/lib/nats
    ports:
      - "127.0.0.1:4222:4222"
      - "127.0.0.1:8222:8222"

  # The control token every node reads and every replay sends (without one the nodes would
  # serve requests from their own loopback only): 32 random hex digits, made once per volume.
  token:
    <<: *facerelay-image
    entrypoint:
      - bash
      - -c
      - >-
        umask 077; [ -s /run/facerelay/control_token ] ||
        od -An -N16 -tx1 /dev/urandom | tr -d ' \n' > /run/facerelay/control_token
    healthcheck:
      disable: true
    volumes:
      - token:/run/facerelay

  node-1:
    <<: *facerelay-image
    # The image's entrypoint: facerelayd --config /etc/facerelay/facerelayd.conf, then these.
    command:
      - --nats
      - nats://nats:4222
      - --nats-node
      - node-1
      - --control-token-file
      - /run/facerelay/control_token
    volumes:
      - state-1:/var/lib/facerelay
      - token:/run/facerelay:ro
    ports:
      - "127.0.0.1:7400:7400/udp"
      - "127.0.0.1:7401:7401/tcp"
      - "127.0.0.1:7402:7402/tcp"
    depends_on:
      nats:
        condition: service_healthy
      token:
        condition: service_completed_successfully

  node-2:
    <<: *facerelay-image
    command:
      - --nats
      - nats://nats:4222
      - --nats-node
      - node-2
      - --control-token-file
      - /run/facerelay/control_token
    volumes:
      - state-2:/var/lib/facerelay
      - token:/run/facerelay:ro
    ports:
      - "127.0.0.1:7410:7400/udp"
      - "127.0.0.1:7411:7401/tcp"
      - "127.0.0.1:7412:7402/tcp"
    depends_on:
      nats:
        condition: service_healthy
      token:
        condition: service_completed_successfully

  # The bundled Live Link Face take alex_rom_3 through the face kit (the actor's 39 markers,
  # head motion, 0.5 mm noise, 2% dropouts, looped), as scripts/demo.sh plays it: the rig
  # built from the kit in the container (about a second), uploaded (--upload: no rig
  # directory on the node), bound and calibrated on frame 0, then the take over UDP.
  replay-a:
    <<: *facerelay-image
    entrypoint: &replay
      - bash
      - -c
      - >-
        set -e; kit=/usr/share/facerelay/data/ict-facekit;
        facerelay-rig build --mesh "$$kit/identities/$$RIG.obj" --layout "$$kit/markers/ict39.json"
        --out "/tmp/$$RIG.rig" --drawable-from "$$kit/generic_neutral_mesh.obj"
        --examples "$$kit/expressions" --examples-neutral "$$kit/generic_neutral_mesh.obj";
        exec facerelay-replay --take /usr/share/facerelay/data/takes/arkit/alex_rom_3.csv
        --kit "$$kit" --udp "$$NODE:7400" --control "$$NODE:7401"
        --control-token-file /run/facerelay/control_token
        --register "$$RIG=/tmp/$$RIG.rig" --upload --bind --calibrate-frame 0
        --head-motion synthetic --noise-mm 0.5 --dropout-rate 0.02 --loop --quiet
    environment:
      NODE: node-1
      RIG: target_a
    healthcheck:
      disable: true
    volumes:
      - token:/run/facerelay:ro
    depends_on:
      node-1:
        condition: service_healthy

  replay-b:
    <<: *facerelay-image
    entrypoint: *replay
    environment:
      NODE: node-2
      RIG: target_b
    healthcheck:
      disable: true
    volumes:
      - token:/run/facerelay:ro
    depends_on:
      node-2:
        condition: service_healthy

  # The viewer needs no service of its own: each node serves clients/viewer/dist (built in
  # the image, viewer_directory in docker/facerelayd.conf) on its metrics port, / and /ws.

volumes:
  token:
  state-1:
  state-2:
  nats-data:
