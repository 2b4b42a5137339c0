# The cell's Zenoh router (as docker-compose.yml's `zenoh` service): every part of the cell is its
# client at tcp/zenoh:7447; its config (deploy/zenoh/router.json5 for the cell: listen, no multicast
# scouting, user/password authentication, access control) and credentials dictionary from the
# Secret. No REST plugin. Keep the image's release in step with the eclipse-zenoh Python package.
# Secured as docker-compose.yml is: the cell's credentials from `fsg security init deploy/secrets`,
# as one Secret whose keys are the compose file's secret names, mounted at /run/secrets/<name>:
#   kubectl create secret generic fsg-cell1-secrets \
#     --from-file=zenoh_router=deploy/secrets/router.json5 \
#     --from-file=zenoh_credentials=deploy/secrets/zenoh_credentials \
#     --from-file=zenoh_inference=deploy/secrets/zenoh_inference.json5 \
#     --from-file=zenoh_executor=deploy/secrets/zenoh_executor.json5 \
#     --from-file=fsg_api_keys=deploy/secrets/api_keys.json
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
          args: ["-c", "/run/secrets/zenoh_router", "--rest-http-port", "none"]
          ports:
            - {name: zenoh, containerPort: 7447, protocol: TCP}
          readinessProbe:
            tcpSocket: {port: zenoh}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: zenoh}
            periodSeconds: 10
          volumeMounts:
            - {name: secrets, mountPath: /run/secrets, readOnly: true}
          resources:
            requests: {cpu: 100m, memory: 64Mi}
            limits: {memory: 256Mi}
      volumes:
        - name: secrets
          secret:
            secretName: fsg-cell1-secrets
            items:
              - {key: zenoh_router, path: zenoh_router}
              - {key: zenoh_credentials, path: zenoh_credentials}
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
