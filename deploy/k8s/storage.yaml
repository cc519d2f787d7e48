# The results store shared by the controller and every Ray node (ReadWriteMany). With an object
# store instead, set GRASPGRID_STORE=s3://bucket/prefix everywhere and drop this claim.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: graspgrid-results
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 100Gi}}
---
# The controller's SQLite ledger (one controller owns it).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: graspgrid-ledger
spec:
  accessModes: [ReadWriteOnce]
  resources: {requests: {storage: 5Gi}}
