# Debian 12's nats-server (2.9.10, the package scripts/setup.sh installs and the tests
# start) as an image, for compose and the Kubernetes manifests. Build from the repository
# root:  docker build -f docker/nats.Dockerfile -t facerelay-nats .
# Client port 4222, monitoring port 8222 (GET /healthz: the health check and the probes).
# JetStream on (--jetstream), its files in /var/lib/nats (a volume): the facerelayd
# cluster's key-value buckets (README, Several nodes).
FROM debian:12-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nats-server \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10002 --shell /usr/sbin/nologin nats \
 && mkdir -p /var/lib/nats && chown nats /var/lib/nats
USER nats
VOLUME /var/lib/nats
EXPOSE 4222/tcp 8222/tcp
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 \
  CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/8222 && printf 'GET /healthz HTTP/1.1\\r\\nHost: localhost\\r\\nConnection: close\\r\\n\\r\\n' >&3 && read -r -t 3 line <&3 && [[ $line == 'HTTP/1.'?' 200 '* ]]"]
ENTRYPOINT ["/usr/sbin/nats-server"]
CMD ["--addr", "0.0.0.0", "--port", "4222", "--http_port", "8222", "--jetstream", "--store_dir", "/var/lib/nats"]
