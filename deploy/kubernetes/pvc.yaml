# The volume every shard writes its shard-I-of-N folder into and merge reads: ReadWriteMany,
# so that pods on different nodes share it (NFS, CephFS, EFS, Filestore…: set storageClassName
# to one your cluster has).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: acoustobots-out
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 10Gi }
