# kubectl create secret generic graspgrid-secrets \
#   --from-literal=token=$(openssl rand -hex 24) --from-literal=ray-auth-token=$(openssl rand -hex 32)
# kubectl apply -k deploy/k8s      (needs the KubeRay operator for the RayCluster)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - storage.yaml
  - raycluster.yaml
  - controller.yaml
  - networkpolicy.yaml
