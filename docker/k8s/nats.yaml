# nats, the dependency of the nodes: one Debian 12 nats-server (the facerelay-nats image of
# docker/nats.Dockerfile) as a StatefulSet of one, and the headless Service `nats` the nodes
# reach it by (nats://nats:4222). JetStream is on (--jetstream): the facerelayd cluster's
# key-value buckets (README, Several nodes), on the PersistentVolumeClaim `data`. A cluster that
# already runs NATS (e.g. from the NATS project's Helm chart) can drop this file and point
# the StatefulSet's --nats at that server instead.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: nats
  labels:
    app.kubernetes.io/name: nats
    app.kubernetes.io/part-of: facerelay
spec:
  serviceName: nats
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: nats
  template:
    metadata:
      labels:
        app.kubernetes.io/name: nats
        app.kubernetes.io/part-of: facerelay
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10002
        fsGroup: 10002
      containers:
        - name: nats
          image: facerelay-nats:latest
          imagePullPolicy: IfNotPresent
          args: ["--addr", "0.0.0.0", "--port", "4222", "--http_port", "8222", "--jetstream",
                 "--store_dir", "/var/lib/nats"]
          ports:
            - name: client
              containerPort: 4222
              protocol: TCP
            - name: monitor
              containerPort: 8222
              protocol: TCP
          readinessProbe:
            httpGet:
              path: /healthz
              port: monitor
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: monitor
            periodSeconds: 10
            failureThreshold: 3
          volumeMounts:
            - name: data
              mountPath: /var/lib/nats
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: nats
  labels:
    app.kubernetes.io/name: nats
    app.kubernetes.io/part-of: facerelay
spec:
  # Headless: the StatefulSet's governing Service; `nats` resolves to the pod itself.
  clusterIP: None
  selector:
    app.kubernetes.io/name: nats
  ports:
    - name: client
      port: 4222
      targetPort: client
      protocol: TCP
    - name: monitor
      port: 8222
      targetPort: monitor
      protocol: TCP
