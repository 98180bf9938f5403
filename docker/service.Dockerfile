# The service image: runs facerelayd (not the tests). Build from the repository root:
#   docker build -f docker/service.Dockerfile -t facerelay .
#   docker run --rm -p 127.0.0.1:7402:7402 -v facerelay-state:/var/lib/facerelay facerelay
# then http://127.0.0.1:7402/ is the viewer and /metrics the Prometheus text. Options by
# file (mount your own /etc/facerelay/facerelayd.conf) or by flags after the image name
# (`docker run facerelay --log-level debug`; flags win over the file).

# Build: the same setup script as the README's two commands, only the service's targets.
FROM debian:12 AS build
WORKDIR /src/facerelay
COPY . .
RUN bash scripts/setup.sh facerelayd facerelay-rig facerelay-replay facerelay-sub

# Runtime: the shared libraries the four binaries link (ldd, mapped to their Debian
# packages with dpkg -S; each pulls its own dependencies): Assimp, Boost.Program_options,
# fmt, Protobuf, spdlog, tinyobjloader, zlib, libstdc++ and libgcc (libc6 is in the base),
# libnats (the C NATS client: facerelayd --nats, when the build found libnats-dev) and
# Nettle (the SHA-256 that tells rig files apart).
FROM debian:12-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libassimp5 libboost-program-options1.74.0 libfmt9 libprotobuf32 libspdlog1.10 \
      libtinyobjloader2rc10 zlib1g libstdc++6 libgcc-s1 libnats3.4 libnettle8 \
 && rm -rf /var/lib/apt/lists/*
# A user of its own (uid 10001, the StatefulSet's runAsUser and fsGroup) owns the state.
RUN useradd --system --uid 10001 --user-group --home-dir /var/lib/facerelay \
      --shell /usr/sbin/nologin facerelay \
 && mkdir -p /var/lib/facerelay /run/facerelay /etc/facerelay \
 && chown facerelay:facerelay /var/lib/facerelay /run/facerelay
COPY --from=build /src/facerelay/build/server/facerelayd /usr/local/bin/facerelayd
COPY --from=build /src/facerelay/build/clients/facerelay-rig /usr/local/bin/facerelay-rig
COPY --from=build /src/facerelay/build/clients/facerelay-replay /usr/local/bin/facerelay-replay
COPY --from=build /src/facerelay/build/clients/facerelay-sub /usr/local/bin/facerelay-sub
COPY --from=build /src/facerelay/clients/viewer/dist /usr/share/facerelay/viewer
# The bundled data (the ICT face kit, the takes, their licenses: data/README.md): the
# replay and rig tools of compose use it, --face-kit-directory may.
COPY data /usr/share/facerelay/data
COPY docker/facerelayd.conf /etc/facerelay/facerelayd.conf
COPY docker/healthcheck.sh /usr/local/bin/facerelay-healthcheck
USER facerelay
WORKDIR /var/lib/facerelay
VOLUME /var/lib/facerelay
EXPOSE 7400/udp 7401/tcp 7402/tcp
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
  CMD ["/usr/local/bin/facerelay-healthcheck", "7402"]
ENTRYPOINT ["/usr/local/bin/facerelayd", "--config", "/etc/facerelay/facerelayd.conf"]
CMD []
