# The facerelayd nodes: a StatefulSet of two, each with its own state directory on a
# PersistentVolumeClaim (its registry survives a restart and a reschedule), the config from
# the ConfigMap facerelayd-config, the control token from the Secret facerelay-control-token
# (create it first: README, Deploying), and --nats to the `nats` Service (nats.yaml). The
# nodes are one cluster (README, Several nodes): --nats-node is the pod's name
# (facerelay-0, facerelay-1, from the downward API), the rigs are shared in nats's
# JetStream and each is owned by one live node under a lease; a pod that dies is replaced
# by the other within the lease and a round.
# The probes GET /metrics on the metrics port, as the image's HEALTHCHECK does.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: facerelay
  labels:
    app.kubernetes.io/name: facerelayd
    app.kubernetes.io/part-of: facerelay
spec:
  serviceName: facerelay-nodes
  replicas: 2
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app.kubernetes.io/name: facerelayd
  template:
    metadata:
      labels:
        app.kubernetes.io/name: facerelayd
        app.kubernetes.io/part-of: facerelay
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: facerelayd
          image: facerelay:latest
          imagePullPolicy: IfNotPresent
          # The image's entrypoint: facerelayd --config /etc/facerelay/facerelayd.conf.
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          args:
            - --nats
            - nats://nats:4222
            - --nats-node
            - $(POD_NAME)
            - --control-token-file
            - /run/facerelay/control_token
          ports:
            - name: udp
              containerPort: 7400
              protocol: UDP
            - name: control
              containerPort: 7401
              protocol: TCP
            - name: http
              containerPort: 7402
              protocol: TCP
          readinessProbe:
            httpGet:
              path: /metrics
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
          livenessProbe:
            httpGet:
              path: /metrics
              port: http
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          volumeMounts:
            - name: state
              mountPath: /var/lib/facerelay
            - name: config
              mountPath: /etc/facerelay
              readOnly: true
            - name: control-token
              mountPath: /run/facerelay
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: facerelayd-config
        - name: control-token
          secret:
            secretName: facerelay-control-token
            defaultMode: 0440
            items:
              - key: control_token
                path: control_token
  volumeClaimTemplates:
    - metadata:
        name: state
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
