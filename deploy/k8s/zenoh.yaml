# The cell's Zenoh router (as docker-compose.yml's `zenoh` service): every part of the cell is its
# client at tcp/zenoh:7447. No REST plugin, no multicast scouting. Keep the image's release in step
# with the eclipse-zenoh Python package (pyproject.toml).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: zenoh
  labels: {app.kubernetes.io/name: zenoh, app.kubernetes.io/part-of: fsg-cell}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: zenoh}
  template:
    metadata:
      labels: {app.kubernetes.io/name: zenoh, app.kubernetes.io/part-of: fsg-cell}
    spec:
      containers:
        - name: zenoh
          image: eclipse/zenoh:1.10.2
          args: ["--listen", "tcp/0.0.0.0:7447", "--rest-http-port", "none", "--no-multicast-scouting"]
          ports:
            - {name: zenoh, containerPort: 7447, protocol: TCP}
          readinessProbe:
            tcpSocket: {port: zenoh}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: zenoh}
            periodSeconds: 10
          resources:
            requests: {cpu: 100m, memory: 64Mi}
            limits: {memory: 256Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: zenoh
  labels: {app.kubernetes.io/name: zenoh, app.kubernetes.io/part-of: fsg-cell}
spec:
  selector: {app.kubernetes.io/name: zenoh}
  ports:
    - {name: zenoh, port: 7447, targetPort: zenoh, protocol: TCP}
