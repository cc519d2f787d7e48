# KubeRay RayCluster: a head (no chunk tasks: num-cpus 0) and a worker group of graspgrid Ray nodes.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: graspgrid
  labels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: ray}
spec:
  rayVersion: "2.61.0"
  headGroupSpec:
    rayStartParams:
      num-cpus: "0"
      disable-usage-stats: "true"
    template:
      spec:
        containers:
          - name: ray-head
            image: graspgrid-ray:0.1.0
            ports:
              - {containerPort: 6379, name: gcs}
            env: &ray-env
              - {name: RAY_AUTH_MODE, value: token}
              - name: RAY_AUTH_TOKEN
                valueFrom: {secretKeyRef: {name: graspgrid-secrets, key: ray-auth-token}}
              - {name: GRASPGRID_STORE, value: /data/results}
            resources:
              requests: {cpu: "1", memory: 2Gi}
              limits: {cpu: "2", memory: 4Gi}
            volumeMounts: &results-mount
              - {name: results, mountPath: /data/results}
        volumes: &results-volume
          - name: results
            persistentVolumeClaim: {claimName: graspgrid-results}
  workerGroupSpecs:
    - groupName: workers
      replicas: 2
      minReplicas: 2
      maxReplicas: 16
      rayStartParams:
        disable-usage-stats: "true"
      template:
        spec:
          containers:
            - name: ray-worker
              image: graspgrid-ray:0.1.0
              env: *ray-env
              resources:
                requests: {cpu: "2", memory: 4Gi}
                limits: {cpu: "2", memory: 4Gi}
              volumeMounts: *results-mount
          volumes: *results-volume
