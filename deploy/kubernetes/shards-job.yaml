# An acoustobots batch as a Kubernetes Indexed Job: pod k runs shard k of `completions`
# (JOB_COMPLETION_INDEX; --shards must equal completions) into the shared volume, then
# merge-job.yaml joins them. The image is deploy/Dockerfile's (build and push it, then set
# `image` below); the volume is any ReadWriteMany claim (pvc.yaml).
#
#   kubectl apply -f deploy/kubernetes/pvc.yaml
#   kubectl apply -f deploy/kubernetes/shards-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/acoustobots-shards
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
#
# A pod that fails is retried on its own index (backoffLimitPerIndex, Kubernetes 1.29 and
# later); an index that fails every retry is named by `kubectl get job acoustobots-shards -o
# jsonpath='{.status.failedIndexes}'` and by merge, and can be run again alone (README, "On a
# cluster").
apiVersion: batch/v1
kind: Job
metadata:
  name: acoustobots-shards
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  maxFailedIndexes: 16
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/acoustobots:latest
          args:
            - stress
            - /opt/acoustobots/scenarios/stress/trap-move-rate.toml
            - --out
            - /out/trap-move
            - --shards
            - "16"
            - --quiet
          env:
            # rayon fills the cores the pod asked for, no more.
            - name: RAYON_NUM_THREADS
              value: "4"
          resources:
            requests: { cpu: "4", memory: 2Gi }
            limits: { cpu: "4", memory: 4Gi }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: acoustobots-out }
