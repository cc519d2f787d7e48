# Fence the Ray cluster: its pods (KubeRay labels every pod of the RayCluster with ray.io/cluster) accept
# connections only from each other and from the controller. Ray's token authentication (RAY_AUTH_MODE=token,
# the same RAY_AUTH_TOKEN on every node and the controller) is the second fence: either alone would do,
# both are on. Needs a CNI that enforces NetworkPolicy (Calico, Cilium, GKE Dataplane V2, ...).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: graspgrid-ray
  labels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: ray}
spec:
  podSelector:
    matchLabels: {ray.io/cluster: graspgrid}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {ray.io/cluster: graspgrid}
        - podSelector:
            matchLabels: {app.kubernetes.io/name: graspgrid, app.kubernetes.io/component: controller}
