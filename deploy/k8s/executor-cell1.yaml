# The executor of cell1: one pod (a cell has one arm), a stable name and its own journal volume, so
# a StatefulSet of 1 per cell (another cell: a copy with its name and FSG_EXECUTOR_CELL). Simulated
# arm here (FSG_EXECUTOR_ADAPTER sim); a real UR takes the ur_rtde adapter's settings. The probes
# ask the executor's state through the router, as docker-compose.yml's healthcheck does. Its Zenoh
# user from the Secret (zenoh.yaml says how to make it).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: executor-cell1
  labels: {app.kubernetes.io/name: executor, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
spec:
  serviceName: executor-cell1
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: executor, fsg.cell: cell1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: executor, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      terminationGracePeriodSeconds: 30
      containers:
        - name: executor
          image: fsg-cell:latest
          imagePullPolicy: IfNotPresent
          command: ["fsg", "executor", "run"]
          env:
            - {name: FSG_EXECUTOR_CELL, value: cell1}
            - {name: FSG_EXECUTOR_ADAPTER, value: sim}
            - {name: FSG_EXECUTOR_ZENOH__MODE, value: client}
            - {name: FSG_EXECUTOR_ZENOH__CONNECT, value: '["tcp/zenoh:7447"]'}
            - {name: FSG_EXECUTOR_JOURNAL_PATH, value: /var/lib/fsg/journal.sqlite}
            - {name: FSG_EXECUTOR_ZENOH__CONFIG, value: /run/secrets/zenoh_executor}
            - {name: FSG_ZENOH_CONFIG, value: /run/secrets/zenoh_executor}  # for the probes' `fsg executor state`
          volumeMounts:
            - {name: journal, mountPath: /var/lib/fsg}
            - {name: secrets, mountPath: /run/secrets, readOnly: true}
          readinessProbe:
            exec:
              command: ["fsg", "executor", "state", "--cell", "cell1", "--mode", "client", "--connect", "tcp/zenoh:7447"]
            periodSeconds: 10
            timeoutSeconds: 10
          livenessProbe:
            exec:
              command: ["fsg", "executor", "state", "--cell", "cell1", "--mode", "client", "--connect", "tcp/zenoh:7447"]
            initialDelaySeconds: 60
            periodSeconds: 20
            timeoutSeconds: 10
            failureThreshold: 3
          resources:
            requests: {cpu: 500m, memory: 512Mi}
            limits: {memory: 2Gi}
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: ["ALL"]}}
      volumes:
        - name: secrets
          secret:
            secretName: fsg-cell1-secrets
            defaultMode: 0440
            items:
              - {key: zenoh_executor, path: zenoh_executor}
  volumeClaimTemplates:
    - metadata:
        name: journal
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests: {storage: 1Gi}
---
apiVersion: v1
kind: Service  # the StatefulSet's governing (headless) Service: the pod's stable DNS name
metadata:
  name: executor-cell1
  labels: {app.kubernetes.io/name: executor, app.kubernetes.io/part-of: fsg-cell, fsg.cell: cell1}
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: executor, fsg.cell: cell1}  # no ports: the executor serves none
