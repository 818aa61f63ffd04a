# Joins the shards that shards-job.yaml wrote into /out/trap-move (cells.csv, survival.png,
# worst.png and the safe envelope, in the pod's log); run it once that Job is complete.
apiVersion: batch/v1
kind: Job
metadata:
  name: acoustobots-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/acoustobots:latest
          args: [merge, /out/trap-move]
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: acoustobots-out }
