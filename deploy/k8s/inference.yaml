# The inference service of cell1 as N replicas (docs: README "Many cells and replicas"). Each pod
# is a Zenoh client of the router declaring the cell's grasp queryable fsg/cell1/grasp and its own
# fsg/cell1/inference/<pod name>-<pid>/grasp (fsg.grasp_query: one replica answers each query);
# HTTP is load-balanced over the ready pods by the `inference` Service. Readiness: /readyz (models
# loaded and warm, Zenoh connected); liveness: /healthz (the process answers); both open without
# an API key. Its Zenoh user and API keys from the Secret (zenoh.yaml says how to make it). Another
# cell: a copy with its own name and FSG_CELL.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inference
  labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: inference, fsg.cell: cell1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: inference
          image: fsg-cell:latest  # built from the Dockerfile; CMD fsg serve --host 0.0.0.0 --port 8000
          imagePullPolicy: IfNotPresent
          ports:
            - {name: http, containerPort: 8000, protocol: TCP}
          env:
            - {name: FSG_CELL, value: cell1}
            - {name: FSG_ZENOH_MODE, value: client}
            - {name: FSG_ZENOH_CONNECT, value: tcp/zenoh:7447}
            - {name: FSG_GRASP_QUERYABLE, value: "true"}
            - {name: FSG_INTRA_OP_THREADS, value: "2"}
            - {name: FSG_WORKERS, value: "1"}
            - {name: FSG_QUEUE_SIZE, value: "16"}
            - {name: FSG_ZENOH_CONFIG, value: /run/secrets/zenoh_inference}
            - {name: FSG_API_KEYS_FILE, value: /run/secrets/fsg_api_keys}
          volumeMounts:
            - {name: secrets, mountPath: /run/secrets, readOnly: true}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          startupProbe:  # model loading and warm-up before the liveness probe counts
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
            failureThreshold: 24
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: ["ALL"]}}
      volumes:
        - name: secrets
          secret:
            secretName: fsg-cell1-secrets
            defaultMode: 0440  # group fsg (fsGroup) reads them
            items:
              - {key: zenoh_inference, path: zenoh_inference}
              - {key: fsg_api_keys, path: fsg_api_keys}
---
apiVersion: v1
kind: Service
metadata:
  name: inference
  labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
spec:
  selector: {app.kubernetes.io/name: inference, fsg.cell: cell1}
  ports:
    - {name: http, port: 8000, targetPort: http, protocol: TCP}
