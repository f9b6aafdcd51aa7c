# A `space` command fanned out as a Kubernetes Indexed Job: `completions` pods, pod k runs
# shard k (`--shard auto/N` reads JOB_COMPLETION_INDEX, which Kubernetes sets in every pod of
# an Indexed Job; N must equal `completions`), each into /data/shard-k on one shared volume.
# When the job is complete, space-merge.yaml merges the shards into /data/merged:
#
#   kubectl apply -f deploy/kubernetes/space-shards.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/space-shards
#   kubectl apply -f deploy/kubernetes/space-merge.yaml
#
# The image holds the `space` binary on PATH (deploy/Dockerfile builds one); the claim
# `space-run` is a ReadWriteMany volume (NFS, CephFS, EFS, …) that both jobs mount.
apiVersion: batch/v1
kind: Job
metadata:
  name: space-shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: space
          image: space-rs:latest
          command: ["/bin/sh", "-c"]
          # N (here 4) must match `completions` above
          args:
            - >-
              exec space reproduce --quick --shard auto/4 --threads 2
              --out /data/shard-$JOB_COMPLETION_INDEX
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: space-run}
