# The controller: one replica (it owns the SQLite ledger; Recreate so two never overlap).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: graspgrid-controller
  labels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
  template:
    metadata:
      labels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
    spec:
      containers:
        - name: controller
          image: graspgrid-controller:0.1.0
          args: ["--host", "0.0.0.0", "--port", "8000"]
          ports:
            - {containerPort: 8000, name: http}
          env:
            - {name: RAY_ADDRESS, value: "graspgrid-head-svc:6379"}
            - {name: RAY_AUTH_MODE, value: token}
            - name: RAY_AUTH_TOKEN
              valueFrom: {secretKeyRef: {name: graspgrid-secrets, key: ray-auth-token}}
            - name: GRASPGRID_TOKEN
              valueFrom: {secretKeyRef: {name: graspgrid-secrets, key: token}}
            - {name: GRASPGRID_STORE, value: /data/results}
            - {name: GRASPGRID_LEDGER, value: /data/ledger/graspgrid.sqlite}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: 500m, memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: results, mountPath: /data/results}
            - {name: ledger, mountPath: /data/ledger}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: graspgrid-results}
        - name: ledger
          persistentVolumeClaim: {claimName: graspgrid-ledger}
---
apiVersion: v1
kind: Service
metadata:
  name: graspgrid-controller
  labels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
spec:
  type: ClusterIP
  selector: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
  ports:
    - {name: http, port: 8000, targetPort: http}
